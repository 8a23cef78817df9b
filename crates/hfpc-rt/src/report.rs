//! Serialisable views of [`NodeDiagnostics`]: the per-service rows of `hfpc stats --json` and
//! the `timing` block of `hfpc run`'s `summary.json`.

use hfpc_msgs::*;
use serde::{Deserialize, Serialize};

/// Percentiles of one quantity (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PercentilesNs {
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Maximum.
    pub max: u64,
}

impl From<Percentiles> for PercentilesNs {
    fn from(p: Percentiles) -> Self {
        PercentilesNs {
            p50: p.p50_ns,
            p99: p.p99_ns,
            p999: p.p999_ns,
            max: p.max_ns,
        }
    }
}

/// Where the controller's cycle went, over the cycles of one run (`hfpc-controller --profile`,
/// `timing.controller.cycle` of `summary.json`). Each part over the cycles it ran in: `exec`
/// from the sample taken to the outputs out, which holds `inputs` (the samples, the estimate
/// and their checks), `core` (which holds `law`, the law's step) and `outputs` (publish and
/// notify); `after_outputs` follows `exec` (statistics, the telemetry row, the next loans).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CycleProfile {
    /// Sample taken → outputs out (the service's execution time).
    pub exec_ns: PercentilesNs,
    /// The law's step inside `core`.
    pub law_ns: PercentilesNs,
    /// Samples, estimate, validation.
    pub inputs_ns: PercentilesNs,
    /// The control core: the law and the cycle's tool position.
    pub core_ns: PercentilesNs,
    /// Publish and notify of the command and the adaptation signals.
    pub outputs_ns: PercentilesNs,
    /// What follows the outputs.
    pub after_outputs_ns: PercentilesNs,
}

/// The `timing` entry of one service in `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ServiceTiming {
    /// Cycles run.
    pub cycles: u64,
    /// Nominal period (ns).
    pub period_ns: u64,
    /// Wakeup latency (actual − scheduled).
    pub wakeup_latency_ns: PercentilesNs,
    /// Execution time per cycle.
    pub exec_time_ns: PercentilesNs,
    /// Sample → command latency.
    pub sample_to_command_ns: PercentilesNs,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Longest run of consecutive misses.
    pub max_consecutive_misses: u64,
    /// Stale inputs.
    pub stale_inputs: u64,
    /// Refused inputs.
    pub refused_inputs: u64,
    /// Overruns.
    pub overruns: u64,
    /// Host stalls ridden through (docs/safety.md).
    pub host_stalls: u64,
    /// Longest host stall seen (ns, µs resolution).
    pub longest_host_stall_ns: u64,
}

impl From<&NodeDiagnostics> for ServiceTiming {
    fn from(d: &NodeDiagnostics) -> Self {
        ServiceTiming {
            cycles: d.cycles,
            period_ns: d.period_ns,
            wakeup_latency_ns: d.wakeup_latency_ns.into(),
            exec_time_ns: d.exec_time_ns.into(),
            sample_to_command_ns: d.sample_to_command_ns.into(),
            deadline_misses: d.deadline_misses,
            max_consecutive_misses: d.max_consecutive_misses,
            stale_inputs: d.stale_inputs,
            refused_inputs: d.refused_inputs,
            overruns: d.overruns,
            host_stalls: u64::from(d.host_stalls),
            longest_host_stall_ns: u64::from(d.longest_host_stall_us) * 1000,
        }
    }
}

/// Every fault bit with its name (docs/bus.md).
pub const FAULT_NAMES: [(u32, &str); 11] = [
    (FAULT_WATCHDOG, "watchdog"),
    (FAULT_COMPUTATION, "computation"),
    (FAULT_REFUSED_INPUT, "refused_input"),
    (FAULT_ESTOP, "estop"),
    (FAULT_OVERCURRENT, "overcurrent"),
    (FAULT_JOINT_LIMIT, "joint_limit"),
    (FAULT_STALE_INPUT, "stale_input"),
    (FAULT_BAD_INPUT, "bad_input"),
    (FAULT_CONTACT_LOSS, "contact_loss"),
    (FAULT_TRACKING_ERROR, "tracking_error"),
    (FAULT_DRIVE, "drive"),
];

