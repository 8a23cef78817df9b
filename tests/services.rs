//! The three services as real processes. Every test runs in its own iceoryx2 prefix,
//! waits with bounds, and asserts behaviour, never absolute times.

mod common;

use common::*;
use hfpc_bus::*;
use std::process::Command;
use std::time::Duration;

const BOUND: Duration = Duration::from_secs(30);

fn read_json(p: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap()
}

/// `hfpc simulate` and a lockstep `hfpc run` with the config overrides `sets`: the same summary
/// (to 1e-9) and the same telemetry, byte for byte.
fn lockstep_equals_simulate(tag: &str, sets: &[&str]) {
    let prefix = unique_prefix(tag);
    let dir = tmp_dir(tag);
    let (sim, run) = (dir.join("simulate"), dir.join("run"));
    let set_duration = "experiment.duration_s=0.4";
    let s = Command::new(hfpc())
        .args(["simulate", "--config", CONFIG, "--set", set_duration])
        .args(sets.iter().flat_map(|s| ["--set", s]))
        .arg("--out")
        .arg(&sim)
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let r = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
        .args(["--set", set_duration])
        .args(sets.iter().flat_map(|s| ["--set", s]))
        .arg("--set")
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));

    let a = read_json(&run.join("summary.json"));
    let b = read_json(&sim.join("summary.json"));
    let diff = json_diff(&a, &b, 1e-9, "");
    assert!(diff.is_empty(), "lockstep differs from simulate: {diff:?}");
    assert_eq!(a["mode"], "lockstep");
    let d: f64 = sets
        .iter()
        .find_map(|s| s.strip_prefix("plant.actuation_delay_s="))
        .map_or(0.0, |v| v.parse().unwrap());
    assert_eq!(a["actuation_delay_s"].as_f64(), Some(d));
    assert_eq!(a["samples"], 401);
    for role in ["plant", "controller", "estimator"] {
        assert_eq!(a["timing"][role]["cycles"], 401, "{role}");
        assert_eq!(a["timing"][role]["refused_inputs"], 0, "{role}");
    }
    // The recorded telemetry is the same table, row by row.
    let t1 = std::fs::read_to_string(run.join("telemetry.csv")).unwrap();
    let t2 = std::fs::read_to_string(sim.join("telemetry.csv")).unwrap();
    assert_eq!(t1, t2);
    assert!(run.join("overview.png").is_file());
    let (services, nodes) = leftovers(&prefix);
    assert!(services.is_empty() && nodes == 0, "{services:?} {nodes}");
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lockstep_run_across_processes_equals_simulate() {
    lockstep_equals_simulate("lock", &[]);
}

/// The same with the commands latched 0.5 ms after each sample (the real-time timing contract
/// in simulated time) and the controller compensating it.
#[test]
fn lockstep_with_actuation_delay_equals_simulate() {
    lockstep_equals_simulate("lockd", &["plant.actuation_delay_s=5e-4"]);
}

#[test]
fn short_realtime_run_completes_without_fault() {
    let prefix = unique_prefix("rt");
    let dir = tmp_dir("rt");
    let r = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "realtime", "--quiet"])
        .args(["--duration", "0.5", "--set"])
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        // This test checks the pipeline, not the host: a stall of this shared 2-core machine
        // (tens of ms happen on a shared VM) must not trip the watchdog or the stale-input stops, which
        // tests/faults.rs exercises on purpose.
        .args(["--set", "runtime.watchdog_missed_commands=100000"])
        .args(["--set", "safety.max_input_age_s=5"])
        .args(["--set", "safety.plant_timeout_s=5"])
        .args(["--set", "safety.max_tracking_error_m=inf"])
        .args(["--set", "safety.max_contact_loss_s=inf"])
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let a = read_json(&dir.join("summary.json"));
    assert_eq!(a["mode"], "realtime");
    assert!(a["fault"].is_null(), "{}", a["fault"]);
    // Samples flowed: the plant ran every period, the controller answered most samples (a
    // busy host may make it skip some), the estimator updated.
    let t = &a["timing"];
    assert_eq!(t["plant"]["cycles"], 501);
    let c = t["controller"]["cycles"].as_u64().unwrap();
    assert!(c > 250 && c <= 501, "controller cycles {c}");
    assert!(t["estimator"]["cycles"].as_u64().unwrap() > 250);
    // One telemetry row per answered sample; complete when the last sample was answered (a
    // busy host may make the controller skip some in between).
    assert_eq!(a["samples"].as_u64().unwrap(), c);
    let last_t = a["duration_s"].as_f64().unwrap();
    assert_eq!(
        a["completed"],
        last_t >= 0.4995,
        "last sample at {last_t} s"
    );
    for role in ["plant", "controller", "estimator"] {
        assert_eq!(t[role]["state"], "finished", "{role}");
        assert_eq!(t[role]["faults"], serde_json::json!([]), "{role}");
        assert_eq!(t[role]["refused_inputs"], 0, "{role}");
        let w = &t[role]["wakeup_latency_ns"];
        assert!(w["p50"].as_u64().unwrap() <= w["p99"].as_u64().unwrap());
        assert!(w["p99"].as_u64().unwrap() <= w["max"].as_u64().unwrap());
    }
    let s2c = t["controller"]["sample_to_command_ns"]["p50"]
        .as_u64()
        .unwrap();
    assert!(s2c > 0);
    // Tracking stays bounded (spec §9 stability) even with real transport latency.
    assert!(a["position_error_max_m"].as_f64().unwrap() < 0.05);
    let (services, nodes) = leftovers(&prefix);
    assert!(services.is_empty() && nodes == 0, "{services:?} {nodes}");
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_stops_every_service_cleanly_and_leaves_no_service() {
    let prefix = unique_prefix("term");
    let mut w = Watcher::new(&prefix);
    let mut g = Guard(vec![
        spawn(Role::Estimator, &prefix, "realtime", 60.0, &[]),
        spawn(Role::Controller, &prefix, "realtime", 60.0, &[]),
        spawn(Role::Plant, &prefix, "realtime", 60.0, &[]),
    ]);
    for role in [Role::Plant, Role::Controller, Role::Estimator] {
        w.wait_for(role, BOUND, |d| {
            d.service_state() == ServiceState::Running && d.cycles > 20
        });
    }
    drop(w);
    for c in g.0.iter_mut() {
        sigterm(c);
    }
    for c in g.0.iter_mut() {
        // The contract is "within 1 s"; the bound is generous for a loaded CI host.
        let s = wait_exit(c, Duration::from_secs(5));
        assert!(s.success(), "exit status {s}");
    }
    let (services, nodes) = leftovers(&prefix);
    assert!(services.is_empty(), "stale services: {services:?}");
    assert_eq!(nodes, 0, "stale nodes");
    remove_prefix_files(&prefix);
}

