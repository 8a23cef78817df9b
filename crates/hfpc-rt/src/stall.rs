//! Host stalls: each service measures its own lateness behind its own schedule.
//!
//! On a non-RT Linux host (a shared VM above all) every process can stop at once for tens of
//! milliseconds (docs/safety.md; a tight `clock_gettime` loop here saw single gaps up to
//! 54 ms). A service that wakes more than one period T behind the instant its own schedule
//! gave it knows it was not running: the inputs it finds missing or old are explained by that
//! stall, not by a dead peer. A stall no longer than the ride-through bound
//! (`runtime.host_stall_ride_through_s`) is ridden through — its periods are neither misses
//! nor stale inputs, the commands in force are held — and the ordinary rules apply again from
//! the first period served on time. A longer stall is not excused at all: its periods count
//! as misses and stale inputs, so the watchdog and the stale-input stop trip as for a dead
//! peer.
//!
//! A stall is a run of consecutive observations late by more than T; its length is the
//! largest lateness in the run (the first, since the periods after it are served while
//! catching up). Every stall is counted (`host_stalls`), the longest is kept.

/// What one observation of the service's own lateness means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lateness {
    /// Served within one period of its schedule: the ordinary rules apply.
    OnTime,
    /// In a host stall no longer than the bound: ridden through (excused).
    RiddenThrough,
    /// In a host stall longer than the bound: not excused.
    BeyondBound,
}

impl Lateness {
    /// True when the period is excused (a stall within the bound).
    pub fn excused(self) -> bool {
        self == Lateness::RiddenThrough
    }
}

/// Host-stall detector of one service.
#[derive(Debug, Clone, Default)]
pub struct StallMonitor {
    /// Lateness beyond which the service counts itself stalled (ns): one period.
    threshold_ns: u64,
    /// Ride-through bound (ns); 0 = no stall is ridden through.
    bound_ns: u64,
    /// Largest lateness of the stall in progress; 0 = none in progress.
    current_ns: u64,
    /// Stalls seen (ridden through or not).
    pub host_stalls: u64,
    /// Longest stall seen (ns).
    pub longest_ns: u64,
}

impl StallMonitor {
    /// A detector for a period `period_ns` and a ride-through bound `bound_ns`.
    pub fn new(period_ns: u64, bound_ns: u64) -> Self {
        StallMonitor {
            threshold_ns: period_ns.max(1),
            bound_ns,
            ..Default::default()
        }
    }

    /// The ride-through bound (ns).
    pub fn bound_ns(&self) -> u64 {
        self.bound_ns
    }

    /// True while a stall is in progress (the last observation was late).
    pub fn in_stall(&self) -> bool {
        self.current_ns > 0
    }

    /// Observe one wakeup `lateness_ns` behind the service's own schedule.
    pub fn observe(&mut self, lateness_ns: u64) -> Lateness {
        if lateness_ns <= self.threshold_ns {
            self.current_ns = 0;
            return Lateness::OnTime;
        }
        if self.current_ns == 0 {
            self.host_stalls = self.host_stalls.saturating_add(1);
        }
        self.current_ns = self.current_ns.max(lateness_ns);
        self.longest_ns = self.longest_ns.max(lateness_ns);
        self.verdict()
    }

    /// The verdict of the stall in progress without a new observation (OnTime if none).
    pub fn verdict(&self) -> Lateness {
        if self.current_ns == 0 {
            Lateness::OnTime
        } else if self.current_ns <= self.bound_ns {
            Lateness::RiddenThrough
        } else {
            Lateness::BeyondBound
        }
    }

    /// How much of a delay (ns) a stall of `lateness_ns` excuses: all of it within the bound,
    /// none beyond it (a longer stall is a dead peer's case).
    pub fn excusable_ns(&self, lateness_ns: u64) -> u64 {
        if lateness_ns <= self.bound_ns {
            lateness_ns
        } else {
            0
        }
    }

    /// Copy the counters into a diagnostics message.
    pub fn fill(&self, d: &mut hfpc_msgs::NodeDiagnostics) {
        d.host_stalls = u32::try_from(self.host_stalls).unwrap_or(u32::MAX);
        d.longest_host_stall_us = u32::try_from(self.longest_ns / 1000).unwrap_or(u32::MAX);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 1_000_000;

    #[test]
    fn a_run_of_late_wakeups_is_one_stall_ridden_through_within_the_bound() {
        let mut s = StallMonitor::new(T, 100 * T);
        assert_eq!(s.observe(T / 2), Lateness::OnTime);
        assert_eq!(s.observe(38 * T), Lateness::RiddenThrough);
        // Catching up: each period a little less late.
        assert_eq!(s.observe(37 * T), Lateness::RiddenThrough);
        assert!(s.in_stall());
        assert_eq!(s.observe(T), Lateness::OnTime);
        assert!(!s.in_stall());
        assert_eq!((s.host_stalls, s.longest_ns), (1, 38 * T));
        assert_eq!(s.observe(5 * T), Lateness::RiddenThrough);
        assert_eq!(s.host_stalls, 2);
    }

    #[test]
    fn a_stall_beyond_the_bound_is_not_excused() {
        let mut s = StallMonitor::new(T, 50 * T);
        assert_eq!(s.observe(80 * T), Lateness::BeyondBound);
        // Still the same stall while catching up, even when less late than the bound.
        assert_eq!(s.observe(30 * T), Lateness::BeyondBound);
        assert!(!s.verdict().excused());
        assert_eq!(s.excusable_ns(80 * T), 0);
        assert_eq!(s.excusable_ns(30 * T), 30 * T);
        let mut none = StallMonitor::new(T, 0);
        assert_eq!(none.observe(2 * T), Lateness::BeyondBound);
        let mut d = hfpc_msgs::NodeDiagnostics::new(1);
        s.fill(&mut d);
        assert_eq!((d.host_stalls, d.longest_host_stall_us), (1, 80_000));
    }
}
