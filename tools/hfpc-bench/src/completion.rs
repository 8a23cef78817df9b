//! Completion of the main command: `hfpc run --config <config> --mode realtime` run N times
//! back to back, as a user runs it (the reference's own length, the default safety limits: a
//! host stall that trips the watchdog ends a run here, and that is what is counted).
//!
//! Every run is a result: completed, faulted (exit 4 with its summary: the fault it names), or
//! failed (no summary: the error). Reported: the counts, the spread (min / median / max over
//! the runs that wrote a summary) of the paper's metrics (spec §9: maximum position error,
//! maximum after the transients, force error RMS after the transients, time without contact)
//! and of the host stalls the services counted and rode through.

use super::deploy::{self, DeployResult};
use super::{median, BenchError, Common, Machine, Report};
use hfpc_bus::Role;
use hfpc_services::Mode;
use serde_json::{json, Value};

/// Sizes of a completion benchmark.
#[derive(Debug, Clone)]
pub struct CompletionSpec {
    /// Consecutive runs.
    pub runs: u32,
    /// Run length (s); `None`: the reference's own (the main command).
    pub duration_s: Option<f64>,
}

/// The metrics whose spread is reported (keys of `summary.json`), with their display unit.
pub const METRICS: [(&str, &str, f64); 4] = [
    ("position_error_max_m", "mm", 1e3),
    ("position_error_max_after_transients_m", "mm", 1e3),
    ("force_error_rms_after_transients_n", "N", 1.0),
    // A run can complete and still have lost the contact for a while (a disturbance after a
    // host stall that was ridden through): completion alone does not say it was a good run.
    ("contact_lost_s", "s", 1.0),
];

/// How one run ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Ran to its end, no fault.
    Completed,
    /// A fault latched (the summary names it).
    Faulted(String),
    /// Ended without its summary (the error), or ended early without a fault.
    Failed(String),
}

/// Classify a run from its summary.
pub fn outcome(r: &Result<DeployResult, BenchError>) -> Outcome {
    match r {
        Err(e) => Outcome::Failed(e.to_string()),
        Ok(d) => match &d.fault {
            Some(f) => Outcome::Faulted(f.clone()),
            None if d.summary["completed"] == Value::Bool(true) => Outcome::Completed,
            None => Outcome::Failed(format!("not completed ({} samples)", d.summary["samples"])),
        },
    }
}

/// Host stalls counted by the services in one run (sum over the services) and the longest.
fn stalls(summary: &Value) -> (u64, u64) {
    let t = &summary["timing"];
    let n = Role::ALL
        .iter()
        .map(|r| t[r.name()]["host_stalls"].as_u64().unwrap_or(0))
        .sum();
    let longest = Role::ALL
        .iter()
        .map(|r| t[r.name()]["longest_host_stall_ns"].as_u64().unwrap_or(0))
        .max()
        .unwrap_or(0);
    (n, longest)
}

/// min / median / max of a list (`null` when empty).
fn spread(v: &[f64]) -> Value {
    if v.is_empty() {
        return json!({"min": null, "median": null, "max": null, "n": 0});
    }
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    json!({"min": min, "median": median(v), "max": max, "n": v.len()})
}

