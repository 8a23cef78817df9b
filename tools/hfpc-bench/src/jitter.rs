//! Jitter and deadlines. The services' wakeup latency and deadline misses in
//! real-time runs (`hfpc run --mode realtime`) against the bare absolute-sleep probe
//! ([`super::probe`]) with the controller's scheduling, and their sample→command latency
//! against the bare two-process pipeline of the same shape with no control work
//! ([`super::pipeline`], time-triggered and event-driven), in interleaved runs of the same
//! length (each kind alone, the order rotating from round to round).
//!
//! Figures per run: the plant's timer wakeup latency (the same mechanism as the probe's), the
//! controller's wakeup latency (event wakeup: woke − the sample's publication, docs/bus.md),
//! the controller's sample→command latency, and misses: the plant's missed commands and
//! overruns, the controller's deadline misses, the probe's wakeups after the next deadline,
//! the bare pipeline's latch misses. Across runs: the median of the per-run percentiles;
//! misses summed and given per 10⁵ cycles.

use super::deploy::{self, DeployResult};
use super::pipeline::{self, PipeResult, Shape};
use super::probe::{self, ProbeResult};
use super::{fmt_ratio, median, per_1e5, ratio, us, BenchError, Common, Machine, Report};
use hfpc_bus::Role;
use hfpc_services::Mode;
use serde_json::{json, Value};

/// Sizes of a jitter benchmark.
#[derive(Debug, Clone)]
pub struct JitterSpec {
    /// Length of every run (s).
    pub duration_s: f64,
    /// Runs of each kind.
    pub runs: u32,
    /// The bare pipeline's B offset after t_k (ns).
    pub pipeline_offset_ns: u64,
    /// The bare pipeline's B spin bound (ns).
    pub pipeline_spin_ns: u64,
    /// Also run the event-driven bare pipeline.
    pub pipeline_event: bool,
}

/// The kinds of run, interleaved round by round in a rotating order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Probe,
    PipeTimed,
    PipeEvent,
    Services,
}

/// The figures of one service in one run, from `summary.json`'s `timing`.
#[derive(Debug, Clone, Default)]
pub struct ServiceRun {
    /// Cycles.
    pub cycles: u64,
    /// Wakeup latency p50 / p99 / p99.9 / max (ns).
    pub wakeup: [u64; 4],
    /// Sample→command p50 / p99 / p99.9 / max (ns).
    pub sample_to_command: [u64; 4],
    /// Deadline misses.
    pub misses: u64,
    /// Overruns.
    pub overruns: u64,
}

/// A figure of `summary.json`'s timing; missing is an error (read as 0 it would make a ratio 0,
/// which "meets" every goal).
fn figure(v: &Value, what: &str, k: &str) -> Result<u64, BenchError> {
    v[k].as_u64()
        .ok_or_else(|| BenchError::Child(format!("summary.json timing: {what}.{k} missing")))
}

fn pcts(v: &Value, what: &str) -> Result<[u64; 4], BenchError> {
    let g = |k: &str| figure(v, what, k);
    Ok([g("p50")?, g("p99")?, g("p999")?, g("max")?])
}

/// Read one service's timing from a summary.
pub fn service_run(summary: &Value, role: Role) -> Result<ServiceRun, BenchError> {
    let t = &summary["timing"][role.name()];
    if !t.is_object() {
        return Err(BenchError::Child(format!(
            "summary.json has no timing for the {}",
            role.name()
        )));
    }
    let name = role.name();
    Ok(ServiceRun {
        cycles: figure(t, name, "cycles")?,
        wakeup: pcts(
            &t["wakeup_latency_ns"],
            &format!("{name}.wakeup_latency_ns"),
        )?,
        sample_to_command: pcts(
            &t["sample_to_command_ns"],
            &format!("{name}.sample_to_command_ns"),
        )?,
        misses: figure(t, name, "deadline_misses")?,
        overruns: figure(t, name, "overruns")?,
    })
}

/// The controller's execution time p99 and its law's step p99 over the same cycles (ns), from
/// `timing.controller.cycle` of a summary (`hfpc-controller --profile`).
pub fn cycle_p99s(summary: &Value) -> Result<(u64, u64), BenchError> {
    let c = &summary["timing"]["controller"]["cycle"];
    Ok((
        figure(&c["exec_ns"], "controller.cycle.exec_ns", "p99")?,
        figure(&c["law_ns"], "controller.cycle.law_ns", "p99")?,
    ))
}

