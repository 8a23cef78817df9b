//! Bad configurations: every key with a wrong type, negative mass (URDF) and
//! resistance, an unreachable triangle, gains violating the stability conditions, a missing
//! robot file — a message naming the key and the reason, exit code 2 and nothing started, for
//! `hfpc run`, `hfpc simulate` and each service. An unwritable output directory is refused
//! before anything starts.

mod common;

use common::*;
use hfpc_bus::Role;
use hfpc_config::Config;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Every leaf key of config/paper.toml, as `dotted.key` / `motors[i].key`, with its value.
fn leaves(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(&key, x, out);
            }
        }
        toml::Value::Array(a) if a.iter().all(|x| x.is_table()) && !a.is_empty() => {
            for (i, x) in a.iter().enumerate() {
                leaves(&format!("{prefix}[{i}]"), x, out);
            }
        }
        other => out.push((prefix.to_string(), other.clone())),
    }
}

#[test]
fn every_key_with_a_wrong_type_is_refused_naming_the_key() {
    let text = std::fs::read_to_string(CONFIG).unwrap();
    let root: toml::Value = toml::from_str(&text).unwrap();
    let mut keys = Vec::new();
    leaves("", &root, &mut keys);
    let in_file = keys.len();
    assert!(in_file > 60, "{in_file} keys");
    // And every key the schema fills in with a default (the effective configuration), which
    // paper.toml does not spell out.
    let effective = toml::Value::try_from(Config::load(Path::new(CONFIG), &[]).unwrap()).unwrap();
    let mut all = Vec::new();
    leaves("", &effective, &mut all);
    for (k, v) in all {
        if !keys.iter().any(|(key, _)| *key == k) {
            keys.push((k, v));
        }
    }
    assert!(keys.len() > in_file, "the defaults add keys");
    println!(
        "{in_file} keys in paper.toml, {} with the defaults",
        keys.len()
    );
    for (key, value) in &keys {
        // A value of another TOML type.
        let wrong = match value {
            toml::Value::String(_) => "12",
            toml::Value::Boolean(_) => "\"yes\"",
            _ => "\"wrong\"",
        };
        let set = format!("{key}={wrong}");
        let e = Config::load(Path::new(CONFIG), std::slice::from_ref(&set))
            .err()
            .unwrap_or_else(|| panic!("`{set}` was accepted"));
        let msg = e.to_string();
        assert!(msg.contains(key.as_str()), "`{set}`: {msg}");
        // And through the command line: exit 2, the key named, nothing started or written.
        let prefix = unique_prefix("bck");
        let out = std::env::temp_dir().join(format!("{prefix}out"));
        let r = Command::new(hfpc())
            .args(["run", "--mode", "lockstep", "--quiet", "--config", CONFIG])
            .arg("--set")
            .arg(format!("runtime.iceoryx2_prefix={prefix}"))
            .arg("--set")
            .arg(&set)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "`{set}`: {err}");
        assert!(err.contains(key.as_str()), "`{set}`: {err}");
        assert!(!out.exists(), "`{set}`: {} created", out.display());
        let files = prefix_files(&prefix);
        assert!(files.is_empty(), "`{set}` opened the bus: {files:?}");
    }
}

/// The check above sees an opened bus: a node in a prefix leaves its files while it lives.
#[test]
fn an_opened_bus_is_seen_by_its_files() {
    let prefix = unique_prefix("bcseen");
    assert!(prefix_files(&prefix).is_empty());
    let node = hfpc_bus::create_node("hfpc-test-seen", Some(&prefix)).unwrap();
    let files = prefix_files(&prefix);
    drop(node);
    remove_prefix_files(&prefix);
    assert!(
        !files.is_empty(),
        "no iceoryx2 file names the prefix {prefix}"
    );
}

/// A copy of config/ in a temporary directory with the URDF edited by `edit`.
fn config_with_urdf(tag: &str, edit: impl Fn(&str) -> String) -> PathBuf {
    let dir = tmp_dir(tag);
    let src = Path::new(CONFIG).parent().unwrap();
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    std::fs::copy(src.join("paper.toml"), dir.join("paper.toml")).unwrap();
    for e in std::fs::read_dir(src.join("robots")).unwrap().flatten() {
        std::fs::copy(e.path(), dir.join("robots").join(e.file_name())).unwrap();
    }
    let urdf = dir.join("robots/paper4dof.urdf");
    let text = std::fs::read_to_string(&urdf).unwrap();
    std::fs::write(&urdf, edit(&text)).unwrap();
    dir.join("paper.toml")
}

