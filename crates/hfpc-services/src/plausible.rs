//! What a message must also be, beyond its field checks (`hfpc_msgs::validate`), before the
//! controller uses a parameter estimate or the estimator integrates adaptation signals: a value
//! the sender can have produced, and an instant and a sequence number it can have sent.
//!
//! - A parameter estimate outside the projection set |π̂_j − c_j| ≤ r_j + ε_j (spec §7.5, paper
//!   eqs. 45–46, the discrete clamp of `hfpc_control::projection`: c = π̂(0), r + ε = (radius +
//!   epsilon fraction)·|π̂_j(0)|) is not an estimate the estimator publishes: the law keeps π̂
//!   there for every gain and signal. A negative mass or a tenfold inertia would reach the
//!   control law (eq. 31) as a model the arm does not have.
//! - An estimate answering adaptation signals the controller has not sent, one older than the
//!   estimate held (from the same estimator instance: its sequence number is higher), or one
//!   stamped in the future (real time, this host's `CLOCK_MONOTONIC`) is not an answer of now.
//! - Adaptation signals carrying a period other than the configured `controller.period_s` would
//!   integrate the gradient law (eq. 43) over a step the controller did not take; signals
//!   stamped in the future, or answering a sample further ahead of the last one than the periods
//!   elapsed allow (the rule of the controller's samples), are not signals of now — a sequence
//!   number far ahead would be followed and every later genuine signal refused as old.

use hfpc_bus::{AdaptationSignals, ParameterEstimate, Refusal, MAX_BASE_PARAMS};

/// Sequence numbers a sender may be ahead of the last one beyond one per period elapsed (the
/// same for samples, estimates and signals: a peer numbers at most one message per period).
pub const SEQ_SLACK: u64 = 10;

/// Relative tolerance of the projection bound: the estimator's clamp puts π̂_j at c_j ± b_j,
/// a value rounded to the nearest double.
const PROJECTION_TOLERANCE: f64 = 1e-9;

/// Why a message that passed its field checks is not used.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Implausible {
    /// A field check failed (counted as a refused input with its code).
    #[error(transparent)]
    Field(#[from] Refusal),
    /// π̂_j is outside the projection set (counted as a refused input, `out_of_range`).
    #[error("`pi_hat[{index}]` = {value} is outside the projection set {center} ± {bound}")]
    OutsideProjection {
        /// Parameter index.
        index: usize,
        /// Received value.
        value: f64,
        /// c_j = π̂_j(0).
        center: f64,
        /// r_j + ε_j.
        bound: f64,
    },
    /// The signals' period differs from the configured one (a refused input, `out_of_range`).
    #[error("`period_s` = {got} s, the configured controller.period_s is {expected} s")]
    Period {
        /// Received period.
        got: f64,
        /// `controller.period_s`.
        expected: f64,
    },
    /// Not a message of now (counted as a stale input).
    #[error("{0}")]
    Stale(&'static str),
}

impl Implausible {
    /// The refusal code for `refused_inputs` / `last_refusal`; `None` for a stale input.
    pub fn refusal_code(&self) -> Option<u32> {
        match self {
            Implausible::Field(r) => Some(r.code()),
            Implausible::OutsideProjection { .. } | Implausible::Period { .. } => Some(4),
            Implausible::Stale(_) => None,
        }
    }
}

/// The projection set of the estimator (spec §7.5): centre π̂(0) and bound (r + ε)·|π̂(0)|.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectionSet {
    center: [f64; MAX_BASE_PARAMS],
    bound: [f64; MAX_BASE_PARAMS],
    p: usize,
}

impl ProjectionSet {
    /// The set of `prior` (π̂(0), at most [`MAX_BASE_PARAMS`] entries) with
    /// `adaptation.projection_radius_fraction` and `projection_epsilon_fraction`.
    pub fn new(prior: &[f64], radius_fraction: f64, epsilon_fraction: f64) -> ProjectionSet {
        let p = prior.len().min(MAX_BASE_PARAMS);
        let mut set = ProjectionSet {
            center: [0.0; MAX_BASE_PARAMS],
            bound: [0.0; MAX_BASE_PARAMS],
            p,
        };
        for (j, &c) in prior.iter().take(p).enumerate() {
            let b = (radius_fraction + epsilon_fraction) * c.abs();
            set.center[j] = c;
            set.bound[j] = b + PROJECTION_TOLERANCE * (b + c.abs());
        }
        set
    }

