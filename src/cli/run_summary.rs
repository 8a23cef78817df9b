//! The summary of a multi-process run (`hfpc run`): the spec §9 metrics of the telemetry the
//! controller recorded, computed by the same code as `hfpc simulate` (so the keys and the
//! numbers agree), plus `mode` and the per-service `timing` block; and the figures.

use hfpc_config::Config;
use hfpc_dynamics::ArmDynamics;
use hfpc_experiment::{contact_name, controller_name};
use hfpc_nodes::metrics::{summarize, RunInfo};
use hfpc_nodes::nodes::{load_arm, scenario_info};
use hfpc_nodes::telemetry::Telemetry;
use hfpc_plots::write_run_plots;
use hfpc_services::{run_duration_s, run_periods, Mode};
use hfpc_task::Reference;
use std::path::Path;

/// The run description `hfpc simulate` uses, for `cfg` and `duration_s`.
pub fn run_info(cfg: &Config, duration_s: f64, fault: Option<String>) -> Result<RunInfo, String> {
    let mut arm = load_arm(cfg).map_err(|e| e.to_string())?;
    let scenario = scenario_info(cfg, &mut arm).map_err(|e| e.to_string())?;
    let reference = Reference::from_config(&cfg.task).map_err(|e| format!("task: {e}"))?;
    let periods = run_periods(duration_s, cfg.controller.period_s) as usize;
    Ok(RunInfo {
        controller: controller_name(cfg.controller.kind).into(),
        contact: contact_name(cfg.contact.model).into(),
        period_s: cfg.controller.period_s,
        transient_window_s: cfg.experiment.transient_window_s,
        corner_times_s: reference.corner_times_s().to_vec(),
        desired_force_n: cfg.task.desired_force_n,
        param_names: arm.base_param_names(),
        params_true: arm.base_params().to_vec(),
        expected_samples: periods + 1,
        fault,
        scenario,
    })
}

/// How a run ended, beside its metrics.
pub struct End {
    /// The latched faults, if any (`role: names; …`).
    pub fault: Option<String>,
    /// Stopped by SIGINT/SIGTERM before its end: the metrics cover the part that ran.
    pub interrupted: bool,
}