fn negative_mass(text: &str) -> String {
    // The first link's mass becomes −1 kg.
    let i = text.find("<mass value=\"").unwrap() + "<mass value=\"".len();
    let j = i + text[i..].find('"').unwrap();
    format!("{}-1.0{}", &text[..i], &text[j..])
}

/// (config file, overrides, what the message must contain).
fn cases(neg_mass_config: &Path) -> Vec<(PathBuf, Vec<&'static str>, Vec<&'static str>)> {
    let paper = PathBuf::from(CONFIG);
    vec![
        (
            paper.clone(),
            vec!["motors[1].resistance_ohm=\"eleven\""],
            vec!["motors[1].resistance_ohm", "invalid type"],
        ),
        (
            paper.clone(),
            vec!["motors[2].resistance_ohm=-11.5"],
            vec!["motors[2].resistance_ohm", "> 0"],
        ),
        (
            neg_mass_config.to_path_buf(),
            vec![],
            vec!["robot.urdf", "link1", "mass is negative"],
        ),
        (
            paper.clone(),
            vec!["task.triangle_side_m=3.0"],
            vec!["task.triangle_side_m", "not reachable"],
        ),
        (
            paper.clone(),
            vec!["controller.force_gain=-1"],
            vec!["controller.force_gain", "stability condition (30)"],
        ),
        (
            paper.clone(),
            vec!["controller.k2_per_s=2000"],
            vec!["controller.k2_per_s", "K·T < 1"],
        ),
        (
            // The controller's wakeup at t_k + offset at or after the latch t_k + d.
            paper.clone(),
            vec!["runtime.controller_offset_s=0.0009"],
            vec!["runtime.controller_offset_s", "realtime_actuation_delay_s"],
        ),
        (
            paper,
            vec!["robot.urdf=robots/missing.urdf"],
            vec!["robot.urdf", "missing.urdf", "not found"],
        ),
    ]
}

/// Run `program args…` for every case; assert exit 2, the message, and that nothing started
/// (no iceoryx2 node or service in the prefix, no output written).
fn check_refusals(tag: &str, program: &str, args: &[&str], out_dir: bool) {
    let neg = config_with_urdf(&format!("{tag}m"), negative_mass);
    for (config, sets, needles) in cases(&neg) {
        let prefix = unique_prefix(tag);
        let out = std::env::temp_dir().join(format!("{prefix}out"));
        let mut cmd = Command::new(program);
        cmd.args(args).arg("--config").arg(&config);
        cmd.arg("--set")
            .arg(format!("runtime.iceoryx2_prefix={prefix}"));
        for s in &sets {
            cmd.arg("--set").arg(s);
        }
        if out_dir {
            cmd.arg("--out").arg(&out);
        }
        let r = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{program} {sets:?}: {err}");
        for n in &needles {
            assert!(err.contains(n), "{program} {sets:?}: `{n}` not in: {err}");
        }
        // The bus was never opened: iceoryx2 creates its files for the prefix (node, service
        // and management segments) on the first node, and no one removed them yet.
        let files = prefix_files(&prefix);
        assert!(
            files.is_empty(),
            "{program} {sets:?} opened the bus: {files:?}"
        );
        let (services, nodes) = leftovers(&prefix);
        assert!(
            services.is_empty() && nodes == 0,
            "{program} {sets:?} started something: {services:?} {nodes}"
        );
        // Nothing was written: `hfpc run` creates the output directory (and its logs/) before
        // it starts any service, so its absence proves that none was started.
        assert!(
            !out.exists(),
            "{program} {sets:?} created {}",
            out.display()
        );
        let _ = std::fs::remove_dir_all(&out);
        remove_prefix_files(&prefix);
    }
    let _ = std::fs::remove_dir_all(neg.parent().unwrap());
}

#[test]
fn hfpc_run_refuses_bad_configs_before_starting_anything() {
    check_refusals(
        "bcr",
        hfpc(),
        &["run", "--mode", "lockstep", "--quiet"],
        true,
    );
}

#[test]
fn hfpc_simulate_refuses_bad_configs() {
    check_refusals("bcs", hfpc(), &["simulate"], true);
}