    /// The first π̂_j outside the set (NaN included), if any.
    pub fn outside(&self, pi_hat: &[f64]) -> Option<Implausible> {
        for (j, &value) in pi_hat.iter().take(self.p).enumerate() {
            let (center, bound) = (self.center[j], self.bound[j]);
            let distance = (value - center).abs();
            if distance.is_nan() || distance > bound {
                return Some(Implausible::OutsideProjection {
                    index: j,
                    value,
                    center,
                    bound,
                });
            }
        }
        None
    }
}

/// Whether the controller may use estimate `e` (already field-checked): inside the projection
/// set, answering signals it sent (`last_signals_seq`, the sample seq of its last signals), not
/// older than `held` (the estimate in use, if any) unless from a new estimator instance (a lower
/// sequence number: it starts again at π̂(0)), and not stamped more than a period ahead of
/// `stamp_now_ns`, this host's clock when the stamps are on it (`None` in simulated time).
pub fn estimate(
    e: &ParameterEstimate,
    set: &ProjectionSet,
    held: Option<&ParameterEstimate>,
    last_signals_seq: u64,
    stamp_now_ns: Option<u64>,
    period_ns: u64,
) -> Result<(), Implausible> {
    if let Some(why) = set.outside(&e.pi_hat) {
        return Err(why);
    }
    if let Some(now_ns) = stamp_now_ns {
        if in_future(e.header.stamp_ns, e.header.sent_ns, now_ns, period_ns) {
            return Err(Implausible::Stale("the estimate is stamped in the future"));
        }
    }
    if e.answers_seq > last_signals_seq {
        return Err(Implausible::Stale(
            "the estimate answers adaptation signals not sent yet",
        ));
    }
    if let Some(h) = held {
        if e.header.seq > h.header.seq && e.answers_seq < h.answers_seq {
            return Err(Implausible::Stale(
                "the estimate answers older signals than the estimate held",
            ));
        }
    }
    Ok(())
}

/// Whether a message answering sample `seq`, stamped `stamp_ns` (the sample's grid instant),
/// comes from a plant whose numbering began after `last_stamp_ns` (the stamp of the last
/// message followed): a restarted plant numbers its samples from 1 again on a new grid, so its
/// sample 1 was due at t_1 = stamp − (seq − 1)·T. Whichever of its samples is the first one
/// answered, t_1 is after the last instant of the old plant; a sequence number that merely goes
/// backwards on the old grid (a rogue peer, a reordering) puts t_1 before it.
pub fn renumbered(seq: u64, stamp_ns: u64, last_stamp_ns: u64, period_ns: u64) -> bool {
    seq >= 1
        && stamp_ns
            .checked_sub((seq - 1).saturating_mul(period_ns))
            .is_some_and(|t1| t1 > last_stamp_ns)
}

/// The last signals the estimator integrated: the sample seq they answered, when they were
/// received (this host's clock) and their stamp (the plant's grid).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LastSignals {
    /// `answers_seq` (0: none yet, or the samples restarted).
    pub answered: u64,
    /// Receive instant, ns.
    pub received_ns: u64,
    /// `header.stamp_ns`.
    pub stamp_ns: u64,
}

