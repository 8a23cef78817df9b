//! Host stall or dead peer, with real processes in real time (docs/safety.md, "Host stalls").
//!
//! A host stall stops every process at once: SIGSTOP of all three services together, SIGCONT
//! after 5, 30 or 80 ms. The run must go on as if nothing had happened to the peers: no
//! watchdog, no stale-input stop, the run completes and is stable, and the stall is counted.
//! A controller stopped alone is a dead peer for as long as it is stopped: the plant runs on
//! time, so its watchdog trips after `runtime.watchdog_missed_commands` periods and the
//! voltages go to 0 V.
//!
//! The limits under test (the watchdog, the stale-input stop) keep their configured values;
//! only the limits these tests are not about (tracking error, contact loss) are relaxed.
//! Every test holds the host lock; measured figures are printed (`-- --nocapture`), the
//! assertions are on behaviour and on counts of periods.

mod common;

use common::*;
use hfpc_bus::*;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BOUND: Duration = Duration::from_secs(60);
const PERIOD_NS: u64 = 1_000_000;

/// Limits these tests are not about: a stall holds the commands in force, so the arm drifts
/// for the length of the stall; the tracking and contact stops must not be what is tested.
const UNRELATED: [&str; 4] = [
    "--set",
    "safety.max_tracking_error_m=inf",
    "--set",
    "safety.max_contact_loss_s=inf",
];

fn kill(pid: u32, sig: i32) {
    // SAFETY: kill(2) on a service process this test started (through `hfpc run`).
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

/// `hfpc run` in real time; all three services are stopped together for `stop` once the
/// plant has run `after_cycles` periods. Returns the summary.
fn run_with_host_stall(stop: Duration) -> serde_json::Value {
    let _host = realtime_host();
    let prefix = unique_prefix("hstall");
    let dir = tmp_dir("hstall");
    let mut w = Watcher::new(&prefix);
    let run = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "realtime", "--quiet"])
        .args(["--duration", "2.5", "--set"])
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .args(UNRELATED)
        .arg("--out")
        .arg(&dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut g = Guard(vec![run]);
    let p = w.wait_for(Role::Plant, BOUND, |d| {
        d.service_state() == ServiceState::Running && d.cycles > 1000
    });
    let c = w.wait_for(Role::Controller, BOUND, |d| d.cycles > 0);
    let e = w.wait_for(Role::Estimator, BOUND, |d| d.cycles > 0);
    let pids = [p.pid, c.pid, e.pid];
    assert!(pids.iter().all(|&x| x > 0), "{pids:?}");
    let t0 = Instant::now();
    for &pid in &pids {
        kill(pid, libc::SIGSTOP);
    }
    std::thread::sleep(stop);
    for &pid in &pids {
        kill(pid, libc::SIGCONT);
    }
    let stopped = t0.elapsed();
    let out = g.0.remove(0).wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    let t = &s["timing"];
    println!(
        "host stall of {:.1} ms (SIGSTOP..SIGCONT of all three): plant {} stall(s), longest \
         {:.1} ms, misses {}; controller {} stall(s), longest {:.1} ms, misses {}; estimator \
         {} stall(s); position error max after transients {:.3} mm, force RMS after \
         transients {:.3} N",
        stopped.as_secs_f64() * 1e3,
        t["plant"]["host_stalls"],
        t["plant"]["longest_host_stall_ns"].as_f64().unwrap_or(0.0) * 1e-6,
        t["plant"]["deadline_misses"],
        t["controller"]["host_stalls"],
        t["controller"]["longest_host_stall_ns"]
            .as_f64()
            .unwrap_or(0.0)
            * 1e-6,
        t["controller"]["deadline_misses"],
        t["estimator"]["host_stalls"],
        s["position_error_max_after_transients_m"]
            .as_f64()
            .unwrap_or(f64::NAN)
            * 1e3,
        s["force_error_rms_after_transients_n"]
            .as_f64()
            .unwrap_or(f64::NAN),
    );
    assert!(out.status.success(), "hfpc run: {:?}\n{stderr}", out.status);
    assert!(s["fault"].is_null(), "{}", s["fault"]);
    assert_eq!(s["completed"], true, "{text}");
    assert_eq!(s["stable"], true, "{text}");
    for role in ["plant", "controller", "estimator"] {
        assert_eq!(t[role]["faults"], serde_json::json!([]), "{role}: {text}");
    }
    // The plant was stopped for at least `stop`: it woke for the tick due while it was stopped
    // at least `stop` − T late, a stall it counted.
    let plant = &t["plant"];
    assert!(plant["host_stalls"].as_u64().unwrap() >= 1, "{plant}");
    let floor_ns = (stop.as_nanos() as u64).saturating_sub(PERIOD_NS);
    assert!(
        plant["longest_host_stall_ns"].as_u64().unwrap() >= floor_ns,
        "{plant}"
    );
    drop(w);
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
    s
}

