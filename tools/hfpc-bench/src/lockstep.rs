//! Lockstep throughput. Simulated seconds per wall second of the paper
//! experiment across three processes (`hfpc run --mode lockstep`) against the same experiment
//! in one process (the runner of `hfpc simulate`), interleaved runs.
//!
//! Two views, each with its own baseline:
//! - **cycling**: multi-process = from the plant's `running` to the plant's and controller's
//!   `finished` (instants stamped by the plant when it published them); single-process = the
//!   runner's period loop (`Experiment::step_period` until the end), in this process.
//! - **end to end**: the wall time of the whole `hfpc run --mode lockstep` command (start-up of
//!   the three services, the run, summary, figures) against the whole `hfpc simulate` command
//!   (same outputs), both child processes.
//!
//! The multi-process summary must equal the single-process one (tested in
//! tests/services.rs); the largest relative difference of its numbers is reported as a check.

use super::deploy::{self, DeployResult};
use super::{exe, median, ratio, BenchError, Common, Machine, Report};
use hfpc_experiment::Experiment;
use hfpc_rt::monotonic_ns;
use hfpc_services::{run_duration_s, run_periods, Mode};
use serde_json::{json, Value};
use std::process::{Command, Stdio};

/// Sizes of a lockstep benchmark.
#[derive(Debug, Clone)]
pub struct LockstepSpec {
    /// Simulated length (s); `None` = the paper experiment's own (the reference's duration).
    pub duration_s: Option<f64>,
    /// Runs of each kind.
    pub runs: u32,
}

/// One in-process run: (wall time of the period loop in s, summary).
fn single(c: &Common, sets: &[String]) -> Result<(f64, Value), BenchError> {
    let cfg = c.load(sets)?;
    let mut exp = Experiment::from_config(&cfg).map_err(|e| BenchError::Config(e.to_string()))?;
    let t0 = monotonic_ns();
    while exp.step_period() {}
    let wall = (monotonic_ns() - t0) as f64 * 1e-9;
    let out = exp.run();
    let v = serde_json::to_value(&out.summary).map_err(|e| BenchError::Io(e.to_string()))?;
    Ok((wall, v))
}