#[test]
fn every_service_refuses_bad_configs_before_opening_the_bus() {
    for role in Role::ALL {
        check_refusals(
            &format!("bc{}", role.name()),
            exe(role),
            &["--mode", "lockstep"],
            false,
        );
    }
}

#[test]
fn an_unwritable_output_directory_is_refused_before_anything_starts() {
    let dir = tmp_dir("bcw");
    let file = dir.join("not-a-directory");
    std::fs::write(&file, b"x").unwrap();
    let out = file.join("out"); // a path below a regular file can never be created
    for args in [
        vec!["run", "--mode", "lockstep", "--quiet"],
        vec!["simulate"],
    ] {
        let prefix = unique_prefix("bcw");
        let r = Command::new(hfpc())
            .args(&args)
            .args(["--config", CONFIG, "--set"])
            .arg(format!("runtime.iceoryx2_prefix={prefix}"))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{args:?}");
        assert!(err.contains("not-a-directory"), "{args:?}: {err}");
        let files = prefix_files(&prefix);
        assert!(files.is_empty(), "{args:?} opened the bus: {files:?}");
        let (services, nodes) = leftovers(&prefix);
        assert!(services.is_empty() && nodes == 0, "{args:?}: {services:?}");
        remove_prefix_files(&prefix);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Starts the motors cannot hold (spec §4: at rest u = R i(0), and a drive saturates at its
/// supply): refused by the commands and the plant, naming the key and the limit.
#[test]
fn a_start_the_motors_cannot_hold_is_refused_naming_the_key_and_the_limit() {
    let cases: [(&str, &[&str]); 3] = [
        (
            "task.desired_force_n=1e308",
            &[
                "task.desired_force_n",
                "1e308 N",
                "beyond its supply ±48 V",
                "N at this start",
            ],
        ),
        (
            "task.desired_force_n=5000",
            &[
                "task.desired_force_n",
                "the supplies hold",
                "N at this start",
            ],
        ),
        (
            "motors[0].supply_voltage_v=1",
            &[
                "motors[0].supply_voltage_v",
                "supply / resistance = 8.6957e-2 A",
            ],
        ),
    ];
    let programs: [(&str, Vec<&str>, bool); 3] = [
        (hfpc(), vec!["run", "--mode", "lockstep", "--quiet"], true),
        (hfpc(), vec!["simulate"], true),
        (exe(Role::Plant), vec!["--mode", "lockstep"], false),
    ];
    for (set, needles) in cases {
        for (program, args, out_dir) in &programs {
            let prefix = unique_prefix("bcm");
            let out = std::env::temp_dir().join(format!("{prefix}out"));
            let mut cmd = Command::new(program);
            cmd.args(args)
                .args(["--config", CONFIG, "--set", set, "--set"]);
            cmd.arg(format!("runtime.iceoryx2_prefix={prefix}"));
            if *out_dir {
                cmd.arg("--out").arg(&out);
            }
            let r = cmd.output().unwrap();
            let err = String::from_utf8_lossy(&r.stderr);
            assert_eq!(r.status.code(), Some(2), "{program} {set}: {err}");
            for n in needles {
                assert!(err.contains(n), "{program} {set}: `{n}` not in: {err}");
            }
            assert!(!out.exists(), "{program} {set}: {} created", out.display());
            let files = prefix_files(&prefix);
            assert!(
                files.is_empty(),
                "{program} {set} opened the bus: {files:?}"
            );
        }
    }
}

/// A run that stops on a fault (here the rigid contact's Baumgarte stabilisation far too stiff
/// for the plant step: the physics diverges at once) writes its outputs and exits 4, as
/// `hfpc run` does.
#[test]
fn hfpc_simulate_exits_4_when_the_run_stops_on_a_fault() {
    let dir = tmp_dir("bcf");
    let r = Command::new(hfpc())
        .args(["simulate", "--config", CONFIG])
        .args(["--set", "contact.baumgarte_omega_rad_s=1e7"])
        .args(["--set", "experiment.duration_s=0.2", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(4), "{err}");
    assert!(err.contains("stopped on a fault"), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(
        s["fault"]
            .as_str()
            .is_some_and(|f| f.contains("plant stopped")),
        "{s}"
    );
    assert_eq!(s["stable"], false);
    // A run that does not stop on a fault exits 0, whatever its metrics.
    let ok = Command::new(hfpc())
        .args(["simulate", "--config", CONFIG])
        .args(["--set", "experiment.duration_s=0.05", "--out"])
        .arg(dir.join("ok"))
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
