//! The controller's checks of its inputs and of its own limits (docs/safety.md), and the
//! hand-off helpers of the loop.

use super::{Context, ServiceError};
use crate::plausible::seq_too_far_ahead;
use hfpc_bus::*;
use hfpc_rt::monotonic_ns;

/// Why sample `j` cannot come from the plant whose last sample `last` = (seq, receive instant,
/// its stamp) was (`woke` = now, `stamp_now` = now on the stamps' clock when this process can
/// read it: real time): an instant more than a period in the future; a sequence number
/// further ahead than twice the periods elapsed plus [`crate::plausible::SEQ_SLACK`] — elapsed on this side or
/// on the plant's grid (its stamps, checked not to be in the future), whichever is longer: a
/// plant resumed after a host stall numbers the periods it skipped, a controller resumed
/// before it read an old sample last. `None` for a plausible sample.
pub(super) fn implausible(
    j: &JointState,
    (last_seq, last_sample_ns, last_stamp_ns): (u64, u64, u64),
    woke: u64,
    stamp_now: Option<u64>,
    period_ns: u64,
) -> Option<&'static str> {
    let grid_ns = match stamp_now {
        Some(now) if j.header.stamp_ns > now.saturating_add(period_ns) => {
            return Some("its time stamp is in the future");
        }
        Some(_) => j.header.stamp_ns.saturating_sub(last_stamp_ns),
        None => 0,
    };
    let elapsed_ns = woke.saturating_sub(last_sample_ns).max(grid_ns);
    if last_seq > 0 && seq_too_far_ahead(j.header.seq, last_seq, elapsed_ns, period_ns) {
        return Some("its sequence number is further ahead than the periods elapsed");
    }
    None
}

/// p50 and p99 in µs, for the log.
pub(super) fn us(p: hfpc_bus::Percentiles) -> (f64, f64) {
    (p.p50_ns as f64 * 1e-3, p.p99_ns as f64 * 1e-3)
}

/// Answer sample `j` with a stopped command (0 V, `enable = 0`).
pub(super) fn send_stop(
    cmd_pub: &Pub<MotorCommand>,
    notifier: &Notifier,
    j: &JointState,
    cmd_seq: u64,
    n: usize,
) -> Result<(), ServiceError> {
    let mut c = MotorCommand::zeroed();
    c.header = Header {
        seq: cmd_seq,
        stamp_ns: j.header.stamp_ns,
        sim_time_s: j.header.sim_time_s,
        sent_ns: monotonic_ns(),
    };
    c.answers_seq = j.header.seq;
    c.n_joints = n as u32;
    publish(cmd_pub, c)?;
    notify(notifier)?;
    Ok(())
}

/// The controller's safe-stop limits after a cycle (docs/safety.md): contact lost longer than
/// `safety.max_contact_loss_s` (in sample time), in-plane tracking error beyond
/// `safety.max_tracking_error_m`. A tripped limit latches its fault (the caller sends 0 V).
pub(super) fn check_limits(
    cx: &mut Context,
    limits: &hfpc_config::SafetyConfig,
    js: &JointState,
    fs: &ForceSensor,
    tracking_error_m: f64,
    contact_lost_since: &mut Option<f64>,
) {
    let t = js.header.sim_time_s;
    let in_contact = fs.in_contact == 1 && fs.normal_force_n > 0.0;
    if in_contact {
        *contact_lost_since = None;
    } else {
        let since = *contact_lost_since.get_or_insert(t);
        if t - since > limits.max_contact_loss_s {
            cx.diag.latch(
                FAULT_CONTACT_LOSS,
                format_args!(
                    "contact lost since t = {since:.4} s (> safety.max_contact_loss_s = {} s)",
                    limits.max_contact_loss_s
                ),
            );
        }
    }
    if tracking_error_m > limits.max_tracking_error_m {
        cx.diag.latch(
            FAULT_TRACKING_ERROR,
            format_args!(
                "tracking error {:.3} mm at t = {t:.4} s (> safety.max_tracking_error_m = {} m)",
                tracking_error_m * 1e3,
                limits.max_tracking_error_m
            ),
        );
    }
}

/// The newest joint state `j` with the force sample of the same `seq`. When a newer sample
/// overtakes the pair being read (force k+1 is published before joints k+1), the newest joint
/// state is read again, so the controller always answers the newest sample (the skipped ones
/// are counted by the caller as stale inputs). Returns the sample and whether the pair matched.
pub(super) fn newest_pair(
    js_sub: &Sub<JointState>,
    fs_sub: &Sub<ForceSensor>,
    mut j: JointState,
    latest_js: &mut Option<JointState>,
    latest_fs: &mut Option<ForceSensor>,
) -> Result<(JointState, bool), BusError> {
    for _ in 0..100 {
        take_latest(fs_sub, latest_fs)?;
        match latest_fs.map(|f| f.header.seq) {
            Some(s) if s == j.header.seq => return Ok((j, true)),
            Some(s) if s > j.header.seq => {
                // The joints of the newer sample follow the force at once.
                take_latest(js_sub, latest_js)?;
                if let Some(newer) = *latest_js {
                    j = newer;
                }
                std::thread::yield_now();
            }
            _ => std::thread::yield_now(),
        }
    }
    Ok((j, false))
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 5_000_000;

    fn sample(seq: u64, stamp_ns: u64) -> JointState {
        let mut j = JointState::zeroed();
        j.header.seq = seq;
        j.header.stamp_ns = stamp_ns;
        j
    }

    #[test]
    fn a_sample_far_ahead_or_from_the_future_is_implausible() {
        let now = 1_000 * T;
        let last = (10, now - T, now - T);
        // The next sample, one a period later, and a catch-up after a 20-period stall.
        assert_eq!(implausible(&sample(11, now), last, now, Some(now), T), None);
        let stalled = (10, now - 20 * T, now - 20 * T);
        assert_eq!(
            implausible(&sample(40, now), stalled, now, Some(now), T),
            None
        );
        // The controller resumed first and read the old sample just now; the plant resumes
        // 80 periods on along its grid: plausible by its stamps.
        let read_late = (10, now, now - 80 * T);
        assert_eq!(
            implausible(&sample(90, now), read_late, now, Some(now), T),
            None
        );
        // A plant restarted (seq 1) is not refused here (the caller follows it).
        assert_eq!(
            implausible(&sample(1, now), (0, now, 0), now, Some(now), T),
            None
        );
        // Far ahead of the periods elapsed: refused, in both modes.
        for stamp_now in [Some(now), None] {
            for seq in [10 + (1 << 40), u64::MAX] {
                assert!(implausible(&sample(seq, now), last, now, stamp_now, T).is_some());
            }
        }
        // Stamped in the future (real time): 10 s ahead, near u64 overflow.
        let future = sample(11, now + 10 * 1_000_000_000);
        assert!(implausible(&future, last, now, Some(now), T).is_some());
        assert!(implausible(&sample(11, u64::MAX), last, now, Some(now), T).is_some());
        // Lockstep stamps are simulated time, not this host's clock.
        assert_eq!(implausible(&sample(11, u64::MAX), last, now, None, T), None);
    }
}
