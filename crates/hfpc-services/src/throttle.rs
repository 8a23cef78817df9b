//! At most one log line per interval for what a peer can repeat every cycle.
//!
//! A refused message is counted in the diagnostics every time (`refused_inputs`,
//! `stale_inputs`: what `hfpc stats` shows); the log only has to say that it happens and why.
//! Written on every refusal, a rogue peer's burst of 10⁵ messages wrote a 69 MB log and
//! formatted a line inside each cycle. With a throttle the line is written at most once per
//! interval and says how many were left out since the previous one; between lines the cost
//! is a comparison.

/// One log line per `interval` at most; the lines left out are counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Throttle {
    interval_ns: u64,
    /// Earliest instant of the next line (0: the first one is due at once).
    next_ns: u64,
    suppressed: u64,
}

/// The interval of the services' refusal logs: one line per second and kind.
pub const REFUSAL_LOG_INTERVAL_NS: u64 = 1_000_000_000;

impl Throttle {
    /// A throttle allowing one line per `interval_ns`.
    pub const fn new(interval_ns: u64) -> Throttle {
        Throttle {
            interval_ns,
            next_ns: 0,
            suppressed: 0,
        }
    }

    /// The throttle of a refusal log ([`REFUSAL_LOG_INTERVAL_NS`]).
    pub const fn refusals() -> Throttle {
        Throttle::new(REFUSAL_LOG_INTERVAL_NS)
    }

    /// At `now_ns`: `Some(n)` when a line may be written, `n` = the lines left out since the
    /// previous one; `None` when this one is only counted.
    pub fn allow(&mut self, now_ns: u64) -> Option<u64> {
        if now_ns < self.next_ns {
            self.suppressed = self.suppressed.saturating_add(1);
            return None;
        }
        self.next_ns = now_ns.saturating_add(self.interval_ns);
        Some(core::mem::take(&mut self.suppressed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_per_interval_and_the_rest_counted() {
        let mut t = Throttle::new(1_000);
        assert_eq!(t.allow(5), Some(0));
        for now in 6..1_005 {
            assert_eq!(t.allow(now), None, "{now}");
        }
        // 999 left out between the first line and the next.
        assert_eq!(t.allow(1_005), Some(999));
        assert_eq!(t.allow(1_006), None);
        // A quiet spell: the next line comes at once and reports the one left out.
        assert_eq!(t.allow(1_000_000), Some(1));
        // No overflow at the end of the clock.
        assert_eq!(t.allow(u64::MAX), Some(0));
    }
}
