//! `hfpc bench <each> --quick --json` runs and prints parseable JSON with the expected keys.
//! Behaviour only: no assertion on any timing figure (they are noise on a shared machine).

mod common;

use common::{busy_host, realtime_host, CONFIG};
use serde_json::Value;
use std::process::Command;

fn bench(which: &str) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_hfpc"))
        .args(["bench", which, "--quick", "--json", "--config", CONFIG])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "hfpc bench {which} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("hfpc bench {which}: not JSON ({e})"));
    assert_eq!(v["bench"], which);
    assert_eq!(v["quick"], true);
    for k in ["cpus", "loadavg_start", "build", "kernel"] {
        assert!(!v["machine"][k].is_null(), "{which}: machine.{k} missing");
    }
    v
}

fn has(v: &Value, path: &str) {
    let mut x = v;
    for k in path.split('.') {
        x = &x[k];
    }
    assert!(!x.is_null(), "{} missing in {v:#}", path);
}

#[test]
fn bus_bench_emits_both_variants_and_the_ratio() {
    let _host = busy_host();
    let v = bench("bus");
    for k in [
        "hfpc.p50",
        "hfpc.p99",
        "bare_waitset.p50",
        "bare_waitset.p99",
        "bare.p50",
        "bare.p99",
        "ratio_p50",
        "ratio_p99",
        "request_bytes",
        "reply_bytes",
    ] {
        has(&v, k);
    }
    // Every timed round trip is in the distributions (2 runs × 200 per variant in --quick).
    assert_eq!(v["hfpc"]["count"], v["bare"]["count"]);
    assert_eq!(v["hfpc"]["count"], v["bare_waitset"]["count"]);
    assert_eq!(v["hfpc"]["count"], 400);
    assert_eq!(v["request_bytes"], 288);
    assert_eq!(v["reply_bytes"], 112);
}

#[test]
fn jitter_bench_emits_services_next_to_the_probe() {
    let _host = realtime_host();
    let v = bench("jitter");
    for k in [
        "probe.wakeup_latency_ns.p99",
        "probe.misses_per_1e5",
        "services.controller.wakeup_latency_ns.p99",
        "services.controller.deadline_misses_per_1e5",
        "services.plant.wakeup_latency_ns.p99",
        "ratio_p99_controller",
    ] {
        has(&v, k);
    }
    // 0.3 s at 1 kHz: the probe and the plant both wake N + 1 = 301 times.
    assert_eq!(v["probe"]["cycles"], 301);
    assert_eq!(v["services"]["plant"]["cycles"], 301);
    // The deployment ran (as its summary says) with the watchdog and the stale-input stop
    // relaxed: a host stall cannot end a measurement, so a report is not a stall-free sample.
    relaxed(&v["limits"][0]);
    // The bare pipeline of both shapes ran beside them, with the services' sizes.
    for shape in ["time_triggered", "event_driven"] {
        let p = &v["pipeline"][shape];
        for k in ["p50", "p99", "p999", "max"] {
            assert!(
                p["sample_to_command_ns"][k].is_number(),
                "{shape}.{k}: {v:#}"
            );
        }
        // A publishes N + 1 = 301 samples; every one is latched, missed, or excused.
        assert_eq!(p["cycles"], 301, "{shape}: {v:#}");
        let run = &p["per_run"][0];
        let latched = 301
            - run["a"]["latch_misses"].as_u64().unwrap()
            - run["a"]["latch_misses_excused"].as_u64().unwrap();
        assert!(
            latched <= run["b"]["replies"].as_u64().unwrap(),
            "{shape}: {v:#}"
        );
        assert!(
            run["b"]["replies"].as_u64().unwrap() <= 301,
            "{shape}: {v:#}"
        );
        assert_eq!(p["latch_ns"], 400_000, "{shape}: {v:#}");
    }
    let tt = &v["pipeline"]["time_triggered"]["per_run"][0]["b"];
    // Time-triggered B: each of the 301 instants is answered or counted as a late sample
    // (or skipped after a host stall).
    assert_eq!(
        tt["replies"].as_u64().unwrap()
            + tt["sample_late"].as_u64().unwrap()
            + tt["skipped_periods"].as_u64().unwrap(),
        301,
        "{v:#}"
    );
    assert_eq!(v["pipeline"]["time_triggered"]["offset_ns"], 100_000);
    has(&v, "ratio_p99_sample_to_command_to_pipeline");
}

#[test]
fn completion_bench_counts_every_run_with_the_default_limits() {
    let _host = realtime_host();
    let v = bench("completion");
    assert_eq!(v["runs"], 2);
    let (c, f, x) = (
        v["completed"].as_u64().unwrap(),
        v["faulted"].as_u64().unwrap(),
        v["failed"].as_u64().unwrap(),
    );
    assert_eq!(c + f + x, 2, "every run is a result: {v:#}");
    assert_eq!(v["per_run"].as_array().unwrap().len(), 2);
    assert_eq!(v["faults"].as_array().unwrap().len() as u64, f);
    // The spread covers every run that wrote a summary: the completed and faulted ones, and a
    // failed one that ended without completing (too few samples answered) but wrote one.
    let mut with_summary = 0;
    for run in v["per_run"].as_array().unwrap() {
        let o = run["outcome"].as_str().unwrap();
        assert!(["completed", "faulted", "failed"].contains(&o), "{v:#}");
        // A run that did not complete says why.
        assert_eq!(o == "completed", run["reason"].is_null(), "{v:#}");
        let has_summary = !run["host_stalls"].is_null();
        assert!(has_summary || o == "failed", "{v:#}");
        with_summary += u64::from(has_summary);
    }
    for k in [
        "position_error_max_m",
        "position_error_max_after_transients_m",
        "force_error_rms_after_transients_n",
        "contact_lost_s",
    ] {
        let s = &v["metrics"][k];
        assert_eq!(s["n"].as_u64().unwrap(), with_summary, "{k}: {v:#}");
        if with_summary > 0 {
            assert!(s["min"].as_f64().unwrap() <= s["median"].as_f64().unwrap());
            assert!(s["median"].as_f64().unwrap() <= s["max"].as_f64().unwrap());
        }
    }
    has(&v, "host_stalls.n");
    assert_eq!(v["meets_goal"], c == 2);
}

