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

/// Apply `cfg` to the calling thread / process; `role` names the service in the log and
/// `key` is the config section (`runtime.controller`). One line says what is active, one
/// warning (for the whole service) what the host refused and why.
pub fn apply(cfg: &SchedConfig, role: &str, key: &str) -> SchedOutcome {
    let mut out = SchedOutcome::default();
    // Set once at start: the refusals of this service, each with its key and reason.
    let mut refused: Vec<String> = Vec::new();
    // SCHED_OTHER threads get 50 µs of timer slack by default: absolute sleeps would wake up
    // to 50 µs late. 1 ns = as exact as the hrtimer allows (no privilege needed).
    // SAFETY: plain prctl with constant arguments.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) } != 0 {
        refused.push(format!(
            "PR_SET_TIMERSLACK ({}; wakeups may be up to 50 µs late)",
            std::io::Error::last_os_error()
        ));
    }
    if cfg.mlockall {
        // SAFETY: plain syscall with constant flags.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r == 0 {
            out.mlockall = true;
        } else {
            refused.push(format!(
                "{key}.mlockall ({}; needs CAP_IPC_LOCK or a large RLIMIT_MEMLOCK: pageable \
                 memory)",
                std::io::Error::last_os_error()
            ));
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
        } else {
            let why = if r == -2 {
                "CPU index too large".to_string()
            } else {
                std::io::Error::last_os_error().to_string()
            };
            refused.push(format!("{key}.cpu = {cpu} ({why}: unpinned)"));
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
        } else {
            refused.push(format!(
                "{key}.fifo_priority = {prio} ({}; needs root or CAP_SYS_NICE / RLIMIT_RTPRIO: \
                 SCHED_OTHER)",
                std::io::Error::last_os_error()
            ));
        }
    }
    if out != SchedOutcome::default() {
        tracing::info!(
            role,
            fifo_priority = ?out.fifo_priority,
            cpu = ?out.cpu,
            mlockall = out.mlockall,
            "real-time scheduling active"
        );
    }
    if !refused.is_empty() {
        tracing::warn!(
            role,
            "the host refused {}; the service runs on without it",
            refused.join("; ")
        );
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
