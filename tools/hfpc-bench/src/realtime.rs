//! The long real-time run (a benchmark, not a test: its figures depend on the machine): `hfpc run --mode realtime` for
//! `--duration` seconds (60 s by default) with a reference probe running **at the same time**
//! in its own process with the controller's scheduling; reported next to each other: the
//! controller's wakeup latency and deadline misses against the probe's (ratio at p99), the CPU
//! of every service over the run (`/proc/<pid>/stat` utime + stime, as a share of one core),
//! the resident memory of every service over the run (VmRSS every second: start, end, max and
//! the least-squares slope, which is 0 for memory that stays flat), and the tracking metrics
//! of the real-time run against a lockstep run of the same length.
//!
//! When the run is longer than the reference, `task.laps` is raised (unless given with `--set`)
//! so that the triangle is traced for the whole run instead of holding the end point.

use super::deploy::{self, DeployResult};
use super::jitter::service_run;
use super::{fmt_ratio, per_1e5, ratio, us, BenchError, Common, Machine, Report};
use hfpc_bus::Role;
use hfpc_services::Mode;
use hfpc_task::Reference;
use serde_json::{json, Value};

/// Sizes of a real-time run.
#[derive(Debug, Clone)]
pub struct RealtimeSpec {
    /// Length (s).
    pub duration_s: f64,
    /// Raise `task.laps` to fill the run.
    pub fill_laps: bool,
}

/// The tracking metrics compared (keys of `summary.json`).
pub const TRACKING_KEYS: [&str; 9] = [
    "samples",
    "position_error_rms_m",
    "position_error_max_after_transients_m",
    "position_error_rms_after_transients_m",
    "force_error_rms_n",
    "force_error_rms_after_transients_n",
    "force_min_n",
    "force_max_n",
    "contact_lost_s",
];

/// Laps that make the reference last at least `duration_s` (never fewer than configured).
pub fn laps_to_fill(task: &hfpc_config::TaskConfig, duration_s: f64) -> Result<u32, BenchError> {
    let dur = |laps: u32| -> Result<f64, BenchError> {
        let mut t = task.clone();
        t.laps = laps;
        Reference::from_config(&t)
            .map(|r| r.duration_s())
            .map_err(|e| BenchError::Config(format!("task: {e}")))
    };
    let base = dur(task.laps)?;
    if duration_s <= base {
        return Ok(task.laps);
    }
    let lap = dur(task.laps + 1)? - base;
    if lap.is_nan() || lap <= 0.0 {
        return Ok(task.laps);
    }
    Ok(task.laps + ((duration_s - base) / lap).ceil() as u32)
}

fn tracking(summary: &Value) -> Value {
    let mut m = serde_json::Map::new();
    for k in TRACKING_KEYS {
        m.insert(k.into(), summary[k].clone());
    }
    m.insert("completed".into(), summary["completed"].clone());
    m.insert("samples_skipped".into(), summary["samples_skipped"].clone());
    m.insert(
        "actuation_delay_s".into(),
        summary["actuation_delay_s"].clone(),
    );
    Value::Object(m)
}