/// Whether the estimator may integrate signals `s` (already field-checked) that answer a sample
/// after `last.answered`: their period is `period_s` (the configured one, relative 10⁻⁹), and in
/// real time they are not stamped more than a period ahead of `now_ns`; and their sample is not
/// further ahead than twice the periods elapsed since `last` plus [`SEQ_SLACK`] (elapsed here
/// or along the plant's stamps, whichever is longer: a stall of either side skips periods).
pub fn signals(
    s: &AdaptationSignals,
    last: &LastSignals,
    period_s: f64,
    now_ns: u64,
    lockstep: bool,
) -> Result<(), Implausible> {
    let mismatch = (s.period_s - period_s).abs();
    if mismatch.is_nan() || mismatch > 1e-9 * period_s {
        return Err(Implausible::Period {
            got: s.period_s,
            expected: period_s,
        });
    }
    let period_ns = hfpc_rt::s_to_ns(period_s).max(1);
    if !lockstep && in_future(s.header.stamp_ns, s.header.sent_ns, now_ns, period_ns) {
        return Err(Implausible::Stale("the signals are stamped in the future"));
    }
    if last.answered > 0 {
        let grid_ns = if lockstep {
            0
        } else {
            s.header.stamp_ns.saturating_sub(last.stamp_ns)
        };
        let elapsed_ns = now_ns.saturating_sub(last.received_ns).max(grid_ns);
        if seq_too_far_ahead(s.answers_seq, last.answered, elapsed_ns, period_ns) {
            return Err(Implausible::Stale(
                "the signals answer a sample further ahead than the periods elapsed",
            ));
        }
    }
    Ok(())
}

/// Whether `seq` is further ahead of `last_seq` than twice the periods in `elapsed_ns` plus
/// [`SEQ_SLACK`]: a peer resumed after a stall numbers the periods it skipped, nothing numbers
/// more (the rule for samples, estimates and signals alike).
pub fn seq_too_far_ahead(seq: u64, last_seq: u64, elapsed_ns: u64, period_ns: u64) -> bool {
    let bound = (elapsed_ns / period_ns.max(1))
        .saturating_mul(2)
        .saturating_add(SEQ_SLACK);
    seq.saturating_sub(last_seq) > bound
}

/// A stamp or send instant more than a period after `now_ns` (same clock).
fn in_future(stamp_ns: u64, sent_ns: u64, now_ns: u64, period_ns: u64) -> bool {
    let horizon = now_ns.saturating_add(period_ns);
    stamp_ns > horizon || sent_ns > horizon
}

#[cfg(test)]
mod tests {
    use super::*;

    const T_S: f64 = 0.005;
    const T: u64 = 5_000_000;
    const PRIOR: [f64; 5] = [11.6, 3.08, 0.59, 0.72, 0.46];

    fn set() -> ProjectionSet {
        ProjectionSet::new(&PRIOR, 0.6, 0.1)
    }

    fn est(seq: u64, answers: u64, now: u64) -> ParameterEstimate {
        let mut e = ParameterEstimate::zeroed();
        e.header.seq = seq;
        e.header.stamp_ns = now - T;
        e.header.sent_ns = now;
        e.answers_seq = answers;
        e.n_params = 5;
        e.pi_hat[..5].copy_from_slice(&PRIOR);
        e
    }

    #[test]
    fn an_estimate_outside_the_projection_set_is_refused() {
        let now = 1_000 * T;
        let held = est(5, 9, now);
        assert_eq!(estimate(&held, &set(), None, 10, Some(now), T), Ok(()));
        // On the bound (where the estimator's clamp puts it): used.
        let mut e = est(6, 10, now);
        e.pi_hat[1] = PRIOR[1] * (1.0 + 0.7);
        e.pi_hat[2] = PRIOR[2] * (1.0 - 0.7);
        assert_eq!(estimate(&e, &set(), Some(&held), 10, Some(now), T), Ok(()));
        for bad in [-PRIOR[1], PRIOR[1] * 1.71, 1e11, f64::NAN] {
            let mut e = est(6, 10, now);
            e.pi_hat[1] = bad;
            let r = estimate(&e, &set(), Some(&held), 10, Some(now), T);
            assert!(
                matches!(r, Err(Implausible::OutsideProjection { index: 1, .. })),
                "{bad}: {r:?}"
            );
            assert_eq!(r.unwrap_err().refusal_code(), Some(4));
        }
    }

