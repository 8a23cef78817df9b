//! The driver SDK (docs/driver.md §9): the mock driver selected by configuration alone, and an
//! out-of-tree driver (the crate examples/custom_driver, which depends on the SDK alone, with a
//! settings file that has no plant physics) serving the role `plant` to the unchanged
//! controller and estimator. Real processes, own prefixes, bounded waits.

mod common;

use common::*;
use hfpc_bus::*;
use std::process::{Command, Stdio};
use std::time::Duration;

const BOUND: Duration = Duration::from_secs(30);

#[test]
fn the_mock_driver_is_selected_by_configuration_and_runs_the_loop() {
    let _host = realtime_host();
    let prefix = unique_prefix("sdkm");
    let dir = tmp_dir("sdkm");
    let r = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "realtime", "--quiet"])
        .args(["--duration", "0.3", "--set", "plant.driver=mock", "--set"])
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        // The loop, not the host's stalls or the limits, is what this test is about.
        .args(NOT_ABOUT_SAFETY)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(s["timing"]["plant"]["cycles"], 301);
    assert_eq!(s["timing"]["plant"]["faults"], serde_json::json!([]));
    // The controller answered the mock drive's samples (at least 95 % of them: the run's
    // `completed`).
    assert!(s["timing"]["controller"]["cycles"].as_u64().unwrap() >= 286);
    assert_eq!(s["completed"], true, "{s:#}");
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The example driver crate (`examples/custom_driver`, which depends on the driver SDK alone).
/// `cargo test --workspace` builds its binary next to this test's (the crate has tests of its
/// own); run alone, this test has cargo build it for this test's profile.
fn custom_driver() -> std::path::PathBuf {
    let bin_dir = std::path::Path::new(hfpc()).parent().unwrap().to_path_buf();
    let exe = bin_dir.join("custom-driver");
    if exe.is_file() && !older_than_its_sources(&exe) {
        return exe;
    }
    let mut cmd = Command::new(env!("CARGO"));
    cmd.args([
        "build",
        "--quiet",
        "-p",
        "hfpc-custom-driver",
        "--manifest-path",
    ])
    .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"));
    if bin_dir.ends_with("release") {
        cmd.arg("--release");
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(exe.is_file(), "{} missing after cargo build", exe.display());
    exe
}

/// True when a source of the example or of the SDK changed after `exe` was linked.
fn older_than_its_sources(exe: &std::path::Path) -> bool {
    fn newest(dir: &std::path::Path, t: &mut std::time::SystemTime) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                newest(&p, t);
            } else if let Ok(m) = e.metadata().and_then(|m| m.modified()) {
                *t = (*t).max(m);
            }
        }
    }
    let built = std::fs::metadata(exe).and_then(|m| m.modified()).unwrap();
    let mut t = std::time::SystemTime::UNIX_EPOCH;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    for dir in [
        "examples/custom_driver/src",
        "crates/hfpc-driver/src",
        "crates/hfpc-bus/src",
        "crates/hfpc-rt/src",
        "crates/hfpc-msgs/src",
        "crates/hfpc-settings/src",
    ] {
        newest(&root.join(dir), &mut t);
    }
    t > built
}

/// The example's settings file: bus, timing, limits and its own [drive] section, no physics.
const DRIVER_TOML: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/examples/custom_driver/driver.toml"
);

#[test]
fn the_driver_settings_have_no_plant_physics_sections() {
    let text = std::fs::read_to_string(DRIVER_TOML).unwrap();
    let t: toml::Table = toml::from_str(&text).unwrap();
    let mut keys: Vec<&str> = t.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(keys, ["bus", "drive", "limits", "log_format", "timing"]);
    for physics in [
        "robot",
        "motors",
        "task",
        "contact",
        "plant",
        "controller",
        "adaptation",
    ] {
        assert!(!t.contains_key(physics), "{physics}");
    }
}

/// The example driver, the unchanged estimator and controller (with `service_sets`) in
/// `mode` for `duration_s`, in their own prefix, watched: `check` gets the watcher and the
/// driver's pid, then every process is stopped and must exit 0.
fn with_example_deployment(
    tag: &str,
    mode: &str,
    duration_s: f64,
    service_sets: &[&str],
    check: impl FnOnce(&mut Watcher, u32),
) {
    let example = custom_driver();
    // Real time must not share the 2 cores with CPU-heavy tests; lockstep may.
    let _host = if mode == "realtime" {
        realtime_host()
    } else {
        busy_host()
    };
    let prefix = unique_prefix(tag);
    let mut w = Watcher::new(&prefix);
    let drv = Command::new(&example)
        .args(["--config", DRIVER_TOML, "--mode", mode, "--duration"])
        .arg(duration_s.to_string())
        .arg("--set")
        .arg(format!("bus.iceoryx2_prefix=\"{prefix}\""))
        // A watchdog longer than any host stall seen here (71 ms at most), that a driver nobody
        // answers still trips within the 500 periods waited for below.
        .args(["--set", "timing.watchdog_missed_commands=250"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut g = Guard(vec![
        spawn(Role::Estimator, &prefix, mode, duration_s, service_sets),
        spawn(Role::Controller, &prefix, mode, duration_s, service_sets),
        drv,
    ]);
    check(&mut w, g.0[2].id());
    drop(w);
    for c in g.0.iter_mut() {
        sigterm(c);
        assert!(wait_exit(c, Duration::from_secs(5)).success());
    }
    remove_prefix_files(&prefix);
}

#[test]
fn an_out_of_tree_rust_driver_plays_the_plant() {
    with_example_deployment("sdkx", "realtime", 60.0, &NOT_ABOUT_SAFETY, |w, pid| {
        let p = w.wait_for(Role::Plant, BOUND, |d| {
            d.service_state() == ServiceState::Running && d.cycles > 500
        });
        assert_eq!(p.pid, pid);
        assert_eq!(
            p.fault_bits & FAULT_WATCHDOG,
            0,
            "the controller answers: {p:?}"
        );
        let c = w.wait_for(Role::Controller, BOUND, |d| d.cycles > 200);
        assert_eq!(c.refused_inputs, 0);
    });
}

/// In lockstep the same driver, the unchanged controller and estimator run a fixed number of
/// periods to the end: every sample answered, nothing refused, every process exits 0.
#[test]
fn an_out_of_tree_rust_driver_runs_in_lockstep_to_the_end() {
    // The drive's joints do not move: the controller's tracking-error stop is not what this
    // test is about.
    let off = ["--set", "safety.max_tracking_error_m=1e3"];
    with_example_deployment("sdkl", "lockstep", 0.2, &off, |w, pid| {
        let p = w.wait_for(Role::Plant, BOUND, |d| {
            d.service_state() == ServiceState::Finished
        });
        assert_eq!(p.pid, pid);
        assert_eq!(p.cycles, 201, "samples 0 ..= 200 answered: {p:?}");
        assert_eq!(p.refused_inputs, 0);
        assert_eq!(p.fault_bits & FAULTS_FATAL, 0, "{p:?}");
        let c = w.wait_for(Role::Controller, BOUND, |d| d.cycles >= 201);
        assert_eq!(c.refused_inputs, 0);
    });
}
