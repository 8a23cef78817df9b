//! The reference probe: a bare `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` loop on the
//! grid t0 + kT with the scheduling a service is configured with (SCHED_FIFO priority, CPU,
//! mlockall, timer slack and the idle-state limit, applied by the same
//! [`hfpc_rt::sched::apply`]) and nothing else: the timing floor of the machine at that moment,
//! which on a shared VM moves from minute to minute. It runs in its own process
//! (`hfpc bench probe`), like a service.
//!
//! Wakeup latency = actual − scheduled wakeup, as the plant measures its timer. A miss is a
//! wakeup after the next deadline (latency > T): the loop could not have finished a cycle in
//! its period even with no work — the plant counts the same event as an overrun.

use super::{exe, init_child_logging, parse_child_json, BenchError, Dist};
use hfpc_bus::Role;
use hfpc_config::Config;
use hfpc_rt::{s_to_ns, LatencyHistogram, PeriodicTimer};
use hfpc_services::run_periods;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// Time from start to the first deadline (ns), as the plant's grid.
const START_LEAD_NS: u64 = 20_000_000;

/// What a probe run measured.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProbeResult {
    /// Wakeups (N + 1 for a run of N periods, as the plant).
    pub cycles: u64,
    /// Period (ns).
    pub period_ns: u64,
    /// Wakeup latency (ns).
    pub wakeup_latency_ns: Dist,
    /// Wakeups later than the next deadline.
    pub misses: u64,
    /// Scheduling actually applied.
    pub fifo_priority: Option<i32>,
    /// CPU pinned to.
    pub cpu: Option<usize>,
    /// mlockall active.
    pub mlockall: bool,
    /// The PM QoS CPU latency request held (µs).
    #[serde(default)]
    pub idle_exit_latency_max_us: Option<i32>,
}

/// The scheduling section of a role.
pub fn sched_of(cfg: &Config, role: Role) -> &hfpc_config::SchedConfig {
    match role {
        Role::Plant => &cfg.runtime.plant,
        Role::Controller => &cfg.runtime.controller,
        Role::Estimator => &cfg.runtime.estimator,
    }
}

/// Run the probe in this process for `duration_s` at the control period with `role`'s
/// scheduling.
pub fn run_probe(cfg: &Config, role: Role, duration_s: f64) -> ProbeResult {
    let key = format!("runtime.{}", role.name());
    let s = hfpc_rt::sched::apply(sched_of(cfg, role), "bench-probe", &key);
    let period_ns = s_to_ns(cfg.controller.period_s);
    let periods = run_periods(duration_s, cfg.controller.period_s);
    let mut h = LatencyHistogram::new();
    let mut misses = 0;
    let mut timer = PeriodicTimer::starting_in(START_LEAD_NS, period_ns);
    for _ in 0..=periods {
        let lat = timer.wait().latency_ns();
        h.record(lat);
        if lat > period_ns {
            misses += 1;
        }
    }
    ProbeResult {
        cycles: h.count(),
        period_ns,
        wakeup_latency_ns: Dist::of(&h),
        misses,
        fifo_priority: s.fifo_priority,
        cpu: s.cpu,
        mlockall: s.mlockall,
        idle_exit_latency_max_us: s.idle_exit_latency_max_us,
    }
}

/// Entry point of `hfpc bench probe` (prints one JSON line).
pub fn child_main(cfg: &Config, role: Role, duration_s: f64) -> Result<(), BenchError> {
    init_child_logging();
    let r = run_probe(cfg, role, duration_s);
    let line = serde_json::to_string(&r).map_err(|e| BenchError::Io(e.to_string()))?;
    println!("{line}");
    Ok(())
}

/// Start a probe child process.
pub fn spawn(
    config: &Path,
    sets: &[String],
    role: Role,
    duration_s: f64,
) -> Result<Child, BenchError> {
    let mut cmd = Command::new(exe()?);
    cmd.args(["bench", "probe", "--config"]).arg(config);
    for s in sets {
        cmd.arg("--set").arg(s);
    }
    cmd.args(["--role", role.name(), "--duration"])
        .arg(format!("{duration_s}"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped());
    cmd.spawn()
        .map_err(|e| BenchError::Child(format!("cannot start the probe: {e}")))
}

/// Wait for a probe child and read its result.
pub fn collect(child: Child) -> Result<ProbeResult, BenchError> {
    let out = child
        .wait_with_output()
        .map_err(|e| BenchError::Child(format!("probe: {e}")))?;
    if !out.status.success() {
        return Err(BenchError::Child(format!("probe failed ({})", out.status)));
    }
    let v = parse_child_json("probe", &out.stdout)?;
    serde_json::from_value(v).map_err(|e| BenchError::Child(format!("probe output: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_probe_counts_every_wakeup() {
        let cfg = Config::load(
            Path::new(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../config/paper.toml"
            )),
            &[],
        )
        .unwrap();
        let r = run_probe(&cfg, Role::Controller, 0.01);
        // 10 periods of 1 ms → 11 wakeups, as the plant's grid k = 0 … N.
        assert_eq!(r.cycles, 11);
        assert_eq!(r.period_ns, 1_000_000);
        assert_eq!(r.wakeup_latency_ns.count, 11);
        assert!(r.misses <= r.cycles);
        assert!(r.wakeup_latency_ns.p50 <= r.wakeup_latency_ns.max);
    }
}