/// Run the completion benchmark.
pub fn run(c: &Common, spec: &CompletionSpec) -> Result<Report, BenchError> {
    c.load(&[])?;
    let mut machine = Machine::start();
    let runs = spec.runs.max(1);
    let mut rows = Vec::new();
    let mut summaries = Vec::new();
    for _ in 0..runs {
        let r = deploy::run(&deploy::DeploySpec {
            config: c.config.clone(),
            sets: c.sets.clone(),
            mode: Mode::Realtime,
            duration_s: spec.duration_s,
            out: deploy::out_dir(&c.work_dir, "completion"),
            probe: false,
            relax_limits: false,
        });
        let o = outcome(&r);
        let summary = r.ok().map(|d| d.summary);
        rows.push(o);
        summaries.push(summary);
    }
    machine.finish();
    let completed = rows.iter().filter(|o| **o == Outcome::Completed).count();
    let faulted: Vec<&str> = rows
        .iter()
        .filter_map(|o| match o {
            Outcome::Faulted(f) => Some(f.as_str()),
            _ => None,
        })
        .collect();
    let failed: Vec<&str> = rows
        .iter()
        .filter_map(|o| match o {
            Outcome::Failed(f) => Some(f.as_str()),
            _ => None,
        })
        .collect();
    let with_summary: Vec<&Value> = summaries.iter().flatten().collect();
    let mut metrics = serde_json::Map::new();
    for (k, _, _) in METRICS {
        let v: Vec<f64> = with_summary.iter().filter_map(|s| s[k].as_f64()).collect();
        metrics.insert(k.into(), spread(&v));
    }
    let st: Vec<(u64, u64)> = with_summary.iter().map(|s| stalls(s)).collect();
    let stall_counts: Vec<f64> = st.iter().map(|s| s.0 as f64).collect();
    let longest: Vec<f64> = st.iter().map(|s| s.1 as f64).collect();
    let per_run: Vec<Value> = rows
        .iter()
        .zip(&summaries)
        .map(|(o, s)| {
            let (outcome, reason) = match o {
                Outcome::Completed => ("completed", None),
                Outcome::Faulted(f) => ("faulted", Some(f.clone())),
                Outcome::Failed(f) => ("failed", Some(f.clone())),
            };
            let mut m = serde_json::Map::new();
            m.insert("outcome".into(), outcome.into());
            m.insert("reason".into(), json!(reason));
            if let Some(s) = s {
                for (k, _, _) in METRICS {
                    m.insert(k.into(), s[k].clone());
                }
                let (n, l) = stalls(s);
                m.insert("host_stalls".into(), n.into());
                m.insert("longest_host_stall_ns".into(), l.into());
            }
            Value::Object(m)
        })
        .collect();
    let json = json!({
        "bench": "completion",
        "quick": c.quick,
        "machine": machine,
        "runs": runs,
        "duration_s": spec.duration_s,
        "completed": completed,
        "faulted": faulted.len(),
        "failed": failed.len(),
        "faults": faulted,
        "failures": failed,
        "metrics": metrics,
        "host_stalls": spread(&stall_counts),
        "longest_host_stall_ns": spread(&longest),
        "per_run": per_run,
        "goal_completed": runs,
        "meets_goal": completed == runs as usize,
    });
    let mut t = format!(
        "hfpc bench completion: {runs} consecutive runs of `hfpc run --config {} --mode realtime`{} (default safety limits)\n",
        c.config.display(),
        spec.duration_s
            .map(|d| format!(" --duration {d}"))
            .unwrap_or_default()
    );
    t.push_str(&format!(
        "  completed {completed} / {runs} (goal {runs} / {runs}); faulted {}; failed {}\n",
        faulted.len(),
        failed.len()
    ));
    for (i, o) in rows.iter().enumerate() {
        match o {
            Outcome::Completed => {}
            Outcome::Faulted(f) => t.push_str(&format!("    run {}: faulted: {f}\n", i + 1)),
            Outcome::Failed(f) => t.push_str(&format!("    run {}: failed: {f}\n", i + 1)),
        }
    }
    t.push_str(&format!(
        "  {:<44}{:>12}{:>12}{:>12}\n",
        "spread over the runs with a summary", "min", "median", "max"
    ));
    for (k, unit, scale) in METRICS {
        let s = &metrics[k];
        let f = |x: &Value| {
            x.as_f64()
                .map(|v| format!("{:.4}", v * scale))
                .unwrap_or_else(|| "n/a".into())
        };
        t.push_str(&format!(
            "  {:<44}{:>12}{:>12}{:>12}\n",
            format!("{k} ({unit})"),
            f(&s["min"]),
            f(&s["median"]),
            f(&s["max"])
        ));
    }
    let hs = spread(&stall_counts);
    let hl = spread(&longest);
    let f = |x: &Value, scale: f64| {
        x.as_f64()
            .map(|v| format!("{:.1}", v * scale))
            .unwrap_or_else(|| "n/a".into())
    };
    t.push_str(&format!(
        "  {:<44}{:>12}{:>12}{:>12}\n",
        "host stalls per run (all services)",
        f(&hs["min"], 1.0),
        f(&hs["median"], 1.0),
        f(&hs["max"], 1.0)
    ));
    t.push_str(&format!(
        "  {:<44}{:>12}{:>12}{:>12}\n",
        "longest host stall per run (ms)",
        f(&hl["min"], 1e-6),
        f(&hl["median"], 1e-6),
        f(&hl["max"], 1e-6)
    ));
    t.push_str(&format!("  {}\n", machine.line()));
    Ok(Report { json, text: t })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_and_stalls_of_summaries() {
        let s = spread(&[3.0, 1.0, 2.0]);
        assert_eq!(
            (s["min"].as_f64(), s["median"].as_f64(), s["max"].as_f64()),
            (Some(1.0), Some(2.0), Some(3.0))
        );
        assert_eq!(spread(&[])["n"], 0);
        let summary = json!({"timing": {
            "plant": {"host_stalls": 2, "longest_host_stall_ns": 38_000_000},
            "controller": {"host_stalls": 1, "longest_host_stall_ns": 5_000_000},
            "estimator": {"host_stalls": 0, "longest_host_stall_ns": 0}}});
        assert_eq!(stalls(&summary), (3, 38_000_000));
    }

    #[test]
    fn a_run_without_summary_is_a_failed_result() {
        let r: Result<DeployResult, BenchError> = Err(BenchError::Child("boom".into()));
        assert_eq!(outcome(&r), Outcome::Failed("boom".into()));
    }
}
