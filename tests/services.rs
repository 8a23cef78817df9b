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

/// A lockstep `hfpc run` with the config overrides `sets` into `out`.
fn lockstep_run(prefix: &str, sets: &[&str], out: &std::path::Path) {
    let r = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
        .args(sets.iter().flat_map(|s| ["--set", s]))
        .arg("--set")
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "{sets:?}: {}",
        String::from_utf8_lossy(&r.stderr)
    );
}

/// The run in `run` computed what `hfpc simulate` wrote to `sim`: the same summary (to 1e-9)
/// and the same telemetry, byte for byte; `samples` samples, each answered by every service.
fn same_as_simulate(run: &std::path::Path, sim: &std::path::Path, samples: u64, what: &str) {
    let a = read_json(&run.join("summary.json"));
    let b = read_json(&sim.join("summary.json"));
    let diff = json_diff(&a, &b, 1e-9, "");
    assert!(
        diff.is_empty(),
        "{what}: lockstep differs from simulate: {diff:?}"
    );
    assert_eq!(a["mode"], "lockstep", "{what}");
    assert_eq!(a["samples"], samples, "{what}");
    assert_eq!(a["samples_skipped"], 0, "{what}");
    assert_eq!(a["completed"], true, "{what}");
    // The estimator adapts (one cycle per sample) for the adaptive law only.
    let adaptive = a["controller"] == "adaptive";
    for role in ["plant", "controller", "estimator"] {
        let cycles = if role == "estimator" && !adaptive {
            0
        } else {
            samples
        };
        assert_eq!(a["timing"][role]["cycles"], cycles, "{what}: {role}");
        assert_eq!(a["timing"][role]["refused_inputs"], 0, "{what}: {role}");
    }
    // The recorded telemetry is the same table, row by row.
    let t1 = std::fs::read_to_string(run.join("telemetry.csv")).unwrap();
    let t2 = std::fs::read_to_string(sim.join("telemetry.csv")).unwrap();
    assert_eq!(
        t1.lines().count() as u64,
        samples + 1,
        "{what}: header + rows"
    );
    assert!(t1 == t2, "{what}: telemetry.csv differs from simulate's");
}

