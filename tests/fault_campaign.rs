//! A small version of the fault campaign (`tools/fault_campaign.py`, which produces the table of
//! docs/reliability.md): a real `hfpc-plant` in real time against a rogue commander played by
//! the Python contract package — every command field NaN/±inf/huge/negative, wrong counts and
//! flags, seq 0, time stamps in the future and near overflow, answers to past and future
//! samples, a second publisher, a wrong type name, a burst of 10⁵ messages, a subscriber that
//! never reads, kill -9 and restart of the plant; and a real `hfpc-controller` in real time
//! against a rogue plant — every sample field NaN/±inf/huge, wrong joint counts, seq going
//! backwards or jumping far ahead, time stamps in the future and near overflow; a real
//! `hfpc-controller` against a rogue estimator (every estimate field NaN/±inf/huge, a π̂ that
//! is negative or outside the projection set, wrong parameter counts, seq 0, answers to
//! signals not sent, going backwards or jumping, stamps in the future and near overflow, a
//! second publisher, a wrong type name, a burst of 10⁵) and a real `hfpc-estimator` against a
//! rogue controller (the same for every adaptation-signals field and the period); kill -9 of
//! the controller and of the estimator in a running deployment, restarted at once. Asserted:
//! no panic, no invalid value ever applied, commanded, used (the controller's telemetry) or
//! estimated, every refusal counted in the diagnostics, the safe state (0 V) reached where one
//! is due (the estimate held where not) and the recovery path working, on every try.

mod common;

use common::*;
use std::process::Command;

#[test]
fn every_fault_of_the_campaign_is_survived_refused_and_counted() {
    let _host = realtime_host();
    if !python_has(
        "fault campaign",
        "iceoryx2, hfpc_contract",
        &format!("pip install iceoryx2==0.10.0; {PIP_CONTRACT}"),
    ) {
        return;
    }
    let bin_dir = std::path::Path::new(exe(hfpc_bus::Role::Plant))
        .parent()
        .unwrap()
        .to_path_buf();
    let dir = tmp_dir("fcamp");
    let json = dir.join("campaign.json");
    let out = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tools/fault_campaign.py"
        ))
        .arg("--bin-dir")
        .arg(&bin_dir)
        .args(["--config", CONFIG, "--tries", "2", "--seed", "7"])
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect(&text)).unwrap();
    // Why a try did not meet its expectations, per row (the script's JSON).
    let unmet: Vec<String> = v["faults"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|f| f["unmet"].as_array().is_some_and(|u| !u.is_empty()))
        .map(|f| format!("{}: {}", f["fault"], f["unmet"]))
        .collect();
    let text = format!("{text}\nunmet: {unmet:#?}");
    println!("{text}");
    assert_eq!(v["panicked"], false, "{text}");
    let faults = v["faults"].as_array().unwrap();
    // 19 rogue-commander rows, 23 rogue-plant rows, 18 rogue-estimator rows, 35
    // rogue-controller rows, 2 kill -9 rows.
    assert!(faults.len() >= 97, "{text}");
    for row in [
        "kill -9 of the controller, restarted",
        "kill -9 of the estimator, restarted",
    ] {
        assert!(faults.iter().any(|f| f["fault"] == row), "{row}: {text}");
    }
    for prefix in ["sample ", "estimate ", "signals "] {
        assert!(
            faults
                .iter()
                .any(|f| f["fault"].as_str().unwrap().starts_with(prefix)),
            "{prefix}: {text}"
        );
    }
    for f in faults {
        let name = f["fault"].as_str().unwrap();
        assert_eq!(f["invalid_applied"], 0, "{name}: {text}");
        assert_eq!(f["met"], f["tries"], "{name}: {text}");
        assert_eq!(f["survived"], f["tries"], "{name}: {text}");
        let expect = f["expect"].as_str().unwrap();
        if expect.starts_with("refuse") {
            assert!(f["refused"].as_u64().unwrap() > 0, "{name}: {text}");
        }
        if expect == "ignore" || expect.starts_with("stale") {
            assert!(f["missed"].as_u64().unwrap() > 0, "{name}: {text}");
        }
        if expect == "restart" {
            // kill -9: the watchdog's 0 V after a controller kill, the estimator's new
            // instance answering after an estimator kill (time to each measured).
            assert!(f["safe_ms_max"].as_f64().is_some(), "{name}: {text}");
        }
    }
    assert_eq!(v["all_met"], true, "{text}");
    assert!(out.status.success(), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}
