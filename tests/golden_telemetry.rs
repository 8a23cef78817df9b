//! The paper's experiment run as three processes in lockstep gives one exact telemetry table.
//!
//! Lockstep is simulated time: nothing in it depends on the wall clock, so its `telemetry.csv`
//! is a pure function of the code and `config/paper.toml`. Its SHA-256 is pinned here so that a
//! change meant to move code (crate boundaries, wiring, message conversions) cannot change a
//! single printed digit unnoticed. A change to the physics, the control law or the telemetry
//! columns changes the hash on purpose: re-pin it then, and say why in the commit.

mod common;

use common::*;
use sha2::{Digest, Sha256};
use std::process::Command;

/// SHA-256 of `telemetry.csv` of `hfpc run --config config/paper.toml --mode lockstep`.
const PAPER_LOCKSTEP_TELEMETRY_SHA256: &str =
    "bcc19cb331bad453b1c71978772c94c5afb2b78d098e74bbaedab20f980e9c93";

#[test]
fn paper_lockstep_telemetry_is_pinned() {
    let prefix = unique_prefix("golden");
    let dir = tmp_dir("golden");
    let r = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
        .arg("--set")
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let csv = std::fs::read(dir.join("telemetry.csv")).unwrap();
    let rows = csv.iter().filter(|&&b| b == b'\n').count();
    assert!(
        rows > 4000,
        "a whole run has one row per period, got {rows}"
    );
    let hash: String = Sha256::digest(&csv)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(hash, PAPER_LOCKSTEP_TELEMETRY_SHA256, "{rows} rows");
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}
