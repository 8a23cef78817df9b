//! Deadline monitoring: per-cycle wakeup latency, execution time, sample→command
//! latency in HDR histograms, deadline misses, consecutive misses, stale/refused inputs and
//! overruns, host stalls, exported as [`NodeDiagnostics`] and as the `timing` block of `summary.json`.
//!
//! The histograms are allocated once (1 ns … 60 s, 3 significant digits); recording never
//! allocates.

use hdrhistogram::Histogram;
use hfpc_msgs::{NodeDiagnostics, Percentiles};

/// Highest trackable value (ns): longer values saturate at it.
pub const MAX_TRACKED_NS: u64 = 60_000_000_000;

/// One latency / duration distribution.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    h: Histogram<u64>,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// Empty histogram.
    pub fn new() -> Self {
        // Bounds are constants that hdrhistogram accepts (low ≥ 1, high ≥ 2·low, sigfig ≤ 5).
        let h = Histogram::<u64>::new_with_bounds(1, MAX_TRACKED_NS, 3)
            .unwrap_or_else(|_| unreachable!("constant histogram bounds are valid"));
        LatencyHistogram { h }
    }

    /// Record one value (ns); 0 is recorded as 1 ns, values beyond 60 s saturate.
    pub fn record(&mut self, ns: u64) {
        self.h.saturating_record(ns.max(1));
    }

    /// Number of values.
    pub fn count(&self) -> u64 {
        self.h.len()
    }

    /// p50 / p99 / p99.9 / max.
    pub fn percentiles(&self) -> Percentiles {
        if self.h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            p50_ns: self.h.value_at_quantile(0.5),
            p99_ns: self.h.value_at_quantile(0.99),
            p999_ns: self.h.value_at_quantile(0.999),
            max_ns: self.h.max(),
            count: self.h.len(),
        }
    }

    /// Clear.
    pub fn reset(&mut self) {
        self.h.reset();
    }
}

/// Counters and histograms of one service.
#[derive(Debug, Clone, Default)]
pub struct DeadlineMonitor {
    /// Cycles run.
    pub cycles: u64,
    /// Nominal period (ns).
    pub period_ns: u64,
    /// Wakeup latency (actual − scheduled).
    pub wakeup_latency: LatencyHistogram,
    /// Execution time of a cycle.
    pub exec_time: LatencyHistogram,
    /// Sample → command latency.
    pub sample_to_command: LatencyHistogram,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Current run of consecutive misses.
    pub consecutive_misses: u64,
    /// Longest run of consecutive misses.
    pub max_consecutive_misses: u64,
    /// Stale inputs.
    pub stale_inputs: u64,
    /// Refused inputs.
    pub refused_inputs: u64,
    /// Last refusal code.
    pub last_refusal: u32,
    /// Overruns (woke more than one period late).
    pub overruns: u64,
    /// The service's own lateness: host stalls ([`crate::stall`]).
    pub stalls: crate::stall::StallMonitor,
}

impl DeadlineMonitor {
    /// A monitor for a nominal period (ns; 0 if event-driven without a period).
    pub fn new(period_ns: u64) -> Self {
        DeadlineMonitor {
            period_ns,
            stalls: crate::stall::StallMonitor::new(period_ns, 0),
            ..Default::default()
        }
    }

    /// The same, riding through host stalls up to `bound_ns` ([`crate::stall`]).
    pub fn with_ride_through(period_ns: u64, bound_ns: u64) -> Self {
        DeadlineMonitor {
            stalls: crate::stall::StallMonitor::new(period_ns, bound_ns),
            ..Self::new(period_ns)
        }
    }

    /// Record a wakeup with its latency; counts an overrun when it exceeds one period.
    pub fn wakeup(&mut self, latency_ns: u64) {
        self.cycles += 1;
        self.wakeup_latency.record(latency_ns);
        if self.period_ns > 0 && latency_ns > self.period_ns {
            self.overruns += 1;
        }
    }

    /// Record the execution time of a cycle.
    pub fn exec(&mut self, ns: u64) {
        self.exec_time.record(ns);
    }

    /// Record a sample → command latency.
    pub fn sample_to_command(&mut self, ns: u64) {
        self.sample_to_command.record(ns);
    }

    /// A deadline was met: ends a run of misses.
    pub fn met(&mut self) {
        self.consecutive_misses = 0;
    }

    /// A deadline was missed.
    pub fn missed(&mut self) {
        self.deadline_misses += 1;
        self.consecutive_misses += 1;
        self.max_consecutive_misses = self.max_consecutive_misses.max(self.consecutive_misses);
    }

    /// A stale input.
    pub fn stale(&mut self) {
        self.stale_inputs += 1;
    }

    /// A refused input with its reason code.
    pub fn refused(&mut self, code: u32) {
        self.refused_inputs += 1;
        self.last_refusal = code;
    }

    /// Copy counters and percentiles into a diagnostics message.
    pub fn fill(&self, d: &mut NodeDiagnostics) {
        d.cycles = self.cycles;
        d.period_ns = self.period_ns;
        d.wakeup_latency_ns = self.wakeup_latency.percentiles();
        d.exec_time_ns = self.exec_time.percentiles();
        d.sample_to_command_ns = self.sample_to_command.percentiles();
        d.deadline_misses = self.deadline_misses;
        d.consecutive_misses = self.consecutive_misses;
        d.max_consecutive_misses = self.max_consecutive_misses;
        d.stale_inputs = self.stale_inputs;
        d.refused_inputs = self.refused_inputs;
        d.overruns = self.overruns;
        d.last_refusal = self.last_refusal;
        self.stalls.fill(d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut h = LatencyHistogram::new();
        for v in 1..=1000_u64 {
            h.record(v * 1000);
        }
        let p = h.percentiles();
        assert_eq!(p.count, 1000);
        // 3 significant digits: within 0.1 %.
        assert!((p.p50_ns as f64 - 500_000.0).abs() <= 500.0, "{p:?}");
        assert!((p.p99_ns as f64 - 990_000.0).abs() <= 990.0, "{p:?}");
        assert!((p.max_ns as f64 - 1_000_000.0).abs() <= 1000.0, "{p:?}");
        assert_eq!(
            LatencyHistogram::new().percentiles(),
            Percentiles::default()
        );
    }

    #[test]
    fn misses_runs_and_overruns_are_counted() {
        let mut m = DeadlineMonitor::new(1_000_000);
        m.wakeup(10_000);
        m.wakeup(2_000_000);
        assert_eq!((m.cycles, m.overruns), (2, 1));
        m.missed();
        m.missed();
        m.met();
        m.missed();
        assert_eq!(m.deadline_misses, 3);
        assert_eq!(m.consecutive_misses, 1);
        assert_eq!(m.max_consecutive_misses, 2);
        m.refused(4);
        let mut d = NodeDiagnostics::new(1);
        m.fill(&mut d);
        assert_eq!((d.refused_inputs, d.last_refusal, d.cycles), (1, 4, 2));
        assert_eq!(d.wakeup_latency_ns.count, 2);
    }
}
