//! The MuJoCo plant driver (drivers/mujoco, docs/driver.md): a second, independent plant.
//!
//! - Physics cross-check without the bus: the same constant voltages from the spec §4 start,
//!   held for 0.2 s, through `hfpc plant open-loop` (Rust RK4) and the driver's `--open-loop`
//!   (MuJoCo): joint positions, currents and the contact force agree.
//! - Closed loop: a short (1 s) lockstep run of `hfpc run --plant external` with the MuJoCo
//!   driver as the plant, rigid and compliant: the unchanged controller keeps the contact, the
//!   error stays bounded and the metrics agree with `hfpc simulate` (the Rust plant).
//!
//! Skips (passes with a message) only when python3 or the `mujoco` / `iceoryx2` /
//! `hfpc_contract` Python packages are missing (`pip install iceoryx2==0.10.0 mujoco==3.3.7`,
//! `python3 -m pip install ./python`), and never under CI (`CI` set), where that fails.

mod common;

use common::{busy_host, hfpc, tmp_dir, unique_prefix, wait_exit, CONFIG};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

const DRIVER: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/drivers/mujoco/hfpc_mujoco_driver.py"
);

fn python_ready(test: &str) -> bool {
    common::python_has(
        test,
        "mujoco, iceoryx2, hfpc_contract",
        &format!(
            "pip install iceoryx2==0.10.0 mujoco==3.3.7; {}",
            common::PIP_CONTRACT
        ),
    )
}

fn json_of(out: &std::process::Output, what: &str) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{what} failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or("");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{what}: bad JSON ({e}): {text}"))
}

fn vec3(v: &serde_json::Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("no `{key}` in {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn num(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no number `{key}` in {v}"))
}

/// Rust plant and MuJoCo plant, same start, same voltages: (rust, mujoco) final states.
fn open_loop_pair(contact: &str, delta_v: [f64; 3]) -> (serde_json::Value, serde_json::Value) {
    // The start voltages u0 = R i(0) from the Rust plant's start.
    let start = Command::new(hfpc())
        .args(["plant", "open-loop", "--config", CONFIG, "--voltages=0,0,0"])
        .args(["--duration", "0", "--contact", contact])
        .output()
        .unwrap();
    let i0 = vec3(
        &json_of(&start, "hfpc plant open-loop (start)"),
        "current_a",
    );
    let u: Vec<String> = i0
        .iter()
        .zip(delta_v)
        .map(|(i, d)| format!("{}", 11.5 * i + d))
        .collect();
    let u = u.join(",");
    let rust = Command::new(hfpc())
        .args(["plant", "open-loop", "--config", CONFIG])
        .arg(format!("--voltages={u}"))
        .args(["--duration", "0.2", "--contact", contact])
        .output()
        .unwrap();
    let mj = Command::new("python3")
        .args([DRIVER, "--config", CONFIG, "--contact", contact])
        .arg(format!("--open-loop={u}"))
        .args(["--duration", "0.2"])
        .output()
        .unwrap();
    (
        json_of(&rust, "hfpc plant open-loop"),
        json_of(&mj, "hfpc_mujoco_driver.py --open-loop"),
    )
}

fn assert_close(what: &str, a: &[f64], b: &[f64], tol: f64) {
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol,
            "{what}[{k}]: Rust {x} vs MuJoCo {y} (|diff| {:.3e} > {tol:.1e})",
            (x - y).abs()
        );
    }
}

#[test]
fn mujoco_physics_matches_the_rust_plant_open_loop() {
    if !python_ready("mujoco_physics_matches_the_rust_plant_open_loop") {
        return;
    }
    let _host = busy_host();
    // (contact, voltage change from equilibrium, tolerances q, i (A), λ (N)). Free motion and
    // the compliant contact agree to the integration error (second order, ~1e-9 here); the
    // rigid contact to the Baumgarte drift MuJoCo's constraint leaves (it omits J̇q̇).
    let cases: [(&str, [f64; 3], f64, f64, f64); 3] = [
        ("none", [3.0, -4.0, 5.0], 1e-7, 1e-6, 0.0),
        ("compliant", [1.0, 2.0, -2.0], 1e-7, 1e-6, 1e-3),
        ("rigid", [1.0, 2.0, -2.0], 3e-6, 1e-5, 5e-3),
    ];
    for (contact, dv, tol_q, tol_i, tol_f) in cases {
        let (rust, mj) = open_loop_pair(contact, dv);
        // The motion is real: q moved by much more than the tolerance.
        let q0 = vec3(&mj["start"], "q0");
        let moved = vec3(&rust, "q")
            .iter()
            .zip(&q0)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(moved > 1e3 * tol_q, "{contact}: q moved only {moved}");
        assert_close(
            &format!("{contact} q"),
            &vec3(&rust, "q"),
            &vec3(&mj, "q"),
            tol_q,
        );
        assert_close(
            &format!("{contact} current_a"),
            &vec3(&rust, "current_a"),
            &vec3(&mj, "current_a"),
            tol_i,
        );
        let (fr, fm) = (num(&rust, "normal_force_n"), num(&mj, "normal_force_n"));
        assert!(
            (fr - fm).abs() <= tol_f,
            "{contact} λ: Rust {fr} vs MuJoCo {fm}"
        );
        if contact != "none" {
            assert!(fm > 1.0, "{contact}: the tool presses ({fm} N)");
        }
    }
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    serde_json::from_str(&text).unwrap()
}

