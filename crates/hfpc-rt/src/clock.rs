//! `CLOCK_MONOTONIC` time and absolute sleeps: `clock_nanosleep(TIMER_ABSTIME)` on a fixed grid
//! keeps an exact period where relative sleeps (`std::thread::sleep`) accumulate every late
//! wakeup as drift.

/// Nanoseconds per second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// `CLOCK_MONOTONIC` now (ns).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * NS_PER_S + ts.tv_nsec as u64
}

/// Sleep until the absolute `CLOCK_MONOTONIC` instant `deadline_ns` (returns at once if it has
/// passed). Interruptions by signals are resumed: the deadline is absolute, so a resumed sleep
/// does not drift.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / NS_PER_S) as libc::time_t,
        tv_nsec: (deadline_ns % NS_PER_S) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with
        // TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
    }
}

/// Convert seconds to whole nanoseconds (rounded).
pub fn s_to_ns(s: f64) -> u64 {
    (s * NS_PER_S as f64).round().max(0.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_advances_and_absolute_sleep_does_not_return_early() {
        let t0 = monotonic_ns();
        let deadline = t0 + 2_000_000;
        sleep_until_ns(deadline);
        assert!(monotonic_ns() >= deadline);
        // A past deadline returns at once (no assertion on how fast: only that it returns).
        sleep_until_ns(t0);
    }

    #[test]
    fn seconds_convert_exactly_for_the_periods_used() {
        assert_eq!(s_to_ns(1e-3), 1_000_000);
        assert_eq!(s_to_ns(1e-4), 100_000);
        assert_eq!(s_to_ns(0.1), 100_000_000);
    }
}
