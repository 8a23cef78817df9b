//! Optional real-time scheduling of a service from [`SchedConfig`]: SCHED_FIFO priority, CPU
//! affinity, `mlockall`. A setting that the system refuses (no CAP_SYS_NICE, RLIMIT_MEMLOCK,
//! no such CPU) is warned about through `tracing` with the reason — never silently ignored —
//! and the service runs on without it. The result is reported in the diagnostics flags.

use hfpc_msgs::{FLAG_AFFINITY, FLAG_MLOCKALL, FLAG_SCHED_FIFO};
use serde::{Deserialize, Serialize};

/// Scheduling of one service (applied at start; refused permissions are warned, never silent).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SchedConfig {
    /// SCHED_FIFO priority 1..99; none = SCHED_OTHER.
    #[serde(default)]
    pub fifo_priority: Option<i32>,
    /// Pin to this CPU.
    #[serde(default)]
    pub cpu: Option<usize>,
    /// Lock all memory (mlockall) to avoid page faults in the loop.
    #[serde(default)]
    pub mlockall: bool,
}

/// What was actually applied.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SchedOutcome {
    /// SCHED_FIFO with this priority is active.
    pub fifo_priority: Option<i32>,
    /// Pinned to this CPU.
    pub cpu: Option<usize>,
    /// All memory locked.
    pub mlockall: bool,
}

impl SchedOutcome {
    /// Diagnostics `FLAG_*` bits.
    pub fn flags(&self) -> u32 {
        let mut f = 0;
        if self.fifo_priority.is_some() {
            f |= FLAG_SCHED_FIFO;
        }
        if self.cpu.is_some() {
            f |= FLAG_AFFINITY;
        }
        if self.mlockall {
            f |= FLAG_MLOCKALL;
        }
        f
    }
}

/// Apply `cfg` to the calling thread / process; `role` names the service in warnings and
/// `key` is the config section (`runtime.controller`).
pub fn apply(cfg: &SchedConfig, role: &str, key: &str) -> SchedOutcome {
    let mut out = SchedOutcome::default();
    // SCHED_OTHER threads get 50 µs of timer slack by default: absolute sleeps would wake up
    // to 50 µs late. 1 ns = as exact as the hrtimer allows (no privilege needed).
    // SAFETY: plain prctl with constant arguments.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) } != 0 {
        tracing::warn!(
            role,
            error = %std::io::Error::last_os_error(),
            "PR_SET_TIMERSLACK failed; wakeups may be up to 50 µs late"
        );
    }
    if cfg.mlockall {
        // SAFETY: plain syscall with constant flags.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r == 0 {
            out.mlockall = true;
            tracing::info!(role, "mlockall active");
        } else {
            tracing::warn!(
                role,
                error = %std::io::Error::last_os_error(),
                "{key}.mlockall = true but mlockall failed (needs CAP_IPC_LOCK or a large \
                 RLIMIT_MEMLOCK); running with pageable memory"
            );
        }
    }
    if let Some(cpu) = cfg.cpu {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET bounds-checks the index
        // against the set size.
        let r = unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            if cpu < 8 * core::mem::size_of::<libc::cpu_set_t>() {
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
            } else {
                -2
            }
        };
        if r == 0 {
            out.cpu = Some(cpu);
            tracing::info!(role, cpu, "pinned to CPU");
        } else {
            let why = if r == -2 {
                "CPU index too large".to_string()
            } else {
                std::io::Error::last_os_error().to_string()
            };
            tracing::warn!(
                role,
                cpu,
                error = %why,
                "{key}.cpu = {cpu} but sched_setaffinity failed; running unpinned"
            );
        }
    }
    if let Some(prio) = cfg.fifo_priority {
        let param = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: valid sched_param for pid 0 (the caller).
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r == 0 {
            out.fifo_priority = Some(prio);
            tracing::info!(role, priority = prio, "SCHED_FIFO active");
        } else {
            tracing::warn!(
                role,
                priority = prio,
                error = %std::io::Error::last_os_error(),
                "{key}.fifo_priority = {prio} but SCHED_FIFO was refused (needs root or \
                 CAP_SYS_NICE / RLIMIT_RTPRIO); running under SCHED_OTHER"
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_requested_nothing_applied() {
        let o = apply(&SchedConfig::default(), "test", "runtime.test");
        assert_eq!(o, SchedOutcome::default());
        assert_eq!(o.flags(), 0);
    }

    #[test]
    fn an_impossible_cpu_is_refused_not_fatal() {
        let cfg = SchedConfig {
            fifo_priority: None,
            cpu: Some(100_000),
            mlockall: false,
        };
        let o = apply(&cfg, "test", "runtime.test");
        assert_eq!(o.cpu, None);
    }
}