/// Read `telemetry`, write `dir/summary.json` and the figures; returns the summary text.
pub fn write(
    cfg: &Config,
    duration_arg: Option<f64>,
    mode: Mode,
    dir: &Path,
    telemetry: &Path,
    timing: serde_json::Value,
    end: End,
) -> Result<String, String> {
    let End { fault, interrupted } = end;
    let duration_s = run_duration_s(cfg, duration_arg).map_err(|e| e.to_string())?;
    let t = Telemetry::read_csv(telemetry).map_err(|e| e.to_string())?;
    let info = run_info(cfg, duration_s, fault)?;
    let summary = summarize(&t, &info);
    let mut v = serde_json::to_value(&summary).map_err(|e| e.to_string())?;
    if let serde_json::Value::Object(o) = &mut v {
        o.insert("mode".into(), mode.name().into());
        o.insert("interrupted".into(), interrupted.into());
        // d of the run's timing contract (plant latch and controller compensation).
        o.insert(
            "actuation_delay_s".into(),
            cfg.plant.actuation_delay_s.into(),
        );
        // The safety limits the services ran with (null: off), so that figures from this
        // run can be read knowing what would have stopped it.
        let sf = &cfg.safety;
        o.insert(
            "limits".into(),
            serde_json::json!({
                "watchdog_missed_commands": cfg.runtime.watchdog_missed_commands,
                "host_stall_ride_through_s": cfg.runtime.host_stall_ride_through_s,
                "max_input_age_s": sf.max_input_age_s,
                "plant_timeout_s": sf.plant_timeout_s,
                "max_tracking_error_m": sf.max_tracking_error_m,
                "max_contact_loss_s": sf.max_contact_loss_s,
            }),
        );
        o.insert("timing".into(), timing);
    }
    let text = serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?;
    let path = dir.join("summary.json");
    std::fs::write(&path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
    if !t.is_empty() {
        write_run_plots(&t, &summary, dir).map_err(|e| format!("figures: {e}"))?;
    }
    let timing = v.get("timing").cloned().unwrap_or_default();
    Ok(format!("{}\n{}", summary.table(), timing_table(&timing)))
}

/// The per-service timing of `summary.json` as a terminal table (µs).
pub fn timing_table(timing: &serde_json::Value) -> String {
    let us = |v: &serde_json::Value, hist: &str, q: &str| -> String {
        v.get(hist)
            .and_then(|h| h.get(q))
            .and_then(serde_json::Value::as_f64)
            .map(|ns| format!("{:.0}", ns * 1e-3))
            .unwrap_or_else(|| "-".into())
    };
    let n = |v: &serde_json::Value, k: &str| -> String {
        v.get(k)
            .and_then(serde_json::Value::as_u64)
            .map(|x| x.to_string())
            .unwrap_or_else(|| "-".into())
    };
    let mut s = String::from("  timing (µs):\n");
    s.push_str(&format!(
        "  {:<11}{:>8}  {:>24}  {:>15}  {:>15}  {:>7} {:>6} {:>8} {:>6}\n",
        "service",
        "cycles",
        "wakeup p50/p99/p999/max",
        "exec p50/p99",
        "sample→cmd p50/p99",
        "misses",
        "stale",
        "refused",
        "stalls"
    ));
    for role in ["plant", "controller", "estimator"] {
        let Some(v) = timing.get(role).filter(|v| !v.is_null()) else {
            s.push_str(&format!("  {role:<11}{:>8}\n", "no data"));
            continue;
        };
        let w = "wakeup_latency_ns";
        let e = "exec_time_ns";
        let c = "sample_to_command_ns";
        s.push_str(&format!(
            "  {:<11}{:>8}  {:>24}  {:>15}  {:>15}  {:>7} {:>6} {:>8} {:>6}\n",
            role,
            n(v, "cycles"),
            format!(
                "{}/{}/{}/{}",
                us(v, w, "p50"),
                us(v, w, "p99"),
                us(v, w, "p999"),
                us(v, w, "max")
            ),
            format!("{}/{}", us(v, e, "p50"), us(v, e, "p99")),
            format!("{}/{}", us(v, c, "p50"), us(v, c, "p99")),
            n(v, "deadline_misses"),
            n(v, "stale_inputs"),
            n(v, "refused_inputs"),
            n(v, "host_stalls"),
        ));
    }
    // The controller's own split: how much of its cycle is the law's step, at p99.
    let cycle = &timing["controller"]["cycle"];
    let p99 = |part: &str| cycle[part]["p99"].as_f64().filter(|&ns| ns > 0.0);
    if let (Some(exec), Some(law)) = (p99("exec_ns"), p99("law_ns")) {
        s.push_str(&format!(
            "  controller cycle p99: exec {:.1} µs = {:.2}× the law's step {:.1} µs (inputs {:.1}, \
             outputs {:.1})\n",
            exec * 1e-3,
            exec / law,
            law * 1e-3,
            p99("inputs_ns").unwrap_or(0.0) * 1e-3,
            p99("outputs_ns").unwrap_or(0.0) * 1e-3,
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_shows_the_controllers_share_of_its_cycle_when_it_is_known() {
        let pct = |p50: u64, p99: u64| serde_json::json!({"p50": p50, "p99": p99, "p999": p99, "max": p99});
        let mut timing = serde_json::json!({"controller": {
            "cycles": 10, "wakeup_latency_ns": pct(20_000, 40_000),
            "exec_time_ns": pct(5_000, 18_000), "sample_to_command_ns": pct(120_000, 150_000),
            "cycle": {"exec_ns": pct(5_000, 18_000), "law_ns": pct(2_500, 10_000),
                      "inputs_ns": pct(500, 3_000), "outputs_ns": pct(500, 4_000)}}});
        let t = timing_table(&timing);
        assert!(t.contains("controller cycle p99: exec 18.0 µs = 1.80× the law's step 10.0 µs (inputs 3.0, outputs 4.0)"), "{t}");
        assert!(t.contains("5/18"), "{t}");
        // Without the split (a controller that did not write it) the line is left out.
        if let Some(c) = timing["controller"].as_object_mut() {
            c.remove("cycle");
        }
        assert!(!timing_table(&timing).contains("controller cycle"));
    }
}
