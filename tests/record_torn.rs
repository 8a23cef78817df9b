//! A recording whose writer was killed (`kill -9` of `hfpc run --record` mid-run) is readable up
//! to its last complete chunk: hfpc's reader says what was lost, `hfpc plot` draws the part that
//! was recorded, and the official Python reader reads the same messages.

mod common;

use common::*;
use hfpc_record::Recording;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn a_recording_cut_by_kill9_reads_up_to_its_last_complete_chunk() {
    let _host = busy_host();
    let prefix = unique_prefix("torn");
    let dir = tmp_dir("torn");
    let mcap = dir.join("run.mcap");
    let launcher = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
        .args(["--duration", "6.2", "--set"])
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .arg("--out")
        .arg(dir.join("run"))
        .arg("--record")
        .arg(&mcap)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut guard = Guard(vec![launcher]);
    let mut w = Watcher::new(&prefix);
    // Kill once the run is well under way (more than one chunk interval of messages) and before
    // its end (6.2 s of simulated time take several seconds of lockstep here).
    w.wait_for(hfpc_bus::Role::Plant, Duration::from_secs(60), |d| {
        d.header.sim_time_s > 1.0
    });
    let len_at_kill = std::fs::metadata(&mcap).map(|m| m.len()).unwrap_or(0);
    signal(&guard.0[0], libc::SIGKILL);
    let _ = guard.0[0].wait();
    let killed = Instant::now();
    // The services die with the launcher; wait until they let go of the bus.
    loop {
        w.poll();
        let gone = hfpc_bus::Role::ALL.iter().all(|&r| {
            w.get(r)
                .is_some_and(|d| d.service_state() == hfpc_bus::ServiceState::Stopping)
        });
        if gone || killed.elapsed() > Duration::from_secs(10) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(w);

    let rec = Recording::read(&mcap).expect("a torn recording is readable");
    let torn = rec.torn.clone().expect("the reader reports the torn tail");
    let file_len = std::fs::metadata(&mcap).unwrap().len();
    println!(
        "file {file_len} B (≥ {len_at_kill} B at the kill): {torn}; {} joint states read",
        rec.joint_states.len()
    );
    assert_eq!(torn.readable_bytes + torn.lost_bytes, file_len);
    // At most one chunk (< the writer's 1 MiB buffer) is lost, never the file.
    assert!(torn.lost_bytes < 1 << 20, "{torn}");
    let n = rec.joint_states.len() as u64;
    assert!(n > 0, "no joint state read");
    let seqs: Vec<u64> = rec.joint_states.iter().map(|s| s.msg.header.seq).collect();
    assert_eq!(
        seqs,
        (1..=n).collect::<Vec<_>>(),
        "every sample up to the cut"
    );
    assert!(
        rec.metadata.contains_key(hfpc_record::META_CONFIG),
        "the config metadata (written first) survives"
    );

    // `hfpc plot` draws what was recorded and warns about what was lost.
    let plots = dir.join("plots");
    let out = Command::new(hfpc())
        .arg("plot")
        .arg(&mcap)
        .arg("--out")
        .arg(&plots)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("cut short"), "{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(plots.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(
        summary["recording"]["torn"]["lost_bytes"].as_u64(),
        Some(torn.lost_bytes)
    );
    assert!(plots.join("positions.png").is_file());

    // The official Python reader, streaming, reads the same messages before the cut.
    if python_has(
        "torn MCAP, Python reader",
        "mcap.reader",
        "pip install mcap==1.6.0",
    ) {
        let script = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/python/mcap_torn_check.py"
        );
        let out = Command::new("python3")
            .arg(script)
            .arg(&mcap)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        println!("python: {v}");
        assert!(!v["ended_by"].is_null(), "python read a complete file? {v}");
        for c in &rec.channels {
            assert_eq!(
                v["counts"][&c.topic].as_u64().unwrap_or(0),
                c.messages,
                "{}: {v}",
                c.topic
            );
        }
        assert_eq!(v["contiguous"][format!("{ROOT}/joint_state")], true, "{v}");
    }
    assert_only_global_mgmt_left(&prefix);
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}