#[test]
fn a_second_controller_is_refused() {
    let prefix = unique_prefix("dup");
    let mut w = Watcher::new(&prefix);
    let mut g = Guard(vec![spawn(Role::Controller, &prefix, "lockstep", 1.0, &[])]);
    w.wait_for(Role::Controller, BOUND, |d| {
        d.service_state() == ServiceState::Ready
    });
    let second = spawn(Role::Controller, &prefix, "lockstep", 1.0, &[]);
    let out = second.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(3), "exit status {}", out.status);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("already running"), "{err}");
    // The first one is unaffected.
    w.poll();
    assert_eq!(
        w.get(Role::Controller).map(|d| d.pid),
        Some(g.0[0].id()),
        "the first controller still owns the service"
    );
    drop(w);
    sigterm(&g.0[0]);
    assert!(wait_exit(&mut g.0[0], Duration::from_secs(5)).success());
    remove_prefix_files(&prefix);
}

#[test]
fn stats_json_once_parses() {
    let prefix = unique_prefix("stats");
    let mut w = Watcher::new(&prefix);
    let mut g = Guard(vec![
        spawn(Role::Estimator, &prefix, "lockstep", 1.0, &[]),
        spawn(Role::Controller, &prefix, "lockstep", 1.0, &[]),
    ]);
    w.wait_for(Role::Controller, BOUND, |d| {
        d.service_state() == ServiceState::Ready
    });
    w.wait_for(Role::Estimator, BOUND, |d| {
        d.service_state() == ServiceState::Ready
    });
    drop(w);
    let out = Command::new(hfpc())
        .args(["stats", "--json", "--once", "--config", CONFIG, "--set"])
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["service_root"], ROOT);
    let c = &v["services"]["controller"];
    assert_eq!(c["state"], "ready");
    assert_eq!(c["pid"], g.0[1].id());
    assert_eq!(c["period_ns"], 1_000_000);
    assert!(c["flags"]
        .as_array()
        .unwrap()
        .iter()
        .any(|f| f == "lockstep"));
    assert_eq!(v["services"]["estimator"]["state"], "ready");
    assert!(v["services"]["plant"].is_null(), "no plant is running");
    for c in g.0.iter_mut() {
        sigterm(c);
        assert!(wait_exit(c, Duration::from_secs(5)).success());
    }
    remove_prefix_files(&prefix);
}

#[test]
fn watchdog_latches_and_dead_estimator_freezes_adaptation() {
    let prefix = unique_prefix("wd");
    let mut w = Watcher::new(&prefix);
    let mut g = Guard(vec![
        spawn(Role::Estimator, &prefix, "realtime", 60.0, &[]),
        spawn(Role::Controller, &prefix, "realtime", 60.0, &[]),
        spawn(Role::Plant, &prefix, "realtime", 60.0, &[]),
    ]);
    let c = w.wait_for(Role::Controller, BOUND, |d| {
        d.service_state() == ServiceState::Running && d.cycles > 50
    });
    assert_eq!(c.flags & FLAG_ADAPTATION_FROZEN, 0, "estimates flow");
    // The estimator dies: the controller keeps its estimate, flags it, and goes on.
    let _ = g.0[0].kill();
    let _ = g.0[0].wait();
    let frozen = w.wait_for(Role::Controller, BOUND, |d| {
        d.flags & FLAG_ADAPTATION_FROZEN != 0
    });
    let later = w.wait_for(Role::Controller, BOUND, |d| d.cycles > frozen.cycles + 50);
    assert_eq!(later.service_state(), ServiceState::Running);
    assert_eq!(later.fault_bits, 0);
    // The controller stops answering: the plant's watchdog zeroes the voltages and latches.
    signal(&g.0[1], libc::SIGSTOP);
    let p = w.wait_for(Role::Plant, BOUND, |d| d.fault_bits & FAULT_WATCHDOG != 0);
    assert_eq!(p.service_state(), ServiceState::Running);
    assert!(p.consecutive_misses >= 20);
    signal(&g.0[1], libc::SIGCONT);
    // Latched: commands flow again but the fault stays.
    let p2 = w.wait_for(Role::Plant, BOUND, |d| d.cycles > p.cycles + 50);
    assert_ne!(p2.fault_bits & FAULT_WATCHDOG, 0);
    drop(w);
    for c in g.0.iter_mut().skip(1) {
        sigterm(c);
        wait_exit(c, Duration::from_secs(5));
    }
    remove_prefix_files(&prefix);
}
