//! `hfpc plant open-loop` end to end: JSON keys, equilibrium hold, exit code 2 on bad input.

use hfpc_config::Config;
use serde_json::Value;
use std::process::Command;

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/paper.toml");

fn hfpc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hfpc"))
        .args(args)
        .output()
        .expect("run hfpc")
}

fn equilibrium_voltages() -> String {
    let cfg = Config::load(CONFIG.as_ref(), &[]).unwrap();
    let arm = hfpc::cli::plant::arm_from_config(&cfg).unwrap();
    let mut p = hfpc_config::build::plant(Box::new(arm), &cfg).unwrap();
    let s = p
        .reset_to_start(&cfg.task, &hfpc_config::build::initial_state_options(&cfg))
        .unwrap();
    s.voltages_v
        .iter()
        .map(|v| format!("{v}"))
        .collect::<Vec<_>>()
        .join(",")
}

#[test]
fn open_loop_at_equilibrium_prints_the_final_state() {
    let u = equilibrium_voltages();
    let out = hfpc(&[
        "plant",
        "open-loop",
        "--config",
        CONFIG,
        "--voltages",
        &u,
        "--duration",
        "0.2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1);
    let v: Value = serde_json::from_str(text.trim()).unwrap();
    assert_eq!(v["t"].as_f64(), Some(0.2));
    for key in ["q", "qd", "current_a"] {
        assert_eq!(v[key].as_array().map(|a| a.len()), Some(3), "{key}");
    }
    assert_eq!(v["in_contact"], Value::Bool(true));
    assert!((v["normal_force_n"].as_f64().unwrap() - 10.0).abs() < 1e-6);
    assert!(v["penetration_m"].as_f64().unwrap().abs() < 1e-12);
    let q0 = v["q"][0].as_f64().unwrap();
    assert!((q0 - 0.342950592).abs() < 1e-8, "{q0}");
}

#[test]
fn open_loop_without_contact_or_gravity() {
    let out = hfpc(&[
        "plant",
        "open-loop",
        "--config",
        CONFIG,
        "--voltages",
        "0,6,0",
        "--duration",
        "0.05",
        "--contact",
        "none",
        "--gravity",
        "off",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["in_contact"], Value::Bool(false));
    assert_eq!(v["normal_force_n"].as_f64(), Some(0.0));
    assert!(v["qd"][1].as_f64().unwrap() > 0.0);
}

#[test]
fn bad_input_exits_2_with_a_message() {
    let cases: [(&[&str], &str); 5] = [
        (&["--voltages", "1,nan,0", "--duration", "1"], "--voltages"),
        (&["--voltages", "1,2", "--duration", "1"], "3 motors"),
        (&["--voltages", "1,2,3", "--duration", "-1"], "--duration"),
        (&["--voltages", "1,2,3", "--duration", "x"], "--duration"),
        (
            &[
                "--voltages",
                "1,2,3",
                "--duration",
                "1",
                "--set",
                "plant.step_s=0",
            ],
            "plant.step_s",
        ),
    ];
    for (extra, needle) in cases {
        let mut args = vec!["plant", "open-loop", "--config", CONFIG];
        args.extend_from_slice(extra);
        let out = hfpc(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(out.stdout.is_empty());
    }
    let out = hfpc(&[
        "plant",
        "open-loop",
        "--config",
        "/nonexistent.toml",
        "--voltages",
        "0,0,0",
        "--duration",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nonexistent"));
}
