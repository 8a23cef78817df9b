//! The example driver refuses unusable settings before it opens anything: exit code 2 and the
//! key named, whether the runtime's own section or the driver's `[drive]` section is wrong.

use std::process::Command;

const SETTINGS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/driver.toml");

fn run(set: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_custom-driver"))
        .args([
            "--config",
            SETTINGS,
            "--mode",
            "lockstep",
            "--duration",
            "0.1",
        ])
        .args(set.iter().flat_map(|s| ["--set", s]))
        // A prefix no deployment uses: if it started, it would wait alone, not disturb one.
        .args([
            "--set",
            "bus.iceoryx2_prefix=\"hfpc_custom_driver_bad_settings_\"",
        ])
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_bad_runtime_setting_names_its_key_and_starts_nothing() {
    let (code, err) = run(&["timing.period_s=0"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("timing.period_s"), "{err}");
}

#[test]
fn a_bad_drive_parameter_names_its_key_and_starts_nothing() {
    let (code, err) = run(&["drive.resistance_ohm=[11.5, 11.5]"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("drive.resistance_ohm"), "{err}");
    let (code, err) = run(&["drive.contact_force_n=\"ten\""]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("drive.contact_force_n"), "{err}");
}

#[test]
fn an_unknown_argument_is_refused() {
    let out = Command::new(env!("CARGO_BIN_EXE_custom-driver"))
        .args(["--config", SETTINGS, "--colour", "red"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--colour"));
}
