//! `hfpc-estimator`: one parameter update per adaptation-signals message (docs/bus.md).
//!
//! Publishes π̂(0) at start (answers_seq 0, history 1 so a late controller gets it), then for
//! every signals message of period k publishes π̂_{k+1} (answers_seq = the sample's seq) and
//! notifies. Signals arrive through a queue of depth 8, so a short stall loses none.
//!
//! When it runs: in simulated time on the signals' event (the controller waits for the
//! answer); in real time on its own absolute timer at t_k + `runtime.estimator_offset_s` on
//! the plant's grid (read off the signals' stamps), after the latch t_k + d by which the
//! controller's signals of period k are out, so the controller notifies nobody on its path
//! (the estimator opens no listener). A host stall (the estimator woke more than T behind its
//! own instant) within `runtime.host_stall_ride_through_s` is counted, its late estimates are
//! not misses.

use super::{core_err, Context, Mode, ServiceArgs, ServiceError};
use crate::plausible::{self, LastSignals};
use crate::throttle::Throttle;
use core::time::Duration;
use hfpc_bus::safety::{SafetyEvents, SafetyRequest};
use hfpc_bus::*;
use hfpc_rt::{monotonic_ns, signals, sleep_until_ns, DeadlineMonitor};

const POLL: Duration = Duration::from_millis(50);

/// The `hfpc-estimator` process.
pub fn main() -> std::process::ExitCode {
    crate::service_main(Role::Estimator, run)
}

