//! Periodic timers on absolute `CLOCK_MONOTONIC` deadlines.
//!
//! - [`PeriodicTimer`]: `clock_nanosleep(TIMER_ABSTIME)` on the grid t0 + k·T (the plant's
//!   clock). Late wakeups are not skipped: the grid stays fixed so simulated time keeps the
//!   mapping t_sim = t − t0; a wakeup more than one period late counts as an overrun.
//! - [`TimerFd`]: a `timerfd` that can be attached to an iceoryx2 `WaitSet` (the controller's
//!   deadline timer). iceoryx2 0.10's own WaitSet intervals round up to whole milliseconds,
//!   too coarse for a deadline inside a 1 ms period; a timerfd keeps the hrtimer resolution.

use super::clock::{monotonic_ns, sleep_until_ns, NS_PER_S};
use iceoryx2::prelude::{FileDescriptor, FileDescriptorBased, SynchronousMultiplexing};

/// One wakeup of a [`PeriodicTimer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Index k of the period (0 for the first deadline t0).
    pub index: u64,
    /// Scheduled instant t0 + k·T (ns, CLOCK_MONOTONIC).
    pub scheduled_ns: u64,
    /// Actual wakeup (ns, CLOCK_MONOTONIC).
    pub woke_ns: u64,
}

impl Tick {
    /// Wakeup latency = actual − scheduled (ns).
    pub fn latency_ns(&self) -> u64 {
        self.woke_ns.saturating_sub(self.scheduled_ns)
    }
}

/// Absolute-deadline periodic timer.
#[derive(Debug, Clone)]
pub struct PeriodicTimer {
    start_ns: u64,
    period_ns: u64,
    next_index: u64,
}

impl PeriodicTimer {
    /// A grid starting at `start_ns` with period `period_ns` (> 0).
    pub fn new(start_ns: u64, period_ns: u64) -> Self {
        PeriodicTimer {
            start_ns,
            period_ns: period_ns.max(1),
            next_index: 0,
        }
    }

    /// Start `lead_ns` from now.
    pub fn starting_in(lead_ns: u64, period_ns: u64) -> Self {
        Self::new(monotonic_ns() + lead_ns, period_ns)
    }

    /// Period (ns).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// First deadline t0 (ns).
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Scheduled instant of period `k`.
    pub fn deadline_ns(&self, k: u64) -> u64 {
        self.start_ns + k * self.period_ns
    }

    /// Sleep until the next deadline and return the tick.
    pub fn wait(&mut self) -> Tick {
        let scheduled_ns = self.deadline_ns(self.next_index);
        sleep_until_ns(scheduled_ns);
        let tick = Tick {
            index: self.next_index,
            scheduled_ns,
            woke_ns: monotonic_ns(),
        };
        self.next_index += 1;
        tick
    }
}

/// A `CLOCK_MONOTONIC` timerfd, one-shot with absolute expiry, attachable to a WaitSet.
#[derive(Debug)]
pub struct TimerFd {
    fd: FileDescriptor,
    raw: i32,
}

/// Error creating or arming a timerfd.
#[derive(Debug, thiserror::Error)]
#[error("timerfd {op} failed: {source}")]
pub struct TimerFdError {
    op: &'static str,
    source: std::io::Error,
}

impl TimerFd {
    /// Create a disarmed, non-blocking timerfd.
    pub fn new() -> Result<Self, TimerFdError> {
        // SAFETY: plain syscall; the result is checked.
        let raw = unsafe {
            libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            )
        };
        if raw < 0 {
            return Err(TimerFdError {
                op: "create",
                source: std::io::Error::last_os_error(),
            });
        }
        let fd = FileDescriptor::new(raw).ok_or_else(|| TimerFdError {
            op: "wrap",
            source: std::io::Error::other("invalid file descriptor"),
        })?;
        Ok(TimerFd { fd, raw })
    }

    /// Arm to expire once at the absolute instant `at_ns` (CLOCK_MONOTONIC).
    pub fn arm_at(&self, at_ns: u64) -> Result<(), TimerFdError> {
        let spec = libc::itimerspec {
            it_interval: libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            },
            it_value: libc::timespec {
                tv_sec: (at_ns / NS_PER_S) as libc::time_t,
                tv_nsec: (at_ns % NS_PER_S).max(1) as libc::c_long,
            },
        };
        // SAFETY: valid fd owned by self, valid itimerspec, old value not requested.
        let r = unsafe {
            libc::timerfd_settime(
                self.raw(),
                libc::TFD_TIMER_ABSTIME,
                &spec,
                core::ptr::null_mut(),
            )
        };
        if r < 0 {
            return Err(TimerFdError {
                op: "settime",
                source: std::io::Error::last_os_error(),
            });
        }
        Ok(())
    }

    /// Disarm.
    pub fn disarm(&self) -> Result<(), TimerFdError> {
        let zero = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        let spec = libc::itimerspec {
            it_interval: zero,
            it_value: zero,
        };
        // SAFETY: as in `arm_at`.
        let r = unsafe { libc::timerfd_settime(self.raw(), 0, &spec, core::ptr::null_mut()) };
        if r < 0 {
            return Err(TimerFdError {
                op: "settime",
                source: std::io::Error::last_os_error(),
            });
        }
        Ok(())
    }

    /// Consume the expirations (so the WaitSet does not wake again); returns their number.
    pub fn drain(&self) -> u64 {
        let mut count: u64 = 0;
        // SAFETY: reads 8 bytes into a u64 from our own non-blocking fd.
        let r = unsafe {
            libc::read(
                self.raw(),
                (&mut count as *mut u64).cast::<libc::c_void>(),
                core::mem::size_of::<u64>(),
            )
        };
        if r == core::mem::size_of::<u64>() as isize {
            count
        } else {
            0
        }
    }

    fn raw(&self) -> i32 {
        // Only passed to syscalls while `self.fd` (the owner) lives.
        self.raw
    }
}

impl FileDescriptorBased for TimerFd {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.fd
    }
}

impl SynchronousMultiplexing for TimerFd {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_timer_keeps_an_absolute_grid() {
        let mut t = PeriodicTimer::starting_in(1_000_000, 500_000);
        let a = t.wait();
        let b = t.wait();
        let c = t.wait();
        assert_eq!((a.index, b.index, c.index), (0, 1, 2));
        assert_eq!(b.scheduled_ns - a.scheduled_ns, 500_000);
        assert_eq!(c.scheduled_ns - a.scheduled_ns, 1_000_000);
        for k in [a, b, c] {
            assert!(k.woke_ns >= k.scheduled_ns);
        }
    }

    #[test]
    fn timerfd_expires_and_drains() {
        let t = TimerFd::new().unwrap();
        assert_eq!(t.drain(), 0);
        t.arm_at(monotonic_ns() + 1_000_000).unwrap();
        sleep_until_ns(monotonic_ns() + 3_000_000);
        assert_eq!(t.drain(), 1);
        assert_eq!(t.drain(), 0);
        t.arm_at(monotonic_ns() + 50_000_000).unwrap();
        t.disarm().unwrap();
        sleep_until_ns(monotonic_ns() + 1_000_000);
        assert_eq!(t.drain(), 0);
    }
}
