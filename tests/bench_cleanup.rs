//! `hfpc bench` gives every run its own iceoryx2 prefix; it leaves none of them behind in
//! /dev/shm or /tmp/iceoryx2, and it releases the domains a crashed bench run left (dead nodes,
//! their services, the management segment) on its next start.

mod common;

use common::*;
use hfpc_bus::Role;
use std::process::{Command, Stdio};
use std::time::Duration;

/// A pid that no process has any more (a child that ran and was reaped).
fn dead_pid() -> u32 {
    let mut c = Command::new("true").spawn().unwrap();
    let pid = c.id();
    c.wait().unwrap();
    pid
}

/// The bench files in /dev/shm and /tmp/iceoryx2 whose owner pid is `pid`.
fn bench_files_of(pid: u32) -> Vec<std::path::PathBuf> {
    let mut found = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2", "/tmp/iceoryx2/services"] {
        let Ok(rd) = std::fs::read_dir(dir) else {
            continue;
        };
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let fields: Vec<&str> = name.split('_').collect();
            if name.starts_with("hfpcb_") && fields.get(2) == Some(&pid.to_string().as_str()) {
                found.push(e.path());
            }
        }
    }
    found
}

#[test]
fn bench_runs_leave_no_domain_and_release_a_crashed_runs() {
    let _host = busy_host();
    // A bench run that crashed: its owner is gone, and a service of its domain was killed.
    let crashed = format!("hfpcb_crash_{}_0_1_", dead_pid());
    let mut estimator = spawn(Role::Estimator, &crashed, "lockstep", 1.0, &[]);
    let mut w = Watcher::new(&crashed);
    w.wait_for(Role::Estimator, Duration::from_secs(30), |_| true);
    drop(w);
    signal(&estimator, libc::SIGKILL);
    let _ = estimator.wait();
    let before = prefix_files(&crashed);
    assert!(
        before.len() > 1,
        "the killed service left its node and services: {before:?}"
    );

    let child = Command::new(hfpc())
        .args(["bench", "lockstep", "--quick", "--json", "--config", CONFIG])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let after = prefix_files(&crashed);
    assert!(
        after.is_empty(),
        "the crashed run's domain is left: {after:?}"
    );
    let own = bench_files_of(pid);
    assert!(own.is_empty(), "hfpc bench (pid {pid}) left: {own:?}");
}
