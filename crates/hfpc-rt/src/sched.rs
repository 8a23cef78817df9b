//! Optional real-time scheduling of a service from [`SchedConfig`]: SCHED_FIFO priority, CPU
//! affinity, `mlockall` and a PM QoS limit on the CPUs' idle states ([`CpuLatencyRequest`]).
//! A setting that the system refuses (no CAP_SYS_NICE, RLIMIT_MEMLOCK, no such CPU, no access
//! to `/dev/cpu_dma_latency`) is warned about through `tracing` with the reason — never
//! silently ignored — and the service runs on without it. The result is reported in the
//! diagnostics flags.

use hfpc_msgs::{FLAG_AFFINITY, FLAG_IDLE_LIMITED, FLAG_MLOCKALL, FLAG_SCHED_FIFO};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{Read, Write};
use std::sync::Mutex;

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
    /// The deepest CPU idle state allowed while the service runs, by its exit latency (s):
    /// held as the kernel's PM QoS CPU latency request ([`CpuLatencyRequest`]); 0 = the idle
    /// CPUs poll and never halt. None = the kernel's default (any idle state).
    #[serde(default)]
    pub idle_exit_latency_max_s: Option<f64>,
}

/// Largest [`SchedConfig::idle_exit_latency_max_s`]: the kernel takes the request as an `s32`
/// in µs.
pub const IDLE_EXIT_LATENCY_MAX_S: f64 = i32::MAX as f64 * 1e-6;

