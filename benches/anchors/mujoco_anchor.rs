//! MuJoCo as a same-run anchor of the plant step: `benches/anchors/mujoco/mujoco_step.py`
//! (the MuJoCo driver's model of the same plant, stepped by `mujoco.rollout`) as a child
//! process, one timed batch per request. Needs a Python with `mujoco` (pip `mujoco==3.3.7`,
//! which .ci/run installs): `HFPC_MUJOCO_PYTHON`, else `python3`.

use std::path::Path;
use std::process::Command;

use super::LineServer;

/// The MuJoCo version the anchor figures were taken with (pip `mujoco`).
pub const EXPECTED_VERSION: &str = "3.3.7";

/// Starts the probe on `config` (a deployment TOML such as config/paper.toml).
pub fn start(config: &Path) -> Result<LineServer, String> {
    let python = std::env::var("HFPC_MUJOCO_PYTHON").unwrap_or_else(|_| "python3".into());
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/anchors/mujoco/mujoco_step.py");
    let check = Command::new(&python)
        .args(["-c", "import mujoco"])
        .output()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    if !check.status.success() {
        return Err(format!(
            "{python} cannot import mujoco (pip install mujoco=={EXPECTED_VERSION}): {}",
            String::from_utf8_lossy(&check.stderr).trim()
        ));
    }
    LineServer::spawn(
        Command::new(&python).arg(script).arg(config),
        "ready ",
        "mujoco_step.py",
    )
}