/// Aggregate of several runs of one quantity.
fn agg(runs: &[[u64; 4]]) -> Value {
    let m = |i: usize| median(&runs.iter().map(|r| r[i] as f64).collect::<Vec<_>>());
    json!({"p50": m(0), "p99": m(1), "p999": m(2), "max": m(3),
           "per_run_p99": runs.iter().map(|r| r[1]).collect::<Vec<_>>()})
}

/// The bare pipeline's runs of one shape: B's sample→command latency (median of the per-run
/// percentiles), A's latch misses and B's counters summed.
fn pipe_agg(runs: &[PipeResult]) -> Value {
    if runs.is_empty() {
        return Value::Null;
    }
    let s2c: Vec<[u64; 4]> = runs
        .iter()
        .map(|r| {
            let d = r.b.sample_to_command_ns;
            [d.p50, d.p99, d.p999, d.max]
        })
        .collect();
    let a_wake: Vec<[u64; 4]> = runs
        .iter()
        .map(|r| {
            let d = r.a.wakeup_latency_ns;
            [d.p50, d.p99, d.p999, d.max]
        })
        .collect();
    let sum = |f: &dyn Fn(&PipeResult) -> u64| runs.iter().map(f).sum::<u64>();
    let cycles = sum(&|r| r.a.cycles);
    let misses = sum(&|r| r.a.latch_misses);
    json!({
        "shape": runs[0].shape.name(),
        "offset_ns": runs[0].offset_ns,
        "latch_ns": runs[0].latch_ns,
        "runs": runs.len(),
        "cycles": cycles,
        "sample_to_command_ns": agg(&s2c),
        "a_wakeup_latency_ns": agg(&a_wake),
        "latch_misses": misses,
        "latch_misses_per_1e5": per_1e5(misses, cycles),
        "latch_misses_excused": sum(&|r| r.a.latch_misses_excused),
        "host_stalls": sum(&|r| r.a.host_stalls),
        "replies": sum(&|r| r.b.replies),
        "late_replies": sum(&|r| r.b.late_replies),
        "spun": sum(&|r| r.b.spun),
        "sample_late": sum(&|r| r.b.sample_late),
        "skipped_periods": sum(&|r| r.b.skipped_periods),
        "per_run": runs,
    })
}

fn probe_pcts(p: &ProbeResult) -> [u64; 4] {
    let d = p.wakeup_latency_ns;
    [d.p50, d.p99, d.p999, d.max]
}

