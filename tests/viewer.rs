//! The Foxglove viewer with real processes: a Foxglove WebSocket client (Python `websockets`)
//! on a lockstep `hfpc run --foxglove`, and the well-known channels of its recording read by
//! the official Python MCAP reader; both check the link frames against `hfpc model eval`.

mod common;

use common::*;
use hfpc_record::{MessageKind, Recording};
use std::process::Command;

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/robots/paper4dof.urdf");
const LAYOUT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/config/foxglove/hfpc-layout.json"
);

fn script(name: &str) -> String {
    format!("{}/tests/python/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn run_python(args: &[&str]) -> String {
    let out = Command::new("python3").args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn a_foxglove_client_sees_the_arm_of_a_lockstep_run_and_so_does_its_recording() {
    if !python_has(
        "Foxglove WebSocket check",
        "websockets, numpy, mcap.reader, jsonschema",
        "pip install websockets==17.4 mcap==1.6.0 jsonschema==4.26.0 numpy",
    ) {
        return;
    }
    let _host = busy_host();
    let prefix = unique_prefix("view");
    let dir = tmp_dir("view");
    let d = dir.to_string_lossy().into_owned();
    let out = run_python(&[
        &script("foxglove_ws_check.py"),
        "--hfpc",
        hfpc(),
        "--config",
        CONFIG,
        "--prefix",
        &prefix,
        "--out",
        &d,
        "--duration",
        "1.0",
        "--urdf",
        URDF,
        "--lock",
        "joint4=0",
        "--root",
        ROOT,
    ]);
    eprint!("{out}");

    // The same run's recording: the bus channels as before, plus the well-known ones.
    let mcap = dir.join("run.mcap");
    let rec = Recording::read(&mcap).unwrap();
    let bus: Vec<_> = rec
        .channels
        .iter()
        .filter(|c| MessageKind::from_type_name(&c.schema_name).is_some())
        .collect();
    assert_eq!(bus.len(), 8, "{:?}", rec.channels);
    assert_eq!(
        rec.channel(&format!("{ROOT}/joint_state"))
            .map(|c| c.messages),
        Some(1001)
    );
    let known: Vec<_> = rec
        .channels
        .iter()
        .filter(|c| c.topic.starts_with(&format!("{ROOT}/foxglove/")))
        .map(|c| (c.schema_name.as_str(), c.messages))
        .collect();
    assert_eq!(known.len(), 4, "{known:?}");
    // Transforms at 100 Hz of the simulated clock over 1 s: samples 0, 10, …, 1000 ms (the reference leaves its start
    // point after the 0.5 s hold, so both paths grow).
    assert!(
        known.contains(&("foxglove.FrameTransforms", 101)),
        "{known:?}"
    );
    let out = run_python(&[
        &script("foxglove_mcap_check.py"),
        "--file",
        &mcap.to_string_lossy(),
        "--hfpc",
        hfpc(),
        "--urdf",
        URDF,
        "--lock",
        "joint4=0",
        "--root",
        ROOT,
        "--layout",
        LAYOUT,
    ]);
    eprint!("{out}");
    let viewer = std::fs::read_to_string(dir.join("run/viewer.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&viewer).unwrap();
    assert_eq!(v["received"][format!("{ROOT}/joint_state")], 1001, "{v}");
    assert_eq!(v["refused"], 0, "{v}");
    let (services, nodes) = leftovers(&prefix);
    assert!(services.is_empty() && nodes == 0, "{services:?} {nodes}");
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_viewer_address_is_refused_before_anything_starts() {
    let prefix = unique_prefix("viewbad");
    let dir = tmp_dir("viewbad");
    for addr in ["127.0.0.1:notaport", "127.0.0.1:70000"] {
        let r = Command::new(hfpc())
            .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
            .args(["--duration", "0.1", "--set"])
            .arg(format!("runtime.iceoryx2_prefix={prefix}"))
            .args(["--foxglove", addr, "--out"])
            .arg(dir.join("run"))
            .output()
            .unwrap();
        assert_eq!(r.status.code(), Some(2), "{addr}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(addr) && err.contains("port"), "{err}");
        assert!(!dir.join("run/summary.json").exists());
    }
    let v = Command::new(hfpc())
        .args(["view", "--config", CONFIG, "--addr", "nohost:"])
        .output()
        .unwrap();
    assert_eq!(v.status.code(), Some(2));
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn hfpc_view_attaches_to_a_deployment_as_its_own_process() {
    let _host = busy_host();
    let prefix = unique_prefix("viewproc");
    let dir = tmp_dir("viewproc");
    let set = format!("runtime.iceoryx2_prefix={prefix}");
    let mut view = Command::new(hfpc())
        .args(["view", "--config", CONFIG, "--addr", "127.0.0.1:0"])
        .args(["--mode", "lockstep", "--duration", "120", "--set", &set])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // The first stdout line says where it listens: the viewer is up and subscribed.
    let mut stdout = std::io::BufReader::new(view.stdout.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut stdout, &mut line).unwrap();
    assert!(
        line.starts_with("hfpc view: Foxglove WebSocket on ws://127.0.0.1:"),
        "{line}"
    );
    let r = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
        .args(["--duration", "0.3", "--set", &set, "--out"])
        .arg(dir.join("run"))
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    sigterm(&view);
    let status = wait_exit(&mut view, std::time::Duration::from_secs(20));
    assert!(status.success(), "{status:?}");
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stdout, &mut rest).unwrap();
    let v: serde_json::Value = serde_json::from_str(&rest).unwrap();
    assert_eq!(v["received"][format!("{ROOT}/joint_state")], 301, "{v}");
    assert_eq!(v["made"][format!("{ROOT}/foxglove/transforms")], 31, "{v}");
    assert_eq!(v["refused"], 0, "{v}");
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}
