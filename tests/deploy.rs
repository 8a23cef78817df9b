//! Deployment: the systemd units pass `systemd-analyze verify`, rendered as
//! `deploy/install.sh` installs them, against the built binaries (`deploy/verify.sh`).
//! Where systemd-analyze is not installed it says so and returns, except under CI (`CI` set),
//! where that fails: `.ci/run` installs it.

mod common;

use std::path::Path;
use std::process::Command;

#[test]
fn systemd_units_verify() {
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_err()
    {
        common::tool_missing("systemd-analyze", "apt-get install -y systemd");
        return;
    }
    let bin = Path::new(env!("CARGO_BIN_EXE_hfpc-plant"))
        .parent()
        .unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/verify.sh");
    let out = Command::new("bash").arg(script).arg(bin).output().unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
