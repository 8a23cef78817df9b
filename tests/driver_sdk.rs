//! The driver SDK (docs/driver.md §9): the mock driver selected by configuration alone, and an
//! out-of-tree driver (examples/custom_driver.rs) serving the role `plant` to the unchanged
//! controller and estimator. Real processes, own prefixes, bounded waits.

mod common;

use common::*;
use hfpc_bus::*;
use std::process::{Command, Stdio};
use std::time::Duration;

const BOUND: Duration = Duration::from_secs(30);

#[test]
fn the_mock_driver_is_selected_by_configuration_and_runs_the_loop() {
    let prefix = unique_prefix("sdkm");
    let dir = tmp_dir("sdkm");
    let r = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "realtime", "--quiet"])
        .args(["--duration", "0.3", "--set", "plant.driver=mock", "--set"])
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(s["timing"]["plant"]["cycles"], 301);
    assert_eq!(s["timing"]["plant"]["faults"], serde_json::json!([]));
    assert!(s["timing"]["controller"]["cycles"].as_u64().unwrap() > 150);
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_out_of_tree_rust_driver_plays_the_plant() {
    let example = std::path::Path::new(hfpc())
        .parent()
        .unwrap()
        .join("examples/custom_driver");
    if !example.is_file() {
        panic!(
            "{} missing: cargo test builds the examples",
            example.display()
        );
    }
    let prefix = unique_prefix("sdkx");
    let mut w = Watcher::new(&prefix);
    let drv = Command::new(&example)
        .args(["--config", CONFIG, "--mode", "realtime", "--duration", "60"])
        .arg("--set")
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut g = Guard(vec![
        spawn(Role::Estimator, &prefix, "realtime", 60.0, &[]),
        spawn(Role::Controller, &prefix, "realtime", 60.0, &[]),
        drv,
    ]);
    let p = w.wait_for(Role::Plant, BOUND, |d| {
        d.service_state() == ServiceState::Running && d.cycles > 200
    });
    assert_eq!(p.pid, g.0[2].id());
    assert_eq!(
        p.fault_bits & FAULT_WATCHDOG,
        0,
        "the controller answers: {p:?}"
    );
    let c = w.wait_for(Role::Controller, BOUND, |d| d.cycles > 200);
    assert_eq!(c.refused_inputs, 0);
    drop(w);
    for c in g.0.iter_mut() {
        sigterm(c);
        assert!(wait_exit(c, Duration::from_secs(5)).success());
    }
    remove_prefix_files(&prefix);
}