/// `hfpc simulate` as a child: wall time (s).
fn simulate_command(c: &Common, sets: &[String]) -> Result<f64, BenchError> {
    let out = deploy::out_dir(&c.work_dir, "simulate");
    let mut cmd = Command::new(exe()?);
    cmd.arg("simulate").arg("--config").arg(&c.config);
    for s in c.sets.iter().chain(sets) {
        cmd.arg("--set").arg(s);
    }
    cmd.arg("--out")
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let t0 = monotonic_ns();
    let o = cmd
        .output()
        .map_err(|e| BenchError::Child(format!("cannot run hfpc simulate: {e}")))?;
    let wall = (monotonic_ns() - t0) as f64 * 1e-9;
    if !o.status.success() {
        return Err(BenchError::Child(format!(
            "hfpc simulate failed ({}): {}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        )));
    }
    Ok(wall)
}

/// Largest difference between two summaries over the keys of `b` (`timing` left out): for
/// numbers relative for |b| ≥ 1 and absolute below (the convention of tests/services.rs); any
/// other difference — a key of `b` missing in `a`, arrays of different lengths, a string,
/// boolean or null that differs (`stable`, `completed`, `fault`, a NaN metric) — is infinite.
pub fn max_rel_diff(a: &Value, b: &Value) -> f64 {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => y
            .iter()
            .filter(|(k, _)| k.as_str() != "timing")
            .map(|(k, v)| x.get(k).map_or(f64::INFINITY, |u| max_rel_diff(u, v)))
            .fold(0.0, f64::max),
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .map(|(u, v)| max_rel_diff(u, v))
            .fold(0.0, f64::max),
        (Value::Number(x), Value::Number(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) => (x - y).abs() / y.abs().max(1.0),
            _ => f64::INFINITY,
        },
        _ if a == b => 0.0,
        _ => f64::INFINITY,
    }
}

/// Run the lockstep throughput benchmark.
pub fn run(c: &Common, spec: &LockstepSpec) -> Result<Report, BenchError> {
    let cfg = c.load(&[])?;
    let duration_s =
        run_duration_s(&cfg, spec.duration_s).map_err(|e| BenchError::Config(e.to_string()))?;
    let periods = run_periods(duration_s, cfg.controller.period_s);
    let sim_s = periods as f64 * cfg.controller.period_s;
    let sets = vec![format!("experiment.duration_s={duration_s}")];
    let mut machine = Machine::start();
    let runs = spec.runs.max(1);
    let mut single_wall = Vec::new();
    let mut simulate_wall = Vec::new();
    let mut multi: Vec<DeployResult> = Vec::new();
    let mut single_summary = Value::Null;
    for r in 0..runs {
        let multi_first = r % 2 == 1;
        for step in 0..2 {
            if (step == 0) == multi_first {
                let mut all = c.sets.clone();
                all.extend(sets.iter().cloned());
                multi.push(deploy::run(&deploy::DeploySpec {
                    config: c.config.clone(),
                    sets: all,
                    mode: Mode::Lockstep,
                    duration_s: Some(duration_s),
                    out: deploy::out_dir(&c.work_dir, "lockstep"),
                    probe: false,
                    relax_limits: false,
                })?);
            } else {
                let (w, s) = single(c, &sets)?;
                single_wall.push(w);
                single_summary = s;
                simulate_wall.push(simulate_command(c, &sets)?);
            }
        }
    }
    machine.finish();
    let multi_cycling: Vec<f64> = multi.iter().filter_map(|d| d.cycling_s).collect();
    if multi_cycling.len() != multi.len() {
        return Err(BenchError::Child(
            "a lockstep run did not report its running/finished instants".into(),
        ));
    }
    let multi_wall: Vec<f64> = multi.iter().map(|d| d.wall_s).collect();
    let thr = |w: &[f64]| w.iter().map(|w| sim_s / w).collect::<Vec<_>>();
    let (s_c, m_c) = (median(&thr(&single_wall)), median(&thr(&multi_cycling)));
    let (s_e, m_e) = (median(&thr(&simulate_wall)), median(&thr(&multi_wall)));
    let r_c = ratio(m_c, s_c);
    let r_e = ratio(m_e, s_e);
    let diff = multi
        .iter()
        .map(|d| max_rel_diff(&d.summary, &single_summary))
        .fold(0.0, f64::max);
    const GOAL: f64 = 0.5;
    let json = json!({
        "bench": "lockstep",
        "quick": c.quick,
        "machine": machine,
        "simulated_s": sim_s,
        "periods": periods,
        "runs": runs,
        "single": {
            "cycling_wall_s": single_wall,
            "cycling_sim_s_per_wall_s": s_c,
            "end_to_end_wall_s": simulate_wall,
            "end_to_end_sim_s_per_wall_s": s_e,
        },
        "multi": {
            "cycling_wall_s": multi_cycling,
            "cycling_sim_s_per_wall_s": m_c,
            "end_to_end_wall_s": multi_wall,
            "end_to_end_sim_s_per_wall_s": m_e,
        },
        "ratio": r_c,
        "ratio_end_to_end": r_e,
        "summary_max_rel_diff": diff,
        "goal_ratio_min": GOAL,
        "meets_goal": r_c.map(|r| r >= GOAL),
    });
    let mut t = format!(
        "hfpc bench lockstep: the paper experiment ({sim_s:.3} s simulated, {periods} periods), {runs} interleaved runs\n"
    );
    t.push_str(&format!(
        "  {:<44}{:>14}{:>16}{:>10}{:>8}\n",
        "simulated s per wall s (median)", "3 processes", "1 process", "ratio", "goal"
    ));
    t.push_str(&format!(
        "  {:<44}{:>14.2}{:>16.2}{:>10}{:>8}\n",
        "cycling (running→finished vs runner loop)",
        m_c,
        s_c,
        super::fmt_ratio(r_c),
        format!("≥ {GOAL}")
    ));
    t.push_str(&format!(
        "  {:<44}{:>14.2}{:>16.2}{:>10}\n",
        "end to end (hfpc run vs hfpc simulate)",
        m_e,
        s_e,
        super::fmt_ratio(r_e)
    ));
    t.push_str(&format!(
        "  per period: 3 processes {:.1} µs, 1 process {:.1} µs; summaries agree to {diff:.1e}\n  {}\n",
        1e6 / (m_c * (periods as f64 / sim_s)),
        1e6 / (s_c * (periods as f64 / sim_s)),
        machine.line()
    ));
    Ok(Report { json, text: t })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_difference_of_summaries() {
        let a = json!({"x": 1.0, "v": [1.0, 2.0], "s": "a", "n": null, "timing": {"t": 5},
                       "extra": 1});
        let b = json!({"x": 1.0, "v": [1.0, 2.2], "s": "a", "n": null});
        assert!((max_rel_diff(&a, &b) - 0.2 / 2.2).abs() < 1e-12);
        assert_eq!(max_rel_diff(&b, &b), 0.0);
    }

    #[test]
    fn a_difference_that_is_not_a_number_is_never_hidden() {
        let b = json!({"x": 1.0, "stable": true, "fault": null, "v": [1.0, 2.0]});
        for (k, v) in [
            ("stable", json!(false)),
            ("fault", json!("plant: watchdog")),
            ("x", Value::Null),
            ("v", json!([1.0])),
        ] {
            let mut a = b.clone();
            a[k] = v;
            assert_eq!(max_rel_diff(&a, &b), f64::INFINITY, "{k}");
        }
        let mut a = b.clone();
        if let Some(o) = a.as_object_mut() {
            o.remove("stable");
        }
        assert_eq!(max_rel_diff(&a, &b), f64::INFINITY, "a key missing");
    }
}