/// `hfpc run --plant external` + the MuJoCo driver, lockstep, `duration_s`, config overrides
/// `extra`; the summary.
fn external_run(contact: &str, duration_s: f64, extra: &[&str]) -> serde_json::Value {
    let prefix = unique_prefix(&format!("mj{contact}"));
    let out = tmp_dir(&format!("mjrun_{contact}"));
    let mut sets = vec![
        format!("runtime.iceoryx2_prefix={prefix}"),
        format!("contact.model={contact}"),
    ];
    sets.extend(extra.iter().map(|s| s.to_string()));
    let mut run = Command::new(hfpc());
    run.args([
        "run", "--config", CONFIG, "--mode", "lockstep", "--plant", "external",
    ])
    .arg("--duration")
    .arg(duration_s.to_string())
    .arg("--out")
    .arg(&out)
    .args(["--quiet", "--driver-timeout", "60"]);
    let mut driver = Command::new("python3");
    driver
        .args([
            DRIVER,
            "--config",
            CONFIG,
            "--mode",
            "lockstep",
            "--exit-after-run",
        ])
        .arg("--duration")
        .arg(duration_s.to_string());
    for s in &sets {
        run.arg("--set").arg(s);
        driver.arg("--set").arg(s);
    }
    let mut run = run
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut driver = driver
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run_status = wait_exit(&mut run, Duration::from_secs(120));
    let driver_status = wait_exit(&mut driver, Duration::from_secs(30));
    let err = |c: &mut std::process::Child| {
        let mut s = String::new();
        if let Some(mut e) = c.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut e, &mut s);
        }
        s
    };
    assert!(
        run_status.success(),
        "hfpc run --plant external ({contact}) failed: {run_status}\n{}\ndriver:\n{}",
        err(&mut run),
        err(&mut driver)
    );
    assert!(
        driver_status.success(),
        "MuJoCo driver ({contact}) failed: {driver_status}\n{}",
        err(&mut driver)
    );
    let s = summary(&out);
    let _ = std::fs::remove_dir_all(&out);
    s
}

fn simulate(contact: &str, duration_s: f64, extra: &[&str]) -> serde_json::Value {
    let out = tmp_dir(&format!("mjsim_{contact}"));
    let st = Command::new(hfpc())
        .args(["simulate", "--config", CONFIG, "--contact", contact])
        .arg("--set")
        .arg(format!("experiment.duration_s={duration_s}"))
        .args(extra.iter().flat_map(|s| ["--set", s]))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success(), "hfpc simulate failed: {st}");
    let s = summary(&out);
    let _ = std::fs::remove_dir_all(&out);
    s
}

#[test]
fn controller_on_the_mujoco_plant_keeps_contact_and_tracks() {
    if !python_ready("controller_on_the_mujoco_plant_keeps_contact_and_tracks") {
        return;
    }
    // Lockstep and CPU-heavy (two plants, three services): never beside a real-time test.
    let _host = busy_host();
    // 1 s: the 0.5 s hold (π1, π2 converge), the first corner and 0.5 s along edge A→B.
    let duration_s = 1.0;
    // The last case: commands latched 0.5 ms after each sample (the real-time timing contract
    // in simulated time), compensated by the controller; the driver honours the same latch.
    let delayed: &[&str] = &["plant.actuation_delay_s=5e-4"];
    for (contact, extra) in [
        ("rigid", &[][..]),
        ("compliant", &[][..]),
        ("rigid", delayed),
    ] {
        let mj = external_run(contact, duration_s, extra);
        let rust = simulate(contact, duration_s, extra);
        assert_eq!(mj["samples"], rust["samples"], "{contact}: sample count");
        assert_eq!(mj["completed"], true, "{contact}: {mj}");
        assert_eq!(mj["stable"], true, "{contact}: {mj}");
        assert_eq!(mj["contact_kept"], true, "{contact}: {mj}");
        assert_eq!(num(&mj, "contact_lost_s"), 0.0, "{contact}");
        // The 1 s runs measured here: max error 0.570–0.577 mm, force RMS after transients
        // 0.72–0.74 N on either plant; the bounds leave 13–15 % for a changed controller.
        let e_max = num(&mj, "position_error_max_m");
        assert!(e_max < 0.65e-3, "{contact}: max in-plane error {e_max} m");
        let f_rms = num(&mj, "force_error_rms_after_transients_n");
        assert!(f_rms < 0.85, "{contact}: force error RMS {f_rms} N");
        assert!(num(&mj, "force_min_n") > 2.0, "{contact}: {mj}");
        // The cross-check: the same controller on two independent plants, same metrics. The
        // relative disagreement measured here is at most 0.27 % (RMS error, compliant contact;
        // 0.02–0.24 % for the others); 1 % leaves a factor of 3.7 and fails for a plant whose
        // dynamics, motors or contact differ by a percent.
        for key in [
            "position_error_max_m",
            "position_error_rms_m",
            "force_error_rms_after_transients_n",
            "force_max_n",
        ] {
            let tol = 0.01 * num(&rust, key).abs();
            let (a, b) = (num(&rust, key), num(&mj, key));
            assert!(
                (a - b).abs() <= tol,
                "{contact} {extra:?} {key}: Rust plant {a} vs MuJoCo plant {b}"
            );
        }
    }
}