/// Run the estimator service; returns the exit code.
pub fn run(args: ServiceArgs) -> Result<u8, ServiceError> {
    let cfg = Context::load(&args)?;
    let mut core = crate::wiring::estimator_core(&cfg).map_err(core_err(Role::Estimator))?;
    let mut cx = Context::new(Role::Estimator, args, cfg)?;
    // Scheduling first: mlockall touches every mapped page, not inside the run.
    cx.apply_sched();
    let limits = cx.cfg.bus_limits();
    let p = core.n_params();
    if p > MAX_BASE_PARAMS || p as u32 != limits.n_params {
        return Err(ServiceError::Setup(format!(
            "estimator has {p} parameters, the bus carries {MAX_BASE_PARAMS}, the config {}",
            limits.n_params
        )));
    }
    let sig_service = open_queue::<AdaptationSignals>(
        &cx.node,
        &cx.names.adaptation_signals(),
        SIGNALS_QUEUE_DEPTH,
    )?;
    let sig_event = open_event(&cx.node, &cx.names.adaptation_signals())?;
    let sig_sub = create_subscriber_with_buffer(&sig_service, SIGNALS_QUEUE_DEPTH)?;
    let lockstep = cx.args.mode == Mode::Lockstep;
    let mut waker = if lockstep {
        Waker::Event(Box::new(create_listener(&sig_event)?))
    } else {
        Waker::Timer(OwnTimer::new(
            cx.period_ns,
            hfpc_rt::s_to_ns(cx.cfg.estimator_offset_s()),
        ))
    };
    let est_service = open_latest::<ParameterEstimate>(&cx.node, &cx.names.parameter_estimate())?;
    let est_event = open_event(&cx.node, &cx.names.parameter_estimate())?;
    // The next estimate's sample is loaned ahead, after each estimate is out
    // ([`AheadPublisher`]).
    let mut est_pub = AheadPublisher::new(
        create_publisher(&est_service, Role::Estimator)?,
        ParameterEstimate::zeroed(),
    )?;
    let est_notifier = create_notifier(&est_event)?;
    let safety = SafetyEvents::open(&cx.node, &cx.names)?;

    // Where the estimate answering sample k is first used, after t_k.
    let used_from_ns = cx.period_ns + hfpc_rt::s_to_ns(cx.cfg.runtime.controller_offset_s.max(0.0));
    let mut mon = DeadlineMonitor::with_ride_through(
        cx.period_ns,
        hfpc_rt::s_to_ns(cx.cfg.runtime.host_stall_ride_through_s),
    );
    let mut est = ParameterEstimate::zeroed();
    est.n_params = p as u32;
    est.flags = ESTIMATE_VALID;
    core.initial_estimate(&mut est.pi_hat[..p]);
    let mut seq = 1_u64;
    let now = monotonic_ns();
    est.header = Header {
        seq,
        stamp_ns: if lockstep { 0 } else { now },
        sim_time_s: 0.0,
        sent_ns: now,
    };
    est_pub.publish(&est)?;
    notify(&est_notifier)?;
    est_pub.reloan()?;
    tracing::info!(params = p, mode = cx.args.mode.name(), "estimator ready");
    cx.diag.set_state(ServiceState::Ready, &mon, 0.0)?;

    let mut last_answered = 0_u64;
    // The last signals integrated (their sample, receive instant, stamp): a sample further
    // ahead than the periods elapsed is not followed (crate::plausible).
    let mut last = LastSignals::default();
    // Refusals are counted each time, logged at most once per second and kind.
    let mut logs = RefusalLogs::default();
    let period_s = cx.cfg.controller.period_s;
    let mut sim_s = 0.0;
    let mut out = [0.0; MAX_BASE_PARAMS];
    while !signals::termination_requested() {
        // Real time: the lateness of this wakeup behind the instant the timer set.
        let timer_late_ns = match &mut waker {
            Waker::Event(listener) => {
                wait_event(listener, POLL)?;
                None
            }
            Waker::Timer(timer) => Some(timer.wait()),
        };
        match safety.poll()? {
            Some(SafetyRequest::Estop) => {
                cx.diag.latch(FAULT_ESTOP, "e-stop: adaptation held");
            }
            Some(SafetyRequest::Enable) => {
                cx.diag.enable();
            }
            None => {}
        }
        // A controller that connected late gets the current estimate (history).
        update_connections(est_pub.publisher())?;
        while let Some(s) = take_next(&sig_sub)? {
            let woke = monotonic_ns();
            if let Err(r) = s.validate(&limits) {
                mon.refused(r.code());
                if let Some(left_out) = logs.refused.allow(woke) {
                    tracing::warn!(reason = %r, left_out, "refused adaptation signals");
                }
                continue;
            }
            if s.answers_seq <= last_answered {
                // A restarted plant numbers its samples from 1 again: follow it, from whichever
                // of its samples the controller answered first (real time: its grid began
                // after the last signals; simulated time has no grid, sample 1 is the sign).
                let restarted = if lockstep {
                    s.answers_seq == 1 && last_answered > 1
                } else {
                    plausible::renumbered(
                        s.answers_seq,
                        s.header.stamp_ns,
                        last.stamp_ns,
                        cx.period_ns,
                    )
                };
                if restarted {
                    if let Some(left_out) = logs.restarted.allow(woke) {
                        tracing::warn!(
                            left_out,
                            "samples numbered anew (a new plant): following them"
                        );
                    }
                    last_answered = 0;
                } else {
                    mon.stale();
                    if let Some(left_out) = logs.stale.allow(woke) {
                        tracing::warn!(
                            seq = s.answers_seq,
                            last_answered,
                            left_out,
                            "refused adaptation signals: not after the last sample answered"
                        );
                    }
                    continue;
                }
            }
            last.answered = last_answered;
            if let Err(r) = plausible::signals(&s, &last, period_s, woke, lockstep) {
                // π̂ held, nothing published for these signals.
                match r.refusal_code() {
                    Some(code) => mon.refused(code),
                    None => mon.stale(),
                }
                if let Some(left_out) = logs.implausible.allow(woke) {
                    tracing::warn!(seq = s.answers_seq, reason = %r, left_out, "refused adaptation signals");
                }
                continue;
            }
            if last_answered > 0 && s.answers_seq > last_answered.saturating_add(1) {
                // Lost periods: the estimate integrates only what it receives.
                mon.stale_inputs = mon
                    .stale_inputs
                    .saturating_add(s.answers_seq - last_answered - 1);
            }
            // Its own lateness: behind its timer's instant (real time), behind the signals'
            // send (on the event). More than T behind is a host stall (hfpc_rt::stall); within
            // the bound its late estimates are not misses.
            let late_ns = timer_late_ns.unwrap_or_else(|| woke.saturating_sub(s.header.sent_ns));
            mon.wakeup(late_ns);
            let stalled = !lockstep && mon.stalls.observe(late_ns).excused();
            // E-stopped: π̂ is held. The controller sends no signals while stopped, but these
            // may have left before it saw the stop: they are answered with the held π̂, not
            // dropped (a lockstep controller waits for the answer to its signals).
            if !cx.diag.stopped() {
                // Refused signals leave π̂ unchanged (as in `hfpc simulate`) and are counted.
                if let Err(e) = core.update(&s, &mut out[..p]) {
                    mon.refused(1);
                    cx.diag.msg.fault_bits |= FAULT_REFUSED_INPUT;
                    if let Some(left_out) = logs.update.allow(woke) {
                        tracing::warn!(seq = s.answers_seq, left_out, "{e}");
                    }
                }
                est.pi_hat[..p].copy_from_slice(&out[..p]);
            }
            last_answered = s.answers_seq;
            last = LastSignals {
                answered: last_answered,
                received_ns: woke,
                stamp_ns: s.header.stamp_ns,
            };
            if let Waker::Timer(timer) = &mut waker {
                timer.follow(s.header.stamp_ns);
            }
            sim_s = s.header.sim_time_s;
            seq += 1;
            let now = monotonic_ns();
            est.header = Header {
                seq,
                stamp_ns: s.header.stamp_ns,
                sim_time_s: s.header.sim_time_s,
                sent_ns: now,
            };
            est.answers_seq = s.answers_seq;
            est_pub.publish(&est)?;
            notify(&est_notifier)?;
            mon.sample_to_command(now.saturating_sub(s.header.sent_ns));
            // The estimate is late when the controller's cycle k + 1 could have taken it and
            // found it missing: that cycle wakes at t_{k+1} + `runtime.controller_offset_s` at
            // the earliest (its own timer) and takes the newest estimate (real time).
            if !lockstep && now > s.header.stamp_ns.saturating_add(used_from_ns) {
                if !stalled {
                    mon.missed();
                }
            } else {
                mon.met();
            }
            mon.exec(monotonic_ns() - woke);
            est_pub.reloan()?;
            if mon.cycles == 1 {
                cx.diag.set_state(ServiceState::Running, &mon, sim_s)?;
            }
            if last_answered > cx.periods {
                cx.diag.set_state(ServiceState::Finished, &mon, sim_s)?;
            }
        }
        cx.diag.tick(&mon, sim_s)?;
    }
    cx.diag.set_state(ServiceState::Stopping, &mon, sim_s)?;
    tracing::info!(updates = mon.cycles, "estimator stopping");
    Ok(0)
}