/// Run the jitter benchmark.
pub fn run(c: &Common, spec: &JitterSpec) -> Result<Report, BenchError> {
    let cfg = c.load(&[])?;
    let mut machine = Machine::start();
    let runs = spec.runs.max(1);
    let mut probes: Vec<ProbeResult> = Vec::new();
    let mut deploys: Vec<DeployResult> = Vec::new();
    let mut pipes_tt: Vec<PipeResult> = Vec::new();
    let mut pipes_ev: Vec<PipeResult> = Vec::new();
    let mut kinds = vec![Kind::Probe, Kind::PipeTimed];
    if spec.pipeline_event {
        kinds.push(Kind::PipeEvent);
    }
    kinds.push(Kind::Services);
    let pipe = |shape| pipeline::PipeSpec {
        shape,
        duration_s: spec.duration_s,
        offset_ns: spec.pipeline_offset_ns,
        spin_ns: spec.pipeline_spin_ns,
    };
    for r in 0..runs as usize {
        // Rotate the order from round to round: a phase of the shared machine hits every kind.
        for i in 0..kinds.len() {
            match kinds[(i + r) % kinds.len()] {
                Kind::Probe => {
                    let child =
                        probe::spawn(&c.config, &c.sets, Role::Controller, spec.duration_s)?;
                    probes.push(probe::collect(child)?);
                }
                Kind::PipeTimed => pipes_tt.push(pipeline::run(
                    &c.config,
                    &c.sets,
                    &pipe(Shape::TimeTriggered),
                )?),
                Kind::PipeEvent => pipes_ev.push(pipeline::run(
                    &c.config,
                    &c.sets,
                    &pipe(Shape::EventDriven),
                )?),
                Kind::Services => deploys.push(deploy::run(&deploy::DeploySpec {
                    config: c.config.clone(),
                    sets: c.sets.clone(),
                    mode: Mode::Realtime,
                    duration_s: Some(spec.duration_s),
                    out: deploy::out_dir(&c.work_dir, "jitter"),
                    probe: false,
                    relax_limits: true,
                })?),
            }
        }
    }
    machine.finish();
    let mut svc: [Vec<ServiceRun>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for d in &deploys {
        for (i, role) in Role::ALL.iter().enumerate() {
            svc[i].push(service_run(&d.summary, *role)?);
        }
    }
    let probe_runs: Vec<[u64; 4]> = probes.iter().map(probe_pcts).collect();
    let probe_cycles: u64 = probes.iter().map(|p| p.cycles).sum();
    let probe_misses: u64 = probes.iter().map(|p| p.misses).sum();
    let probe_agg = agg(&probe_runs);
    let probe_p99 = probe_agg["p99"].as_f64().unwrap_or(0.0);
    let probe_p50 = probe_agg["p50"].as_f64().unwrap_or(0.0);
    let probe_rate = per_1e5(probe_misses, probe_cycles);

    let mut services = serde_json::Map::new();
    let mut rows = Vec::new();
    for (i, role) in Role::ALL.iter().enumerate() {
        let runs_ = &svc[i];
        let wake = agg(&runs_.iter().map(|s| s.wakeup).collect::<Vec<_>>());
        let s2c = agg(&runs_
            .iter()
            .map(|s| s.sample_to_command)
            .collect::<Vec<_>>());
        let cycles: u64 = runs_.iter().map(|s| s.cycles).sum();
        let misses: u64 = runs_.iter().map(|s| s.misses).sum();
        let overruns: u64 = runs_.iter().map(|s| s.overruns).sum();
        let p99 = wake["p99"].as_f64().unwrap_or(0.0);
        let p50 = wake["p50"].as_f64().unwrap_or(0.0);
        let r99 = ratio(p99, probe_p99);
        let rate = per_1e5(misses, cycles);
        rows.push((
            *role,
            p50,
            p99,
            r99,
            rate,
            per_1e5(overruns, cycles),
            s2c["p99"].as_f64().unwrap_or(0.0),
        ));
        services.insert(
            role.name().into(),
            json!({
                "cycles": cycles,
                "wakeup_latency_ns": wake,
                "sample_to_command_ns": s2c,
                "deadline_misses": misses,
                "deadline_misses_per_1e5": rate,
                "overruns": overruns,
                "overruns_per_1e5": per_1e5(overruns, cycles),
                "ratio_p50_to_probe": ratio(p50, probe_p50),
                "ratio_p99_to_probe": r99,
            }),
        );
    }
    // The service's own share of its cycle: execution time p99 ÷ the law's step p99, both over
    // the cycles of one run (the same cache and host state), one ratio per run.
    let cycles: Vec<(u64, u64)> = deploys
        .iter()
        .map(|d| cycle_p99s(&d.summary))
        .collect::<Result<_, _>>()?;
    let cycle_ratios: Vec<f64> = cycles
        .iter()
        .filter_map(|&(e, l)| ratio(e as f64, l as f64))
        .collect();
    const CYCLE_GOAL: f64 = 2.0;
    let cycle_met = cycle_ratios.iter().filter(|&&r| r <= CYCLE_GOAL).count();
    let faulted: Vec<String> = deploys.iter().filter_map(|d| d.fault.clone()).collect();
    let ctrl = &services["controller"];
    // Like for like: the command's latency from the scheduled instant t_k (the plant's timer
    // wakeup, its physics, the hop, the control cycle) against the probe's timer latency.
    let ctrl_s2c_r99 = ratio(
        ctrl["sample_to_command_ns"]["p99"].as_f64().unwrap_or(0.0),
        probe_p99,
    );
    let ctrl_r99 = ctrl["ratio_p99_to_probe"].as_f64();
    let ctrl_rate = ctrl["deadline_misses_per_1e5"].as_f64().unwrap_or(f64::NAN);
    // hfpc ÷ the bare pipeline: the same quantity (sample→command from the scheduled t_k, the
    // same d, the same scheduling), the ratio isolates what hfpc's work and bookkeeping add.
    let tt = pipe_agg(&pipes_tt);
    let ev = pipe_agg(&pipes_ev);
    let ctrl_s2c_p99 = ctrl["sample_to_command_ns"]["p99"].as_f64().unwrap_or(0.0);
    let ratio_tt = ratio(
        ctrl_s2c_p99,
        tt["sample_to_command_ns"]["p99"].as_f64().unwrap_or(0.0),
    );
    let ratio_ev = ratio(
        ctrl_s2c_p99,
        ev["sample_to_command_ns"]["p99"].as_f64().unwrap_or(0.0),
    );
    let plant_rate = services["plant"]["deadline_misses_per_1e5"]
        .as_f64()
        .unwrap_or(f64::NAN);
    let tt_rate = tt["latch_misses_per_1e5"].as_f64().unwrap_or(f64::NAN);
    const GOAL: f64 = 1.2;
    let json = json!({
        "bench": "jitter",
        "quick": c.quick,
        "machine": machine,
        "duration_s": spec.duration_s,
        "runs": runs,
        "period_ns": hfpc_rt::s_to_ns(cfg.controller.period_s),
        "sched": {
            "probe": super::sched_json(&cfg.runtime.controller),
            "plant": super::sched_json(&cfg.runtime.plant),
            "controller": super::sched_json(&cfg.runtime.controller),
            "estimator": super::sched_json(&cfg.runtime.estimator),
        },
        "probe": {
            "cycles": probe_cycles,
            "wakeup_latency_ns": probe_agg,
            "misses": probe_misses,
            "misses_per_1e5": probe_rate,
        },
        "services": services,
        "limits": deploys.iter().map(|d| d.summary["limits"].clone()).collect::<Vec<_>>(),
        "ratio_p99_controller": ctrl_r99,
        "ratio_p99_sample_to_command_to_probe": ctrl_s2c_r99,
        "faulted_runs": faulted.len(),
        "faults": faulted,
        "ratio_p99_plant": services["plant"]["ratio_p99_to_probe"],
        "pipeline": {"time_triggered": tt, "event_driven": ev},
        "ratio_p99_sample_to_command_to_pipeline": ratio_tt,
        "ratio_p99_sample_to_command_to_pipeline_event": ratio_ev,
        "meets_goal_pipeline_ratio": ratio_tt.map(|r| r <= GOAL),
        "meets_goal_plant_misses_vs_probe": plant_rate <= probe_rate,
        "pipeline_misses_vs_probe": ratio(tt_rate, probe_rate),
        "goal_ratio_max": GOAL,
        "meets_goal_ratio": ctrl_r99.map(|r| r <= GOAL),
        "meets_goal_misses": ctrl_rate <= probe_rate,
        "controller_cycle": {
            "exec_p99_ns": cycles.iter().map(|c| c.0).collect::<Vec<_>>(),
            "law_p99_ns": cycles.iter().map(|c| c.1).collect::<Vec<_>>(),
            "ratio_p99_exec_to_law": cycle_ratios,
            "goal_ratio_max": CYCLE_GOAL,
            "runs_meeting_goal": cycle_met,
        },
    });
    let mut t = format!(
        "hfpc bench jitter: {runs} interleaved rounds of {} s runs (probe alone / bare pipeline / three services, order rotating)\n",
        spec.duration_s
    );
    t.push_str(&format!(
        "  probe: clock_nanosleep(TIMER_ABSTIME) at {} µs with runtime.controller's scheduling ({})\n",
        hfpc_rt::s_to_ns(cfg.controller.period_s) / 1000,
        super::sched_json(&cfg.runtime.controller)
    ));
    t.push_str(&format!(
        "  {:<34}{:>12}{:>12}{:>10}{:>14}{:>14}\n",
        "wakeup latency (median of runs)", "p50", "p99", "p99 ratio", "misses/1e5", "overruns/1e5"
    ));
    t.push_str(&format!(
        "  {:<34}{:>12}{:>12}{:>10}{:>14.1}{:>14}\n",
        "probe (timer)",
        us(probe_p50),
        us(probe_p99),
        "1.00×",
        probe_rate,
        "-"
    ));
    for (role, p50, p99, r99, rate, orate, _) in &rows {
        let what = match role {
            Role::Plant => "plant (timer; misses = commands)",
            Role::Controller => "controller (own timer)",
            Role::Estimator => "estimator (signals event)",
        };
        t.push_str(&format!(
            "  {:<34}{:>12}{:>12}{:>10}{:>14.1}{:>14.1}\n",
            what,
            us(*p50),
            us(*p99),
            fmt_ratio(*r99),
            rate,
            orate
        ));
    }
    let s2c = rows[1].6;
    t.push_str(&format!(
        "  controller sample→command p99 {} (deadline {} µs); goal: controller p99 ratio ≤ {GOAL}, misses ≤ the probe's\n  {}\n",
        us(s2c),
        hfpc_rt::s_to_ns(cfg.controller.period_s) / 1000,
        machine.line()
    ));
    t.push_str(&format!(
        "  like for like: controller sample→command p99 (from the scheduled t_k) ÷ probe p99 = {}\n  faulted runs (counted, not aborted): {} of {runs}{}\n",
        fmt_ratio(ctrl_s2c_r99),
        faulted.len(),
        if faulted.is_empty() {
            String::new()
        } else {
            format!(" ({})", faulted.join("; "))
        }
    ));
    t.push_str(&format!(
        "  controller cycle, exec p99 ÷ law p99 in the same cycles, per run: {} (exec p99 {}); goal ≤ {CYCLE_GOAL}: {cycle_met} of {}\n",
        cycle_ratios
            .iter()
            .map(|r| format!("{r:.2}"))
            .collect::<Vec<_>>()
            .join(", "),
        cycles
            .iter()
            .map(|c| us(c.0 as f64))
            .collect::<Vec<_>>()
            .join(", "),
        cycle_ratios.len()
    ));
    let pipe_row = |name: &str, v: &Value, r: Option<f64>| {
        if v.is_null() {
            return String::new();
        }
        let d = &v["sample_to_command_ns"];
        let f = |k: &str| us(d[k].as_f64().unwrap_or(f64::NAN));
        format!(
            "  {:<34}{:>12}{:>12}{:>12}{:>10}{:>14.1}\n",
            name,
            f("p50"),
            f("p99"),
            f("p999"),
            fmt_ratio(r),
            v["latch_misses_per_1e5"].as_f64().unwrap_or(f64::NAN)
        )
    };
    t.push_str(&format!(
        "  {:<34}{:>12}{:>12}{:>12}{:>10}{:>14}\n",
        "sample→command from t_k (median)", "p50", "p99", "p99.9", "hfpc ÷", "misses/1e5"
    ));
    t.push_str(&format!(
        "  {:<34}{:>12}{:>12}{:>12}{:>10}{:>14.1}\n",
        "hfpc (controller; plant misses)",
        us(ctrl["sample_to_command_ns"]["p50"]
            .as_f64()
            .unwrap_or(f64::NAN)),
        us(ctrl_s2c_p99),
        us(ctrl["sample_to_command_ns"]["p999"]
            .as_f64()
            .unwrap_or(f64::NAN)),
        "1.00×",
        plant_rate
    ));
    t.push_str(&pipe_row(
        &format!(
            "bare pipeline, B at t_k + {} µs",
            spec.pipeline_offset_ns / 1000
        ),
        &tt,
        ratio_tt,
    ));
    t.push_str(&pipe_row("bare pipeline, B on the event", &ev, ratio_ev));
    t.push_str(&format!(
        "  goal: hfpc ÷ bare pipeline (time-triggered) ≤ {GOAL} at p99: {}; plant misses {:.1} vs probe {:.1} /1e5; bare pipeline latch at t_k + {} µs, B spins ≤ {} µs for a late sample ({} spins, {} samples late)\n",
        fmt_ratio(ratio_tt),
        plant_rate,
        probe_rate,
        tt["latch_ns"].as_u64().unwrap_or(0) / 1000,
        spec.pipeline_spin_ns / 1000,
        tt["spun"],
        tt["sample_late"],
    ));
    t.push_str(&format!(
        "  safety limits relaxed for the measurement (a host stall must not end it): {}\n",
        deploy::RELAXED_LIMITS.join(", ")
    ));
    Ok(Report { json, text: t })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_timing_figure_is_an_error_not_zero() {
        let pct = json!({"p50": 1, "p99": 2, "p999": 3, "max": 4});
        let full = json!({"timing": {"controller": {
            "cycles": 10, "deadline_misses": 1, "overruns": 0,
            "wakeup_latency_ns": pct, "sample_to_command_ns": pct}}});
        let r = service_run(&full, Role::Controller).unwrap();
        assert_eq!((r.cycles, r.wakeup, r.misses), (10, [1, 2, 3, 4], 1));
        for drop in ["cycles", "deadline_misses", "wakeup_latency_ns"] {
            let mut v = full.clone();
            v["timing"]["controller"]
                .as_object_mut()
                .unwrap()
                .remove(drop);
            assert!(service_run(&v, Role::Controller).is_err(), "{drop}");
        }
        let mut v = full.clone();
        v["timing"]["controller"]["wakeup_latency_ns"]
            .as_object_mut()
            .unwrap()
            .remove("p99");
        assert!(service_run(&v, Role::Controller).is_err(), "p99");
    }

    #[test]
    fn the_cycle_split_is_read_or_its_absence_is_an_error() {
        let pct = |p99| json!({"p50": 1, "p99": p99, "p999": 3, "max": 4});
        let v = json!({"timing": {"controller": {"cycle": {
            "exec_ns": pct(20), "law_ns": pct(9)}}}});
        assert_eq!(cycle_p99s(&v).unwrap(), (20, 9));
        let none = json!({"timing": {"controller": {}}});
        assert!(cycle_p99s(&none).is_err());
    }
}