/// Names of the set fault bits.
pub fn fault_names(bits: u32) -> Vec<&'static str> {
    FAULT_NAMES
        .iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, n)| *n)
        .collect()
}

/// Name of one fault bit ("none" for 0, "unknown" for an undefined bit).
pub fn fault_name(bit: u32) -> &'static str {
    if bit == 0 {
        return "none";
    }
    FAULT_NAMES
        .iter()
        .find(|(b, _)| *b == bit)
        .map(|(_, n)| *n)
        .unwrap_or("unknown")
}

/// Names of the set status flags.
pub fn flag_names(bits: u32) -> Vec<&'static str> {
    let mut v = Vec::new();
    if bits & FLAG_ADAPTATION_FROZEN != 0 {
        v.push("adaptation_frozen");
    }
    if bits & FLAG_SCHED_FIFO != 0 {
        v.push("sched_fifo");
    }
    if bits & FLAG_MLOCKALL != 0 {
        v.push("mlockall");
    }
    if bits & FLAG_AFFINITY != 0 {
        v.push("affinity");
    }
    if bits & FLAG_LOCKSTEP != 0 {
        v.push("lockstep");
    }
    if bits & FLAG_PLANT_ABSENT != 0 {
        v.push("plant_absent");
    }
    if bits & FLAG_OUTPUT_STOPPED != 0 {
        v.push("output_stopped");
    }
    if bits & FLAG_IDLE_LIMITED != 0 {
        v.push("idle_limited");
    }
    v
}

/// One row of `hfpc stats --json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ServiceRow {
    /// Role name.
    pub role: &'static str,
    /// State name.
    pub state: &'static str,
    /// Process id.
    pub pid: u32,
    /// Experiment time of the service (s).
    pub sim_time_s: f64,
    /// Cycle rate over the last refresh (Hz), when two messages were seen.
    pub rate_hz: Option<f64>,
    /// Timing and counters.
    #[serde(flatten)]
    pub timing: ServiceTiming,
    /// Current run of consecutive misses.
    pub consecutive_misses: u64,
    /// Last refusal reason.
    pub last_refusal: &'static str,
    /// Latched faults.
    pub faults: Vec<&'static str>,
    /// Status flags.
    pub flags: Vec<&'static str>,
    /// Faults latched since the start.
    pub faults_latched: u64,
    /// The last latched fault.
    pub last_fault: &'static str,
    /// `CLOCK_MONOTONIC` (ns) of the last latch, 0 = none.
    pub last_fault_ns: u64,
    /// Re-enables accepted.
    pub enables: u32,
}

impl ServiceRow {
    /// Row of a diagnostics message; `rate_hz` from an earlier message of the same service.
    pub fn new(d: &NodeDiagnostics, earlier: Option<&NodeDiagnostics>) -> ServiceRow {
        let rate_hz = earlier.and_then(|e| {
            let dt = d.header.sent_ns.checked_sub(e.header.sent_ns)?;
            (dt > 0 && d.cycles >= e.cycles).then(|| (d.cycles - e.cycles) as f64 * 1e9 / dt as f64)
        });
        ServiceRow {
            role: Role::from_u32(d.role).map(Role::name).unwrap_or("unknown"),
            state: d.service_state().name(),
            pid: d.pid,
            sim_time_s: d.header.sim_time_s,
            rate_hz,
            timing: d.into(),
            consecutive_misses: d.consecutive_misses,
            last_refusal: Refusal::code_name(d.last_refusal),
            faults: fault_names(d.fault_bits),
            flags: flag_names(d.flags),
            faults_latched: d.faults_latched,
            last_fault: fault_name(d.last_fault),
            last_fault_ns: d.last_fault_ns,
            enables: d.enables,
        }
    }
}