/// `hfpc simulate` and a lockstep `hfpc run` with the config overrides `sets`: the same summary
/// (to 1e-9) and the same telemetry, byte for byte.
fn lockstep_equals_simulate(tag: &str, sets: &[&str]) {
    let _host = busy_host();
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
    let mut all = vec![set_duration];
    all.extend_from_slice(sets);
    lockstep_run(&prefix, &all, &run);
    same_as_simulate(&run, &sim, 401, tag);
    let a = read_json(&run.join("summary.json"));
    let d: f64 = sets
        .iter()
        .find_map(|s| s.strip_prefix("plant.actuation_delay_s="))
        .map_or(0.0, |v| v.parse().unwrap());
    assert_eq!(a["actuation_delay_s"].as_f64(), Some(d));
    assert!(run.join("overview.png").is_file());
    let (services, nodes) = leftovers(&prefix);
    assert!(services.is_empty() && nodes == 0, "{services:?} {nodes}");
    assert_only_global_mgmt_left(&prefix);
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The whole paper experiment (config/paper.toml's duration) for each of the four controllers
/// on `contact`: three processes in lockstep compute exactly what one process does, so every
/// row of the results table holds for `hfpc run --mode lockstep` too.
fn full_experiment_lockstep_equals_simulate(contact: &str) {
    let _host = busy_host();
    let tag = format!("full{contact}");
    let dir = tmp_dir(&tag);
    let sim = dir.join("simulate");
    let s = Command::new(hfpc())
        .args([
            "simulate",
            "--config",
            CONFIG,
            "--compare",
            "--contact",
            contact,
        ])
        .arg("--out")
        .arg(&sim)
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let cfg = hfpc_config::Config::load(std::path::Path::new(CONFIG), &[]).unwrap();
    let duration_s = hfpc_services::run_duration_s(&cfg, None).unwrap();
    let samples = hfpc_services::run_periods(duration_s, cfg.controller.period_s) + 1;
    for kind in ["adaptive", "known", "fixed", "hybrid"] {
        let prefix = unique_prefix(&tag);
        let run = dir.join(kind);
        let sets = [
            format!("controller.kind={kind}"),
            format!("contact.model={contact}"),
        ];
        let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
        lockstep_run(&prefix, &sets, &run);
        same_as_simulate(&run, &sim.join(kind), samples, &format!("{kind}/{contact}"));
        let (services, nodes) = leftovers(&prefix);
        assert!(services.is_empty() && nodes == 0, "{services:?} {nodes}");
        assert_only_global_mgmt_left(&prefix);
        remove_prefix_files(&prefix);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The host lock keeps real-time tests apart from CPU-heavy ones: while a CPU-heavy test holds
/// it (from any thread or process), a real-time test cannot take it.
#[test]
fn the_host_lock_keeps_realtime_tests_apart_from_busy_ones() {
    let busy = busy_host();
    assert!(
        try_realtime_host().is_none(),
        "exclusive beside a shared hold"
    );
    // A second CPU-heavy test runs beside the first.
    let other = std::thread::spawn(busy_host).join().unwrap();
    drop((busy, other));
}

#[test]
fn the_full_experiment_in_lockstep_equals_simulate_for_every_controller_rigid() {
    full_experiment_lockstep_equals_simulate("rigid");
}

#[test]
fn the_full_experiment_in_lockstep_equals_simulate_for_every_controller_compliant() {
    full_experiment_lockstep_equals_simulate("compliant");
}

/// The payload scenario through the `--scenario` flag of both commands: the plant service
/// takes it from the config (`scenario.kind` passed on like any override), changes at the same
/// sample as `hfpc simulate` does, and the three processes compute the same run; a second
/// lockstep run is identical (deterministic).
#[test]
fn lockstep_payload_scenario_equals_simulate() {
    let _host = busy_host();
    let tag = "lockpay";
    let dir = tmp_dir(tag);
    let sim = dir.join("simulate");
    // The change at 0.2 s (during the hold) inside a 0.6 s run.
    let sets = ["experiment.duration_s=0.6", "scenario.payload_time_s=0.2"];
    let s = Command::new(hfpc())
        .args(["simulate", "--config", CONFIG, "--scenario", "payload"])
        .args(sets.iter().flat_map(|s| ["--set", s]))
        .arg("--out")
        .arg(&sim)
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let mut first: Option<String> = None;
    for round in ["run1", "run2"] {
        let prefix = unique_prefix(tag);
        let run = dir.join(round);
        let r = Command::new(hfpc())
            .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
            .args(["--scenario", "payload"])
            .args(sets.iter().flat_map(|s| ["--set", s]))
            .arg("--set")
            .arg(format!("runtime.iceoryx2_prefix={prefix}"))
            .arg("--out")
            .arg(&run)
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        same_as_simulate(&run, &sim, 601, tag);
        let a = read_json(&run.join("summary.json"));
        assert_eq!(a["scenario"], "payload");
        assert!(a["position_error_max_after_change_m"].as_f64().unwrap() > 0.0);
        assert!(a["recovery_time_s"].is_number() || a["recovery_time_s"].is_null());
        let after = a["params_true_after_change"].as_array().unwrap();
        let before = a["params_true"].as_array().unwrap();
        let dm = after[0].as_f64().unwrap() - before[0].as_f64().unwrap();
        assert!(
            (dm - 0.5).abs() < 1e-9,
            "π1 grows by the 0.5 kg payload: {dm}"
        );
        let t = std::fs::read_to_string(run.join("telemetry.csv")).unwrap();
        match &first {
            None => first = Some(t),
            Some(f) => assert!(*f == t, "two lockstep runs differ"),
        }
        let (services, nodes) = leftovers(&prefix);
        assert!(services.is_empty() && nodes == 0, "{services:?} {nodes}");
        assert_only_global_mgmt_left(&prefix);
        remove_prefix_files(&prefix);
    }
    // The payload is felt: the same 0.6 s without it is another run.
    let plain = dir.join("plain");
    let s = Command::new(hfpc())
        .args(["simulate", "--config", CONFIG])
        .args(sets.iter().flat_map(|s| ["--set", s]))
        .arg("--out")
        .arg(&plain)
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let p = read_json(&plain.join("summary.json"));
    let a = read_json(&sim.join("summary.json"));
    let (fp, fa) = (
        p["force_error_rms_n"].as_f64().unwrap(),
        a["force_error_rms_n"].as_f64().unwrap(),
    );
    assert!(
        (fp - fa).abs() > 1e-3,
        "force error rms {fp} vs {fa} with the payload"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The tilted plane with the normal estimate on, across processes: equal to `hfpc simulate`
/// (the estimate is state of the controller process, the tilt the plant's).
#[test]
fn lockstep_tilted_plane_with_normal_estimate_equals_simulate() {
    lockstep_equals_simulate(
        "locktilt",
        &[
            "scenario.kind=tilted_plane",
            "normal_estimate.enabled=true",
            "task.hold_start_s=0.1",
        ],
    );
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

/// The real-time pipeline runs the experiment: every plant period, at least 95 % of the samples
/// answered (the run's `completed`), and tracking like the same experiment in simulated time
/// with the same actuation delay.
#[test]
fn short_realtime_run_completes_without_fault() {
    let _host = realtime_host();
    let prefix = unique_prefix("rt");
    let dir = tmp_dir("rt");
    let r = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "realtime", "--quiet"])
        .args(["--duration", "0.5", "--set"])
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        // This test checks the pipeline, not the host.
        .args(NOT_ABOUT_SAFETY)
        .args(["--set", "safety.plant_timeout_s=5"])
        .arg("--out")
        .arg(dir.join("rt"))
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let a = read_json(&dir.join("rt/summary.json"));
    assert_eq!(a["mode"], "realtime");
    assert!(a["fault"].is_null(), "{}", a["fault"]);
    // Samples flowed: the plant ran every period, the controller answered nearly every sample
    // (a busy host may make it skip a few), the estimator updated.
    let t = &a["timing"];
    assert_eq!(t["plant"]["cycles"], 501);
    let c = t["controller"]["cycles"].as_u64().unwrap();
    assert!(
        (476..=501).contains(&c),
        "controller answered {c} of 501 samples"
    );
    // The estimator integrates the signals of every answered sample except those the controller
    // withholds: a command that left after its latch and the sample after it (the update law
    // would integrate errors the command never shaped), and the samples of a host stall. So
    // its bound follows the controller's own count of those periods on this run's host.
    let ctl = &t["controller"];
    let misses = ctl["deadline_misses"].as_u64().unwrap();
    let stall_periods = ctl["host_stalls"].as_u64().unwrap()
        * (ctl["longest_host_stall_ns"].as_u64().unwrap() / ctl["period_ns"].as_u64().unwrap() + 2);
    let e = t["estimator"]["cycles"].as_u64().unwrap();
    assert!(
        e >= c.saturating_sub(2 * misses + stall_periods),
        "the estimator integrated {e} signals; the controller answered {c} samples with {misses} \
         late commands and {stall_periods} periods of host stalls"
    );
    // One telemetry row per answered sample; the skipped ones are counted; the run answered its
    // last sample and enough of the others to be the planned experiment.
    assert_eq!(a["samples"].as_u64().unwrap(), c);
    assert_eq!(a["samples_skipped"].as_u64().unwrap(), 501 - c);
    assert_eq!(a["completed"], true, "{a:#}");
    assert_eq!(a["stable"], true);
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
    // The controller's split of its cycle: the law lies inside the core, and every part inside
    // the cycle's execution time, cycle by cycle, so at every percentile too.
    let cyc = &t["controller"]["cycle"];
    let at = |part: &str, q: &str| {
        cyc[part][q]
            .as_u64()
            .unwrap_or_else(|| panic!("no {part}.{q} in timing.controller.cycle: {cyc}"))
    };
    assert!(at("law_ns", "p50") > 0, "{cyc}");
    for q in ["p50", "p99", "max"] {
        assert!(at("law_ns", q) <= at("core_ns", q), "{q}: {cyc}");
        for part in ["inputs_ns", "core_ns", "outputs_ns"] {
            assert!(at(part, q) <= at("exec_ns", q), "{part} {q}: {cyc}");
        }
    }
    assert_eq!(
        cyc["exec_ns"], ctl["exec_time_ns"],
        "the profile's exec is the diagnostics' execution time"
    );
    // The shipped config's scheduling, as the final diagnostics report it: applied in full as
    // root (CI runs as root), refused with a warning otherwise.
    if unsafe { libc::geteuid() } == 0 {
        for role in ["plant", "controller", "estimator"] {
            let flags = &t[role]["flags"];
            for f in ["sched_fifo", "mlockall", "idle_limited"] {
                assert!(
                    flags.as_array().is_some_and(|a| a.iter().any(|x| x == f)),
                    "{role}: {f} not in {flags}"
                );
            }
        }
    } else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI runs the tests as root"
        );
    }

    // The same 0.5 s in simulated time with the real-time run's actuation delay d (the plant
    // latches at t_k + d, the controller compensates it): the real-time tracking is that
    // experiment's, transport latency included.
    let d = a["actuation_delay_s"].as_f64().unwrap();
    assert!(d > 0.0, "real time latches at t_k + d");
    let s = Command::new(hfpc())
        .args([
            "simulate",
            "--config",
            CONFIG,
            "--set",
            "experiment.duration_s=0.5",
        ])
        .arg("--set")
        .arg(format!("plant.actuation_delay_s={d}"))
        .arg("--out")
        .arg(dir.join("sim"))
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let b = read_json(&dir.join("sim/summary.json"));
    // Measured here (debug build, load 3.3, five runs answering 493–501 samples): simulated
    // max / RMS error 0.1240 / 0.03752 mm, real time 0.1240–0.1321 / 0.03749–0.03898 mm, so at
    // most 1.065× / 1.039×. The bound 1.5× leaves about eight times the worst excess for a
    // busier host; the spec's stability bound of 5 cm, which this test used to check, is 400×.
    for (key, bound) in [("position_error_max_m", 1.5), ("position_error_rms_m", 1.5)] {
        let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
        assert!(
            x <= bound * y,
            "{key}: real time {x:e} vs simulated {y:e} (bound {bound}×)"
        );
    }
    let (services, nodes) = leftovers(&prefix);
    assert!(services.is_empty() && nodes == 0, "{services:?} {nodes}");
    assert_only_global_mgmt_left(&prefix);
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_stops_every_service_cleanly_and_leaves_no_service() {
    let _host = realtime_host();
    let prefix = unique_prefix("term");
    let mut w = Watcher::new(&prefix);
    let mut g = Guard(vec![
        spawn(
            Role::Estimator,
            &prefix,
            "realtime",
            60.0,
            &NOT_ABOUT_SAFETY,
        ),
        spawn(
            Role::Controller,
            &prefix,
            "realtime",
            60.0,
            &NOT_ABOUT_SAFETY,
        ),
        spawn(Role::Plant, &prefix, "realtime", 60.0, &NOT_ABOUT_SAFETY),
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
    assert_only_global_mgmt_left(&prefix);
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
    let _host = realtime_host();
    let prefix = unique_prefix("wd");
    // A watchdog longer than any host stall seen here (71 ms at most) but still tripped by a
    // stopped controller; the exact 20-period trip is tests/faults.rs's. The controller's own
    // stops are not what this test is about.
    let limits = [
        "--set",
        "runtime.watchdog_missed_commands=250",
        "--set",
        "safety.max_input_age_s=5",
        "--set",
        "safety.max_tracking_error_m=inf",
        "--set",
        "safety.max_contact_loss_s=inf",
    ];
    let mut w = Watcher::new(&prefix);
    let mut g = Guard(vec![
        spawn(Role::Estimator, &prefix, "realtime", 60.0, &limits),
        spawn(Role::Controller, &prefix, "realtime", 60.0, &limits),
        spawn(Role::Plant, &prefix, "realtime", 60.0, &limits),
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
    assert!(p.consecutive_misses >= 250);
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
