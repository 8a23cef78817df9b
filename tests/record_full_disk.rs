//! `hfpc run --record` onto a full disk (a 1 MiB tmpfs, mounted here; the test needs the
//! privilege to mount one): the recording stops with a clear error, the run goes on and writes
//! its summary, and the file is readable up to its last complete chunk.

mod common;

use common::*;
use hfpc_record::Recording;
use std::process::Command;

/// Unmounts the tmpfs however the test ends.
struct Mount(std::path::PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

#[test]
fn recording_onto_a_full_disk_stops_the_recording_not_the_run() {
    let _host = busy_host();
    let dir = tmp_dir("fulldisk");
    let disk = dir.join("disk");
    std::fs::create_dir_all(&disk).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=1m", "tmpfs"])
        .arg(&disk)
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        tool_missing("mounting a tmpfs", "run the tests as root (mount -t tmpfs)");
        return;
    }
    let _mount = Mount(disk.clone());
    let prefix = unique_prefix("fulldisk");
    let mcap = disk.join("run.mcap");
    let out = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
        .args(["--duration", "4", "--set"])
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .arg("--out")
        .arg(dir.join("run"))
        .arg("--record")
        .arg(&mcap)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stderr}");
    assert!(out.status.success(), "the run itself must go on: {stderr}");
    assert!(stderr.contains("the recording failed"), "{stderr}");
    assert!(stderr.contains("No space left"), "{stderr}");
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("run/summary.json")).expect("the summary is written"),
    )
    .unwrap();
    assert_eq!(summary["completed"], true, "{summary}");
    let rec = Recording::read(&mcap).expect("readable up to the full disk");
    let torn = rec.torn.clone().expect("cut short by the full disk");
    let n = rec.joint_states.len() as u64;
    println!("{torn}; {n} joint states of 4001 read");
    assert!(n > 0 && n < 4001, "{n}");
    let seqs: Vec<u64> = rec.joint_states.iter().map(|s| s.msg.header.seq).collect();
    assert_eq!(seqs, (1..=n).collect::<Vec<_>>());
    assert_only_global_mgmt_left(&prefix);
    remove_prefix_files(&prefix);
    drop(_mount);
    let _ = std::fs::remove_dir_all(&dir);
}