/// Limits of a benchmark's real-time run, from its summary.json: relaxed.
fn relaxed(limits: &Value) {
    assert!(
        limits["watchdog_missed_commands"].as_u64() >= Some(1_000_000),
        "{limits}"
    );
    assert!(limits["max_input_age_s"].as_f64() >= Some(10.0), "{limits}");
}

#[test]
fn lockstep_bench_emits_both_throughputs_and_agrees_with_one_process() {
    let _host = busy_host();
    let v = bench("lockstep");
    for k in [
        "single.cycling_sim_s_per_wall_s",
        "multi.cycling_sim_s_per_wall_s",
        "single.end_to_end_sim_s_per_wall_s",
        "multi.end_to_end_sim_s_per_wall_s",
        "ratio",
        "ratio_end_to_end",
    ] {
        has(&v, k);
    }
    assert_eq!(v["periods"], 200);
    // Lockstep across processes computes the same numbers as one process (every key of the
    // summary: numbers to 1e-9, and `stable`, `completed`, `fault` exactly).
    assert!(v["summary_max_rel_diff"].as_f64().unwrap() <= 1e-9, "{v:#}");
}

#[test]
fn realtime_bench_emits_probe_cpu_and_tracking() {
    let _host = realtime_host();
    let v = bench("realtime");
    for k in [
        "controller.wakeup_latency_ns.p99",
        "controller.deadline_misses_per_1e5",
        "probe.wakeup_latency_ns.p99",
        "probe_misses_per_1e5",
        "ratio_p99",
        "cpu.services_total",
        "cpu.per_service.plant",
        "cpu.per_service.controller",
        "cpu.per_service.estimator",
        "tracking.realtime.position_error_rms_m",
        "tracking.lockstep.position_error_rms_m",
    ] {
        has(&v, k);
    }
    assert_eq!(v["tracking"]["lockstep"]["samples"], 301);
    // Resident memory of every service over the run, read every second (0.3 s: one reading).
    for role in ["plant", "controller", "estimator"] {
        let r = &v["rss"][role];
        assert!(r["samples"].as_u64().unwrap_or(0) >= 1, "{role}: {v:#}");
        assert!(
            r["max_kb"].as_u64() >= r["start_kb"].as_u64(),
            "{role}: {v:#}"
        );
        assert!(
            r["max_kb"].as_u64() >= r["end_kb"].as_u64(),
            "{role}: {v:#}"
        );
        assert!(r["slope_kb_per_s"].is_number(), "{role}: {v:#}");
    }
    // The reference in simulated time latches at the same t_k + d as the real-time run.
    let d = &v["tracking"]["realtime"]["actuation_delay_s"];
    assert!(d.as_f64() > Some(0.0), "{v:#}");
    assert_eq!(&v["tracking"]["lockstep"]["actuation_delay_s"], d);
    relaxed(&v["limits"]);
    let cpu = v["cpu"]["services_total"].as_f64().unwrap();
    assert!(
        (0.0..=2.0).contains(&cpu),
        "CPU share of 2 cores at most: {cpu}"
    );
}

#[test]
fn viewer_bench_measures_both_arms_of_one_run_and_the_client_receives() {
    let _host = realtime_host();
    let v = bench("viewer");
    for k in [
        "with_viewer.sample_to_command_ns.p99",
        "without_viewer.sample_to_command_ns.p99",
        "p99_ratio_with_over_without",
    ] {
        has(&v, k);
    }
    // 0, or 4 when a stall of the shared host latched a fault (reported, not hidden).
    let code = v["run_exit_code"].as_i64();
    assert!(
        code == Some(0) || (code == Some(4) && !v["run_fault"].is_null()),
        "{v:#}"
    );
    for arm in ["with_viewer", "without_viewer"] {
        assert!(v[arm]["windows"].as_u64().unwrap_or(0) >= 2, "{arm}: {v:#}");
        assert!(
            v[arm]["sample_to_command_ns"]["count"]
                .as_u64()
                .unwrap_or(0)
                > 100,
            "{arm}: {v:#}"
        );
    }
    // The viewer arm had a real client that got the stream.
    assert!(v["client"]["messages"].as_u64().unwrap_or(0) > 100, "{v:#}");
}

#[test]
fn bridge_bench_carries_every_robot_and_measures_bare_zenoh_beside_it() {
    let _host = busy_host();
    let v = bench("bridge");
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{v:#}");
    for r in rows {
        for k in [
            "bridge_msgs_per_s",
            "bridge_latency_ns",
            "bare_msgs_per_s",
            "bare_latency_ns",
            "p50_ratio",
        ] {
            has(r, k);
        }
        assert_eq!(r["failed_runs"], 0, "{r}");
        assert_eq!(r["received"], r["expected"], "no joint state lost: {r}");
        assert_eq!(r["bare_received"], r["received"], "{r}");
    }
}