/// Run the long real-time benchmark.
pub fn run(c: &Common, spec: &RealtimeSpec) -> Result<Report, BenchError> {
    let cfg = c.load(&[])?;
    let mut sets = c.sets.clone();
    let mut laps = cfg.task.laps;
    if spec.fill_laps
        && !c
            .sets
            .iter()
            .any(|s| s.trim_start().starts_with("task.laps"))
    {
        laps = laps_to_fill(&cfg.task, spec.duration_s)?;
        if laps != cfg.task.laps {
            sets.push(format!("task.laps={laps}"));
        }
    }
    let mut machine = Machine::start();
    // The reference in simulated time latches the commands at the same t_k + d as real time
    // (where d is runtime.realtime_actuation_delay_s): the ratio compares transport, not d.
    let mut lock_sets = sets.clone();
    lock_sets.push(format!(
        "plant.actuation_delay_s={}",
        cfg.runtime.realtime_actuation_delay_s
    ));
    let lock = deploy::run(&deploy::DeploySpec {
        config: c.config.clone(),
        sets: lock_sets,
        mode: Mode::Lockstep,
        duration_s: Some(spec.duration_s),
        out: deploy::out_dir(&c.work_dir, "rt-lockstep"),
        probe: false,
        relax_limits: true,
    })?;
    let rt: DeployResult = deploy::run(&deploy::DeploySpec {
        config: c.config.clone(),
        sets: sets.clone(),
        mode: Mode::Realtime,
        duration_s: Some(spec.duration_s),
        out: deploy::out_dir(&c.work_dir, "rt-realtime"),
        probe: true,
        relax_limits: true,
    })?;
    machine.finish();
    let probe = rt
        .probe
        .clone()
        .ok_or_else(|| BenchError::Child("the probe did not run".into()))?;
    let ctrl = service_run(&rt.summary, Role::Controller)?;
    let plant = service_run(&rt.summary, Role::Plant)?;
    let est = service_run(&rt.summary, Role::Estimator)?;
    let pw = probe.wakeup_latency_ns;
    let r99 = ratio(ctrl.wakeup[1] as f64, pw.p99 as f64);
    // Like for like: from the scheduled instant t_k, against the probe's timer latency.
    let s2c_r99 = ratio(ctrl.sample_to_command[1] as f64, pw.p99 as f64);
    let r50 = ratio(ctrl.wakeup[0] as f64, pw.p50 as f64);
    let plant_r99 = ratio(plant.wakeup[1] as f64, pw.p99 as f64);
    let probe_rate = per_1e5(probe.misses, probe.cycles);
    let ctrl_rate = per_1e5(ctrl.misses, ctrl.cycles);
    let plant_rate = per_1e5(plant.misses, plant.cycles);
    let cpu = rt
        .cpu
        .clone()
        .ok_or_else(|| BenchError::Child("no CPU readings of the services".into()))?;
    let tr_rt = tracking(&rt.summary);
    let tr_lock = tracking(&lock.summary);
    let mut tr_ratio = serde_json::Map::new();
    for k in TRACKING_KEYS {
        let r = match (tr_rt[k].as_f64(), tr_lock[k].as_f64()) {
            (Some(a), Some(b)) => ratio(a, b),
            _ => None,
        };
        tr_ratio.insert(k.into(), json!(r));
    }
    const GOAL_RATIO: f64 = 1.2;
    const GOAL_CPU: f64 = 0.25;
    let wl = |w: &[u64; 4]| json!({"p50": w[0], "p99": w[1], "p999": w[2], "max": w[3]});
    let json = json!({
        "bench": "realtime",
        "quick": c.quick,
        "machine": machine,
        "duration_s": spec.duration_s,
        "laps": laps,
        "sched": {
            "probe": super::sched_json(&cfg.runtime.controller),
            "plant": super::sched_json(&cfg.runtime.plant),
            "controller": super::sched_json(&cfg.runtime.controller),
            "estimator": super::sched_json(&cfg.runtime.estimator),
        },
        "controller": {
            "cycles": ctrl.cycles,
            "wakeup_latency_ns": wl(&ctrl.wakeup),
            "sample_to_command_ns": wl(&ctrl.sample_to_command),
            "deadline_misses": ctrl.misses,
            "deadline_misses_per_1e5": ctrl_rate,
        },
        "plant": {
            "cycles": plant.cycles,
            "wakeup_latency_ns": wl(&plant.wakeup),
            "missed_commands": plant.misses,
            "missed_commands_per_1e5": plant_rate,
            "overruns": plant.overruns,
        },
        "estimator": {
            "cycles": est.cycles,
            "wakeup_latency_ns": wl(&est.wakeup),
            "deadline_misses": est.misses,
        },
        "probe": probe,
        "probe_misses_per_1e5": probe_rate,
        "ratio_p50": r50,
        "ratio_p99": r99,
        "ratio_p99_plant": plant_r99,
        "ratio_p99_sample_to_command_to_probe": s2c_r99,
        "fault": rt.fault,
        "host_stalls": {
            "plant": rt.summary["timing"]["plant"]["host_stalls"],
            "controller": rt.summary["timing"]["controller"]["host_stalls"],
            "estimator": rt.summary["timing"]["estimator"]["host_stalls"],
            "longest_ns": rt.summary["timing"]["plant"]["longest_host_stall_ns"],
        },
        "cpu": cpu,
        "rss": rt.rss,
        "tracking": {"realtime": tr_rt, "lockstep": tr_lock, "ratio": tr_ratio},
        "limits": rt.summary["limits"],
        "goal_ratio_max": GOAL_RATIO,
        "goal_cpu_max": GOAL_CPU,
        "meets_goal_ratio": r99.map(|r| r <= GOAL_RATIO),
        "meets_goal_misses": ctrl_rate <= probe_rate,
        "meets_goal_cpu": cpu.services_total < GOAL_CPU,
    });
    let mut t = format!(
        "hfpc bench realtime: {} s real-time run (task.laps = {laps}), probe at the same time with runtime.controller's scheduling ({})\n",
        spec.duration_s,
        super::sched_json(&cfg.runtime.controller)
    );
    t.push_str(&format!(
        "  {:<30}{:>12}{:>12}{:>12}{:>12}{:>14}\n",
        "wakeup latency", "p50", "p99", "p99.9", "max", "misses/1e5"
    ));
    let row = |name: &str, w: [u64; 4], rate: f64| {
        format!(
            "  {:<30}{:>12}{:>12}{:>12}{:>12}{:>14.1}\n",
            name,
            us(w[0] as f64),
            us(w[1] as f64),
            us(w[2] as f64),
            us(w[3] as f64),
            rate
        )
    };
    t.push_str(&row(
        "probe (timer)",
        [pw.p50, pw.p99, pw.p999, pw.max],
        probe_rate,
    ));
    t.push_str(&row("controller (own timer)", ctrl.wakeup, ctrl_rate));
    t.push_str(&row(
        "plant (timer; missed commands)",
        plant.wakeup,
        plant_rate,
    ));
    t.push_str(&format!(
        "  controller/probe: p50 {}, p99 {} (goal ≤ {GOAL_RATIO}); plant/probe p99 {}; controller sample→command p99 {}\n",
        fmt_ratio(r50),
        fmt_ratio(r99),
        fmt_ratio(plant_r99),
        us(ctrl.sample_to_command[1] as f64)
    ));
    t.push_str(&format!(
        "  like for like: sample→command p99 (from the scheduled t_k) ÷ probe p99 = {}; host stalls (plant/controller/estimator) {}/{}/{}, longest {}; fault: {}\n",
        fmt_ratio(s2c_r99),
        rt.summary["timing"]["plant"]["host_stalls"],
        rt.summary["timing"]["controller"]["host_stalls"],
        rt.summary["timing"]["estimator"]["host_stalls"],
        us(rt.summary["timing"]["plant"]["longest_host_stall_ns"]
            .as_f64()
            .unwrap_or(0.0)),
        rt.fault.as_deref().unwrap_or("none")
    ));
    t.push_str(&format!(
        "  CPU over {:.1} s (share of one core): {} — services total {:.1} % (goal < {:.0} %), launcher {:.1} %\n",
        cpu.wall_s,
        cpu.per_service
            .iter()
            .map(|(k, v)| format!("{k} {:.1} %", 100.0 * v))
            .collect::<Vec<_>>()
            .join(", "),
        100.0 * cpu.services_total,
        100.0 * GOAL_CPU,
        100.0 * cpu.launcher
    ));
    t.push_str(&format!(
        "  {:<30}{:>10}{:>10}{:>10}{:>14}{:>10}\n",
        "RSS over the run (VmRSS)", "start kB", "end kB", "max kB", "slope kB/s", "readings"
    ));
    for (k, r) in &rt.rss {
        t.push_str(&format!(
            "  {:<30}{:>10}{:>10}{:>10}{:>14.2}{:>10}\n",
            k, r.start_kb, r.end_kb, r.max_kb, r.slope_kb_per_s, r.samples
        ));
    }
    t.push_str(&format!(
        "  {:<40}{:>14}{:>14}{:>10}\n",
        "tracking", "real time", "lockstep", "ratio"
    ));
    for k in TRACKING_KEYS {
        let f = |v: &Value| match v.as_f64() {
            Some(x) if k == "samples" => format!("{x:.0}"),
            Some(x) => format!("{x:.4e}"),
            None => "n/a".into(),
        };
        t.push_str(&format!(
            "  {:<40}{:>14}{:>14}{:>10}\n",
            k,
            f(&tr_rt[k]),
            f(&tr_lock[k]),
            fmt_ratio(tr_ratio[k].as_f64())
        ));
    }
    t.push_str(&format!(
        "  safety limits relaxed for the measurement (a host stall must not end it): {}\n",
        deploy::RELAXED_LIMITS.join(", ")
    ));
    t.push_str(&format!("  {}\n", machine.line()));
    Ok(Report { json, text: t })
}