    #[test]
    fn an_estimate_not_of_now_is_stale() {
        let now = 1_000 * T;
        let held = est(5, 9, now);
        let stale = |e: &ParameterEstimate, lockstep: bool| {
            matches!(
                estimate(e, &set(), Some(&held), 10, (!lockstep).then_some(now), T),
                Err(Implausible::Stale(_))
            )
        };
        // Answers signals not sent yet (from the future, far ahead).
        for answers in [11, 1 << 40, u64::MAX] {
            assert!(stale(&est(6, answers, now), false), "{answers}");
            assert!(stale(&est(6, answers, now), true), "{answers}");
        }
        // Older than the estimate held, from the same instance.
        assert!(stale(&est(6, 3, now), false));
        // A new estimator instance (lower seq) starts from π̂(0), answering 0: used.
        assert_eq!(
            estimate(&est(1, 0, now), &set(), Some(&held), 10, Some(now), T),
            Ok(())
        );
        // Stamped or sent in the future, near overflow (real time only).
        let mut e = est(6, 10, now);
        e.header.stamp_ns = now + 10_000_000_000;
        assert!(stale(&e, false));
        assert!(!stale(&e, true));
        let mut e = est(6, 10, now);
        e.header.sent_ns = u64::MAX;
        assert!(stale(&e, false));
    }

    fn sig(answers: u64, stamp_ns: u64) -> AdaptationSignals {
        let mut s = AdaptationSignals::zeroed();
        s.header.seq = answers;
        s.header.stamp_ns = stamp_ns;
        s.header.sent_ns = stamp_ns;
        s.answers_seq = answers;
        s.n_params = 5;
        s.period_s = T_S;
        s
    }

    #[test]
    fn signals_of_another_period_or_not_of_now_are_refused() {
        let now = 1_000 * T;
        let last = LastSignals {
            answered: 100,
            received_ns: now - T,
            stamp_ns: now - T,
        };
        assert_eq!(signals(&sig(101, now), &last, T_S, now, false), Ok(()));
        // A stall of 40 periods on either side: plausible.
        let stalled = LastSignals {
            received_ns: now - 40 * T,
            ..last
        };
        assert_eq!(signals(&sig(140, now), &stalled, T_S, now, false), Ok(()));
        let grid = LastSignals {
            stamp_ns: now - 80 * T,
            ..last
        };
        assert_eq!(signals(&sig(180, now), &grid, T_S, now, false), Ok(()));
        // Far ahead, in both modes; the first signals set the numbering.
        for lockstep in [false, true] {
            for answers in [100 + (1 << 40), u64::MAX] {
                let r = signals(&sig(answers, now), &last, T_S, now, lockstep);
                assert!(matches!(r, Err(Implausible::Stale(_))), "{answers}: {r:?}");
            }
        }
        // A restarted plant, whichever of its samples is answered first; not a seq going
        // backwards on the old grid.
        let t = 1_000_000;
        assert!(renumbered(1, 50 * t, 40 * t, t));
        assert!(renumbered(4, 53 * t, 40 * t, t));
        assert!(!renumbered(4, 43 * t, 40 * t, t));
        assert!(!renumbered(95, 140 * t, 100 * t, t));
        assert!(!renumbered(0, 50 * t, 40 * t, t));
        assert!(!renumbered(u64::MAX, 50 * t, 40 * t, t));
        let first = LastSignals::default();
        assert_eq!(signals(&sig(1 << 40, now), &first, T_S, now, false), Ok(()));
        // Stamped in the future (real time).
        let r = signals(&sig(101, now + 10_000_000_000), &last, T_S, now, false);
        assert!(matches!(r, Err(Implausible::Stale(_))), "{r:?}");
        // Another period: refused, counted as out of range.
        for p in [0.001, 0.99, -T_S, f64::NAN, f64::INFINITY] {
            let mut s = sig(101, now);
            s.period_s = p;
            let r = signals(&s, &last, T_S, now, false);
            assert!(matches!(r, Err(Implausible::Period { .. })), "{p}: {r:?}");
            assert_eq!(r.unwrap_err().refusal_code(), Some(4));
        }
    }
}