#[test]
fn all_services_stopped_together_for_5_ms_ride_through() {
    run_with_host_stall(Duration::from_millis(5));
}

#[test]
fn all_services_stopped_together_for_30_ms_ride_through() {
    run_with_host_stall(Duration::from_millis(30));
}

#[test]
fn all_services_stopped_together_for_80_ms_ride_through() {
    // Beyond the watchdog (20 periods) and the stale-input age (50 ms): both would trip if the
    // stall were taken for a dead peer.
    run_with_host_stall(Duration::from_millis(80));
}

#[test]
fn the_controller_stopped_alone_is_a_dead_peer_and_trips_the_watchdog() {
    let _host = realtime_host();
    let prefix = unique_prefix("cstop");
    let relaxed = [
        "--set",
        "safety.max_tracking_error_m=0.5",
        "--set",
        "safety.max_contact_loss_s=inf",
    ];
    let mut w = Watcher::new(&prefix);
    let applied = Applied::new(&prefix);
    let g = Guard(vec![
        spawn(Role::Estimator, &prefix, "realtime", 60.0, &relaxed),
        spawn(Role::Controller, &prefix, "realtime", 60.0, &relaxed),
        spawn(Role::Plant, &prefix, "realtime", 60.0, &relaxed),
    ]);
    w.wait_for(Role::Plant, BOUND, |d| {
        d.service_state() == ServiceState::Running && d.cycles > 500
    });
    applied.wait_for(BOUND, 0, is_driving);
    let watchdog = 20_u64;
    let seq_at_stop = applied.snapshot().last().unwrap().header.seq;
    signal(&g.0[1], libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(40));
    signal(&g.0[1], libc::SIGCONT);
    let p = w.wait_for(Role::Plant, BOUND, |d| d.fault_bits & FAULT_WATCHDOG != 0);
    assert_eq!(p.last_fault, FAULT_WATCHDOG);
    let zero = applied.wait_for(BOUND, seq_at_stop, is_zero);
    let log = applied.snapshot();
    let last_driven = log
        .iter()
        .rev()
        .find(|m| is_driving(m) && m.header.seq < zero.header.seq)
        .copied()
        .expect("a driven sample before the zero one");
    let periods = zero.header.seq - last_driven.answers_seq;
    // Periods the plant itself served late (published more than half a period behind its
    // instant) may have been taken for a host stall and not counted (each can excuse the
    // command of its own period and of the one before): on a quiet host there are none and
    // the count is exact.
    let late = log
        .iter()
        .filter(|m| m.header.seq > last_driven.answers_seq && m.header.seq <= zero.header.seq)
        .filter(|m| m.header.sent_ns.saturating_sub(m.header.stamp_ns) > PERIOD_NS / 2)
        .count() as u64;
    println!(
        "controller stopped alone for 40 ms: 0 V {periods} periods after the last answered \
         sample (watchdog = {watchdog}; plant periods served late in between: {late})"
    );
    assert!(
        (watchdog + 1..=watchdog + 1 + 2 * late).contains(&periods),
        "zeroed {periods} periods after the last command (watchdog {watchdog}, {late} late)"
    );
    // Latched: the controller is back, its commands flow, the plant stays at 0 V.
    let c = w.wait_for(Role::Controller, BOUND, |d| d.cycles > 0);
    let later = w.wait_for(Role::Plant, BOUND, |d| d.cycles > p.cycles + 100);
    assert_ne!(later.fault_bits & FAULT_WATCHDOG, 0);
    let after: Vec<_> = applied
        .snapshot()
        .into_iter()
        .filter(|m| m.header.seq > zero.header.seq)
        .collect();
    assert!(after.len() > 50 && after.iter().all(is_zero), "{c:?}");
    drop(w);
    drop(applied);
    drop(g);
    remove_prefix_files(&prefix);
}