impl SchedConfig {
    /// Check every value: on error, the field (without its section) and the reason.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if let Some(pr) = self.fifo_priority {
            if !(1..=99).contains(&pr) {
                return Err(("fifo_priority", format!("must be in 1..=99, got {pr}")));
            }
        }
        if let Some(s) = self.idle_exit_latency_max_s {
            if !(0.0..=IDLE_EXIT_LATENCY_MAX_S).contains(&s) {
                return Err((
                    "idle_exit_latency_max_s",
                    format!("must be in [0, {IDLE_EXIT_LATENCY_MAX_S}] s, got {s}"),
                ));
            }
        }
        Ok(())
    }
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
    /// The PM QoS CPU latency request held (µs).
    pub idle_exit_latency_max_us: Option<i32>,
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
        if self.idle_exit_latency_max_us.is_some() {
            f |= FLAG_IDLE_LIMITED;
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
    if let Some(limit_s) = cfg.idle_exit_latency_max_s {
        // Checked to [0, IDLE_EXIT_LATENCY_MAX_S] by `SchedConfig::check`; the cast saturates.
        let us = (limit_s * 1e6).floor() as i32;
        match CpuLatencyRequest::hold(us) {
            Ok(req) => {
                out.idle_exit_latency_max_us = Some(us);
                // Replaces an earlier request of this process (dropped after the new one holds).
                // A poisoned lock still holds a valid Option: take it over rather than drop `req`.
                let mut held = HELD_CPU_LATENCY
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                *held = Some(req);
            }
            Err(e) => refused.push(format!(
                "{key}.idle_exit_latency_max_s = {limit_s} ({CPU_DMA_LATENCY}: {e}; needs root: \
                 the CPUs may enter any idle state)"
            )),
        }
    }
    if out != SchedOutcome::default() {
        tracing::info!(
            role,
            fifo_priority = ?out.fifo_priority,
            cpu = ?out.cpu,
            mlockall = out.mlockall,
            idle_exit_latency_max_us = ?out.idle_exit_latency_max_us,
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

/// The kernel's PM QoS CPU latency interface (Documentation/power/pm_qos_interface.rst).
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// The request [`apply`] made, held for the life of the process as `mlockall` is.
static HELD_CPU_LATENCY: Mutex<Option<CpuLatencyRequest>> = Mutex::new(None);

/// A PM QoS CPU latency request: while it is held the cpuidle governor picks no idle state whose
/// exit latency exceeds it, on every CPU (the kernel keeps the smallest of all requests).
///
/// Why the services hold one: a timer wakes a halted CPU only after the idle state's exit, and
/// on a KVM guest the halt is a VM exit, after which the host may run anything on that core and
/// leave the service's caches cold. On the 2-vCPU KVM test host (cpuidle driver `haltpoll`),
/// with 0 held the controller's wakeup latency p99 went from 83–135 µs to 40–61 µs and its
/// cycle's execution time p99 from 23–57 µs to 14–24 µs (six alternated runs each,
/// docs/performance.md). cyclictest holds 0 by default, so its figures compare with a service
/// only when the service does too. The cost: an idle CPU spins (on a VM, the host sees the
/// vCPU busy).
#[derive(Debug)]
pub struct CpuLatencyRequest {
    /// Held open: closing it withdraws the request.
    _file: File,
}

impl CpuLatencyRequest {
    /// Request `us` µs (0 = poll only); released when the value is dropped (the file closed).
    pub fn hold(us: i32) -> std::io::Result<CpuLatencyRequest> {
        let mut file = File::options().write(true).open(CPU_DMA_LATENCY)?;
        // The kernel takes a binary s32 (or a hex string) and keeps it until the file is closed.
        file.write_all(&us.to_ne_bytes())?;
        Ok(CpuLatencyRequest { _file: file })
    }
}

/// The PM QoS CPU latency limit in force on the host (µs), the smallest of all requests
/// (`i32::MAX` µs = 2 000 s when there is none).
pub fn cpu_latency_in_force_us() -> std::io::Result<i32> {
    let mut b = [0u8; 4];
    File::open(CPU_DMA_LATENCY)?.read_exact(&mut b)?;
    Ok(i32::from_ne_bytes(b))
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
            cpu: Some(100_000),
            ..SchedConfig::default()
        };
        let o = apply(&cfg, "test", "runtime.test");
        assert_eq!(o.cpu, None);
    }

    #[test]
    fn out_of_range_values_name_their_field() {
        let bad = |c: SchedConfig| c.check().map_err(|(field, _)| field);
        assert_eq!(bad(SchedConfig::default()), Ok(()));
        let prio = SchedConfig {
            fifo_priority: Some(100),
            ..SchedConfig::default()
        };
        assert_eq!(bad(prio), Err("fifo_priority"));
        for s in [-1e-6, f64::NAN, f64::INFINITY, 3000.0] {
            let c = SchedConfig {
                idle_exit_latency_max_s: Some(s),
                ..SchedConfig::default()
            };
            assert_eq!(bad(c), Err("idle_exit_latency_max_s"), "{s}");
        }
        let c = SchedConfig {
            idle_exit_latency_max_s: Some(0.0),
            ..SchedConfig::default()
        };
        assert_eq!(bad(c), Ok(()));
    }

    /// The request is the kernel's: in force while held, gone when dropped. Needs root (the
    /// device is mode 0600); without it the test fails under CI and is reported skipped else.
    #[test]
    fn a_cpu_latency_request_is_in_force_while_held() {
        // A value no other process is likely to hold, so that what is read back is ours.
        const US: i32 = 77;
        let before = match cpu_latency_in_force_us() {
            Ok(v) => v,
            Err(e) if std::env::var_os("CI").is_none() => {
                eprintln!("skipped: {CPU_DMA_LATENCY} not readable ({e})");
                return;
            }
            Err(e) => panic!("{CPU_DMA_LATENCY}: {e} (CI runs as root)"),
        };
        let req = CpuLatencyRequest::hold(US).expect("hold a request");
        let held = cpu_latency_in_force_us().expect("read back");
        assert!(held <= US, "{held} µs in force while {US} µs is held");
        if before > US {
            assert_eq!(held, US);
        }
        drop(req);
        assert_eq!(cpu_latency_in_force_us().expect("read"), before);
    }
}