/// The throttles of the estimator's refusal logs, one per kind ([`crate::throttle`]).
#[derive(Debug)]
struct RefusalLogs {
    refused: Throttle,
    restarted: Throttle,
    stale: Throttle,
    implausible: Throttle,
    update: Throttle,
}

impl Default for RefusalLogs {
    fn default() -> Self {
        RefusalLogs {
            refused: Throttle::refusals(),
            restarted: Throttle::refusals(),
            stale: Throttle::refusals(),
            implausible: Throttle::refusals(),
            update: Throttle::refusals(),
        }
    }
}

/// What wakes the estimator: the signals' event (simulated time) or its own timer (real time).
enum Waker {
    /// Boxed at start (an iceoryx2 listener is 1.4 kB, the timer 32 B).
    Event(Box<Listener>),
    Timer(OwnTimer),
}

/// The estimator's own absolute timer at t_k + offset on the plant's grid, t_k read off the
/// stamp of the last signals integrated (the plant's scheduled sampling instant). Without a
/// grid (no signals yet) it polls every T/4.
#[derive(Debug)]
struct OwnTimer {
    period_ns: u64,
    offset_ns: u64,
    /// The stamp t_k of the last signals followed.
    grid_ns: Option<u64>,
}

impl OwnTimer {
    fn new(period_ns: u64, offset_ns: u64) -> Self {
        OwnTimer {
            period_ns: period_ns.max(1),
            offset_ns,
            grid_ns: None,
        }
    }

    /// Follow the grid of signals stamped `stamp_ns`.
    fn follow(&mut self, stamp_ns: u64) {
        self.grid_ns = Some(stamp_ns);
    }

    /// The first instant t_j + offset on the grid after `now_ns` (`now_ns` + T/4 without one).
    fn next_after(&self, now_ns: u64) -> u64 {
        let Some(t_k) = self.grid_ns else {
            return now_ns.saturating_add(self.period_ns / 4);
        };
        let first = t_k.saturating_add(self.offset_ns);
        if now_ns < first {
            return first;
        }
        let periods = (now_ns - first) / self.period_ns + 1;
        first.saturating_add(periods.saturating_mul(self.period_ns))
    }

    /// Sleep until the next instant; returns how late the wakeup was behind it.
    fn wait(&mut self) -> u64 {
        let at = self.next_after(monotonic_ns());
        sleep_until_ns(at);
        monotonic_ns().saturating_sub(at)
    }
}

#[cfg(test)]
mod tests {
    use super::OwnTimer;

    const T: u64 = 1_000_000;

    #[test]
    fn the_timer_wakes_at_the_offset_of_the_next_period_on_the_plants_grid() {
        let mut timer = OwnTimer::new(T, 700_000);
        // No grid yet: a poll every T/4.
        assert_eq!(timer.next_after(5_000_000), 5_250_000);
        timer.follow(10_000_000);
        // Signals of t_k taken before t_k + offset: woken at t_k + offset.
        assert_eq!(timer.next_after(10_300_000), 10_700_000);
        // Processed at t_k + offset: the next one is t_{k+1} + offset.
        assert_eq!(timer.next_after(10_700_000), 11_700_000);
        assert_eq!(timer.next_after(10_700_001), 11_700_000);
        // No signals for a while (the controller missed latches, a stall): still on the grid.
        assert_eq!(timer.next_after(13_950_000), 14_700_000);
        // A new plant on a shifted grid.
        timer.follow(20_250_000);
        assert_eq!(timer.next_after(20_960_000), 21_950_000);
    }
}
