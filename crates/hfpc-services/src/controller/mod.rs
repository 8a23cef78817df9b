//! `hfpc-controller`: one control cycle per sample (docs/bus.md).
//!
//! The loop is written once; [`schedule`] says when it runs. In real time the controller
//! wakes on its own absolute timer at t_k + `runtime.controller_offset_s` (t_k = the plant's
//! sampling instant, read off the samples' stamps), takes the newest sample from shared
//! memory, computes the command with the newest parameter estimate and publishes it (and the
//! adaptation signals for the estimator) before the plant latches it at t_k + d
//! (`runtime.realtime_actuation_delay_s`). A sample not there by the last instant from which
//! its command can still make the latch is a miss (busy-polled for `runtime.controller_spin_s`,
//! then polled in short sleeps: [`schedule::TimeTriggered`]); so is a command published after
//! its latch instant. A late controller always answers the newest sample; the samples it skipped
//! are counted as stale inputs. When the estimator is absent or stale for
//! `runtime.estimator_timeout_s`, the controller keeps its last estimate, flags "adaptation
//! frozen" and goes on. What no output waits for follows the outputs: the cycle's statistics,
//! its telemetry row, the loans of the next cycle's messages and, in real time, the poll of
//! the safety service (an e-stop found there answers the sample again, with 0 V, before its
//! latch). In lockstep the input of period k is sample k and the estimate of
//! period k − 1, awaited in turn.
//! The controller streams the run's telemetry (one row per sample) to `--telemetry FILE`
//! through a bounded queue and a writer thread off the control cycle
//! ([`crate::telemetry_stream`]); the file is complete at the end of the run, or on SIGTERM.

mod checks;
pub mod schedule;

use super::{core_err, Context, Mode, ServiceArgs, ServiceError};
use crate::cores::ControllerCore;
use crate::plausible::{self, Implausible, ProjectionSet};
use crate::throttle::Throttle;
use checks::{check_limits, implausible, newest_pair, send_stop, us};
use core::time::Duration;
use hfpc_bus::safety::{SafetyEvents, SafetyRequest};
use hfpc_bus::*;
use hfpc_rt::{monotonic_ns, s_to_ns, signals, DeadlineMonitor, LatencyHistogram};
use schedule::{Lockstep, Schedule, TimeTriggered, Wake};

/// Poll slice of every wait: bounds the reaction to SIGTERM.
const POLL: Duration = Duration::from_millis(50);

/// The `hfpc-controller` process.
pub fn main() -> std::process::ExitCode {
    crate::service_main(Role::Controller, run)
}

/// Run the controller service; returns the exit code.
pub fn run(args: ServiceArgs) -> Result<u8, ServiceError> {
    let cfg = Context::load(&args)?;
    let mut core = crate::wiring::controller_core(&cfg).map_err(core_err(Role::Controller))?;
    let mut cx = Context::new(Role::Controller, args, cfg)?;
    // The telemetry file is created once this is the only controller (Context::new refuses a
    // second one), its writer thread before SCHED_FIFO so that it runs under SCHED_OTHER.
    if let Some(path) = cx.args.telemetry.clone() {
        core.start_telemetry(&path, cx.args.mode == Mode::Lockstep)
            .map_err(core_err(Role::Controller))?;
    }
    // Scheduling (mlockall above all, which touches every mapped page) before the command
    // publisher exists: the plant starts its grid shortly after it sees that publisher.
    cx.apply_sched();
    let limits = cx.cfg.bus_limits();
    let n = core.n_joints();
    let p = core.n_params();
    if n as u32 != limits.n_joints || n > MAX_JOINTS || p > MAX_BASE_PARAMS {
        return Err(ServiceError::Setup(format!(
            "controller has {n} joints and {p} parameters; the bus carries {MAX_JOINTS} / \
             {MAX_BASE_PARAMS}, the config {}",
            limits.n_joints
        )));
    }
    let adaptive = core.adaptive();
    let mut pi_hat = [0.0; MAX_BASE_PARAMS];
    core.initial_estimate(&mut pi_hat[..p]);
    // The estimator keeps π̂ in this set (eqs. 45–46): an estimate outside it is refused.
    let est_set = ProjectionSet::new(
        &pi_hat[..p],
        cx.cfg.adaptation.projection_radius_fraction,
        cx.cfg.adaptation.projection_epsilon_fraction,
    );

    // Inputs first (the plant waits for our command publisher and then finds them connected).
    let js_service = open_latest::<JointState>(&cx.node, &cx.names.joint_state())?;
    let fs_service = open_latest::<ForceSensor>(&cx.node, &cx.names.force_sensor())?;
    let est_service = open_latest::<ParameterEstimate>(&cx.node, &cx.names.parameter_estimate())?;
    let js_sub = create_subscriber(&js_service)?;
    let fs_sub = create_subscriber(&fs_service)?;
    let est_sub = create_subscriber(&est_service)?;
    let rt = &cx.cfg.runtime;
    let mut sched: Box<dyn Schedule> = match cx.args.mode {
        Mode::Realtime => Box::new(TimeTriggered::new(
            cx.period_ns,
            s_to_ns(rt.controller_offset_s),
            s_to_ns(rt.controller_spin_s),
            s_to_ns(cx.cfg.plant.actuation_delay_s),
        )),
        // The events are awaited in lockstep only: in real time nothing waits for them.
        Mode::Lockstep => {
            let js_event = open_event(&cx.node, &cx.names.joint_state())?;
            let est_event = open_event(&cx.node, &cx.names.parameter_estimate())?;
            Box::new(Lockstep::new(
                create_listener(&js_event)?,
                create_listener(&est_event)?,
                s_to_ns(rt.lockstep_spin_s),
            ))
        }
    };
    let sig_service = open_queue::<AdaptationSignals>(
        &cx.node,
        &cx.names.adaptation_signals(),
        SIGNALS_QUEUE_DEPTH,
    )?;
    let sig_event = open_event(&cx.node, &cx.names.adaptation_signals())?;
    // The next cycle's command and signals are loaned ahead ([`AheadPublisher`]).
    let mut sig_pub = AheadPublisher::new(
        create_publisher(&sig_service, Role::Controller)?,
        AdaptationSignals::zeroed(),
    )?;
    let sig_notifier = create_notifier(&sig_event)?;
    let cmd_service = open_latest::<MotorCommand>(&cx.node, &cx.names.motor_command())?;
    let cmd_event = open_event(&cx.node, &cx.names.motor_command())?;
    let mut cmd_pub = AheadPublisher::new(
        create_publisher(&cmd_service, Role::Controller)?,
        MotorCommand::zeroed(),
    )?;
    let cmd_notifier = create_notifier(&cmd_event)?;
    let safety = SafetyEvents::open(&cx.node, &cx.names)?;
    let limits_cfg = cx.cfg.safety.clone();
    let plant_timeout_ns = (limits_cfg.plant_timeout_s.min(1e6) * 1e9) as u64;
    let max_age_ns = (limits_cfg.max_input_age_s.min(1e6) * 1e9) as u64;

    let timeout_periods =
        ((cx.cfg.runtime.estimator_timeout_s / cx.cfg.controller.period_s).round() as u64).max(1);
    let last_seq_of_run = cx.periods + 1;
    let mut mon = DeadlineMonitor::with_ride_through(
        cx.period_ns,
        s_to_ns(cx.cfg.runtime.host_stall_ride_through_s),
    );
    let mut js = JointState::zeroed();
    let mut cmd = MotorCommand::zeroed();
    let mut est = ParameterEstimate::zeroed();
    let mut have_est = false;
    let mut cmd_seq = 0_u64;
    let mut last_seq = 0_u64;
    // Sample seq of the last adaptation signals sent (lockstep waits for their estimate).
    let mut last_signals_seq = 0_u64;
    let mut sim_s = 0.0;
    // Estimator freeze after a host stall ridden through: the periods the stall skipped are
    // not the estimator's, until it answers the sample the controller resumed with.
    let mut est_credit = (0_u64, 0_u64);
    // Samples up to this one were counted missing (a late command for one is not counted twice).
    let mut missed_upto = 0_u64;
    // The last command left after its latch instant (real time).
    let mut prev_late = false;
    let mut latest_js: Option<JointState> = None;
    let mut latest_fs: Option<ForceSensor> = None;
    let mut latest_est: Option<ParameterEstimate> = None;
    // Safety state: monotonic time of the last new sample; sim time the contact was lost at.
    let mut last_sample_ns = monotonic_ns();
    let mut contact_lost_since: Option<f64> = None;
    if adaptive {
        cx.diag.msg.flags |= FLAG_ADAPTATION_FROZEN;
    }
    tracing::info!(
        mode = cx.args.mode.name(),
        adaptive,
        periods = cx.periods,
        "controller ready"
    );
    cx.diag.set_state(ServiceState::Ready, &mon, 0.0)?;

    // Where a cycle's time goes (logged at the end of the run): inputs (samples, estimate,
    // validation), the control core (law, tool position), outputs (publish + notify).
    // After the outputs: statistics, the telemetry row, the loans for the next cycle.
    let mut prof = [
        LatencyHistogram::new(),
        LatencyHistogram::new(),
        LatencyHistogram::new(),
        LatencyHistogram::new(),
    ];
    // Real time: the safety service is polled after the outputs (a datagram socket read, a
    // system call each time, docs/performance.md).
    let safety_after_outputs = cx.args.mode == Mode::Realtime;
    let mut finished = false;
    let mut telemetry_written = false;
    let mut last_wait_log = monotonic_ns();
    // Refusals are counted each time, logged at most once per second and kind.
    let mut logs = RefusalLogs::default();
    'main: while !signals::termination_requested() {
        if finished {
            // The run is over: only the safety events and the diagnostics until SIGTERM.
            std::thread::sleep(POLL);
            poll_safety(&mut cx, &safety, &mut contact_lost_since)?;
            cx.diag.tick(&mon, sim_s)?;
            continue;
        }
        let wake = sched.wait_input(&js_sub, &mut latest_js)?;
        // Own lateness behind the schedule's instant: > T means the controller itself was
        // not running (a host stall), not that its inputs failed.
        let own_late_ns = sched.own_late_ns();
        let own_stall = mon.stalls.observe(own_late_ns);
        if let Wake::Missing { seq } = wake {
            // Sample `seq` did not come within its wait (not a miss when the controller itself
            // was stalled past it).
            if seq > last_seq && !own_stall.excused() {
                mon.missed();
            }
            missed_upto = missed_upto.max(seq);
        }
        // Lockstep: a safety request is an input of the cycle. Real time: it is polled after
        // the outputs (below), off the path from the sample to its command.
        if !safety_after_outputs {
            poll_safety(&mut cx, &safety, &mut contact_lost_since)?;
            cx.diag.tick(&mon, sim_s)?;
        }
        // The sample whose computed command went out in this pass.
        let mut answered: Option<JointState> = None;
        'cycle: {
            // A controller stalled with the host did not see the samples of the stall either.
            let own_excused_ns = if own_stall.excused() { own_late_ns } else { 0 };
            let absent = monotonic_ns()
                .saturating_sub(last_sample_ns)
                .saturating_sub(own_excused_ns)
                > plant_timeout_ns;
            if absent != (cx.diag.msg.flags & FLAG_PLANT_ABSENT != 0) && last_seq > 0 {
                if absent {
                    tracing::error!(
                        last_seq,
                        "plant absent: no sample for {} s; not commanding until samples return",
                        limits_cfg.plant_timeout_s
                    );
                    cx.diag.msg.flags |= FLAG_PLANT_ABSENT;
                    // Not the controller's misses: no periods are due while the plant is away.
                    sched.lose_grid();
                } else {
                    cx.diag.msg.flags &= !FLAG_PLANT_ABSENT;
                }
                cx.diag.publish(&mon, sim_s)?;
            }
            if wake != Wake::Input {
                break 'cycle;
            }
            // The newest sample with the force sample of the same sequence number (the plant
            // publishes force, then joints, then notifies).
            let Some(j) = latest_js else { break 'cycle };
            if j.header.seq < last_seq && j.header.seq > 0 {
                // Sequence numbers restarted: a new plant instance (the old one died).
                if let Some(left_out) = logs.new_plant.allow(monotonic_ns()) {
                    tracing::warn!(
                        seq = j.header.seq,
                        last_seq,
                        left_out,
                        "a new plant instance: following its samples"
                    );
                }
                last_seq = 0;
                last_signals_seq = 0;
                missed_upto = 0;
                latest_fs = None;
                est.answers_seq = 0;
            }
            if j.header.seq <= last_seq {
                break 'cycle;
            }
            let woke = monotonic_ns();
            // The sample is judged as of when it was taken (a stop of the host since then makes
            // this cycle's command late, not its sample stale).
            let taken = sched.input_taken_ns().map_or(woke, |t| t.min(woke));
            let stamp_now = sched.stamp_clock_ns(taken);
            let last = (last_seq, last_sample_ns, js.header.stamp_ns);
            if let Some(why) = implausible(&j, last, woke, stamp_now, cx.period_ns) {
                // Not a sample this plant can have published: refused as stale, answered 0 V,
                // safe stop. Its seq is not followed (a seq far ahead would end the run).
                mon.stale();
                cx.diag.latch(
                    FAULT_STALE_INPUT,
                    format_args!("sample {} refused: {why}", j.header.seq),
                );
                if j.n_joints as usize == n {
                    cmd_seq += 1;
                    send_stop(cmd_pub.publisher(), &cmd_notifier, &j, cmd_seq, n)?;
                }
                break 'cycle;
            }
            last_sample_ns = woke;
            if cx.diag.msg.flags & FLAG_PLANT_ABSENT != 0 {
                cx.diag.msg.flags &= !FLAG_PLANT_ABSENT;
                tracing::info!(seq = j.header.seq, "plant back: samples flowing");
            }
            let (j, matched) = newest_pair(&js_sub, &fs_sub, j, &mut latest_js, &mut latest_fs)?;
            // The grid is the plant's: it follows every plausible sample (a plant restarted or
            // resumed after a stall sets it again).
            sched.follow(&j.header);
            let (Some(fs), true) = (latest_fs, matched) else {
                mon.stale();
                last_seq = j.header.seq;
                break 'cycle;
            };
            if let Err(r) = j.validate(&limits).and_then(|_| fs.validate(&limits)) {
                mon.refused(r.code());
                if let Some(left_out) = logs.sample.allow(woke) {
                    tracing::warn!(seq = j.header.seq, reason = %r, left_out, "refused sample");
                }
                cx.diag.latch(
                    FAULT_BAD_INPUT,
                    format_args!("sample {} refused: {r}", j.header.seq),
                );
                last_seq = j.header.seq;
                if j.n_joints as usize == n {
                    // Answer it with 0 V so the drive sees a live, stopped controller.
                    cmd_seq += 1;
                    send_stop(cmd_pub.publisher(), &cmd_notifier, &j, cmd_seq, n)?;
                }
                break 'cycle;
            }
            // Host stalls: the plant's own lateness in publishing the sample (it stamps the
            // scheduled instant and sends when it ran) or the controller's own lateness, the
            // larger. Within the ride-through bound that much of the sample's age is the host's,
            // not a peer's. Not their sum: one stop of the whole host makes both late by its
            // length (an 80 ms stop summed to 160 ms, past the 150 ms bound, excused nothing and
            // latched a stale input).
            let (excused_ns, age_ns) = match stamp_now {
                Some(now) => {
                    let plant_late_ns = j.header.sent_ns.saturating_sub(j.header.stamp_ns);
                    let excused = mon.stalls.excusable_ns(plant_late_ns.max(own_late_ns));
                    (excused, now.saturating_sub(j.header.stamp_ns))
                }
                // Simulated time stands still while the controller computes: no age, no stall.
                None => (0, 0),
            };
            let in_stall = excused_ns > cx.period_ns;
            if age_ns.saturating_sub(excused_ns) > max_age_ns {
                cx.diag.latch(
                    FAULT_STALE_INPUT,
                    format_args!(
                        "sample {} is {:.1} ms old (safety.max_input_age_s = {} s)",
                        j.header.seq,
                        age_ns as f64 * 1e-6,
                        limits_cfg.max_input_age_s
                    ),
                );
            }
            if in_stall && last_seq > 0 {
                // No adaptation signals from a stall (below): the estimator's answers for these
                // periods are not due, until it answers a sample from after the stall.
                if est.answers_seq >= est_credit.0 {
                    est_credit = (0, 0);
                }
                est_credit = (
                    j.header.seq,
                    est_credit
                        .1
                        .saturating_add(j.header.seq.saturating_sub(last_seq)),
                );
            } else if last_seq > 0 && j.header.seq > last_seq.saturating_add(1) {
                mon.stale_inputs = mon.stale_inputs.saturating_add(j.header.seq - last_seq - 1);
            }
            js = j;
            last_seq = js.header.seq;
            sim_s = js.header.sim_time_s;
            let wakeup_ns = sched.wakeup_latency_ns(&js.header, woke);

            // The estimate: in lockstep the one answering the previous period's signals is an
            // input of this period; in real time the newest is taken as it is.
            if adaptive {
                let want = last_signals_seq;
                let must_wait = sched.estimate_is_input();
                // Real time does not wait here. The host clock is read after each take: an
                // estimate published while this process was preempted before the take would
                // otherwise look sent in the future.
                let stamps_on_host_clock = sched.stamp_clock_ns(0).is_some();
                loop {
                    let mut fresh = || -> Result<bool, BusError> {
                        take_latest(&est_sub, &mut latest_est)?;
                        let est_clock_ns = stamps_on_host_clock.then(monotonic_ns);
                        let Some(e) = latest_est.take() else {
                            return Ok(have_est && est.answers_seq >= want);
                        };
                        let held = have_est.then_some(&est);
                        let checked =
                            e.validate(&limits)
                                .map_err(Implausible::from)
                                .and_then(|_| {
                                    plausible::estimate(
                                        &e,
                                        &est_set,
                                        held,
                                        last_signals_seq,
                                        est_clock_ns,
                                        cx.period_ns,
                                    )
                                });
                        match checked {
                            Ok(()) => {
                                // Latest-value QoS delivers only newer publications; a smaller
                                // sequence number is a restarted estimator (it starts at its prior).
                                if have_est && e.header.seq < est.header.seq {
                                    if let Some(left_out) = logs.new_estimator.allow(monotonic_ns())
                                    {
                                        tracing::warn!(
                                            left_out,
                                            "a new estimator instance: adaptation resumes from its estimate"
                                        );
                                    }
                                }
                                est = e;
                                have_est = true;
                                pi_hat[..p].copy_from_slice(&e.pi_hat[..p]);
                            }
                            Err(r) => {
                                // The estimate held stays in use (a stale one freezes adaptation
                                // after `runtime.estimator_timeout_s`).
                                match r.refusal_code() {
                                    Some(code) => mon.refused(code),
                                    None => mon.stale(),
                                }
                                if let Some(left_out) = logs.estimate.allow(monotonic_ns()) {
                                    tracing::warn!(reason = %r, left_out, "refused parameter estimate");
                                }
                            }
                        }
                        Ok(have_est && est.answers_seq >= want)
                    };
                    let ready = sched.wait_estimate(&mut fresh)?;
                    if !must_wait || ready {
                        break;
                    }
                    if signals::termination_requested() {
                        break;
                    }
                    // An e-stop raised while the estimator is away is served now: a stopped
                    // controller computes no law, so it needs no estimate and answers 0 V.
                    poll_safety(&mut cx, &safety, &mut contact_lost_since)?;
                    if cx.diag.stopped() {
                        break;
                    }
                    cx.diag.tick(&mon, sim_s)?;
                    let now = monotonic_ns();
                    if now - last_wait_log > 5_000_000_000 {
                        tracing::warn!(want, "lockstep: still waiting for the parameter estimate");
                        last_wait_log = now;
                    }
                }
                let behind = js.header.seq.saturating_sub(1);
                let credit = if est.answers_seq < est_credit.0 {
                    est_credit.1
                } else {
                    0
                };
                let frozen = !have_est
                    || behind
                        > est
                            .answers_seq
                            .saturating_add(timeout_periods)
                            .saturating_add(credit);
                if have_est && est.answers_seq.saturating_add(1) < js.header.seq && !must_wait {
                    mon.stale();
                }
                let flagged = cx.diag.msg.flags & FLAG_ADAPTATION_FROZEN != 0;
                if frozen != flagged {
                    if frozen {
                        tracing::warn!(
                            seq = js.header.seq,
                            "estimator absent or stale: adaptation frozen, keeping the last estimate"
                        );
                        cx.diag.msg.flags |= FLAG_ADAPTATION_FROZEN;
                    } else {
                        tracing::info!(seq = js.header.seq, "estimates flowing: adaptation active");
                        cx.diag.msg.flags &= !FLAG_ADAPTATION_FROZEN;
                    }
                }
            }
            if signals::termination_requested() {
                break 'main;
            }

            let mut inputs_ns = None;
            let mut core_ns = None;
            let has_signals = if cx.diag.stopped() {
                // Safe stop: 0 V, drives disabled, no adaptation, until `hfpc enable`.
                cmd.n_joints = n as u32;
                false
            } else {
                let t_core = monotonic_ns();
                inputs_ns = Some(t_core.saturating_sub(woke));
                // The signals are built in the loaned shared-memory sample.
                let cycled = core.cycle(&js, &fs, &pi_hat[..p], &mut cmd, sig_pub.next_mut()?);
                core_ns = Some(monotonic_ns().saturating_sub(t_core));
                let r = match cycled {
                    Ok(s) => s,
                    Err(e) => {
                        // Zero volts this period (as in `hfpc simulate`); the run goes on.
                        if cx.diag.msg.fault_bits & FAULT_COMPUTATION == 0 {
                            tracing::error!(seq = js.header.seq, "control cycle refused: {e}");
                        }
                        cx.diag.msg.fault_bits |= FAULT_COMPUTATION;
                        false
                    }
                };
                check_limits(
                    &mut cx,
                    &limits_cfg,
                    &js,
                    &fs,
                    core.tracking_error_m(),
                    &mut contact_lost_since,
                );
                r && !cx.diag.stopped()
            };
            if cx.diag.stopped() {
                cmd.enable = 0;
                cmd.voltage_v = [0.0; MAX_JOINTS];
            }
            cmd_seq += 1;
            let now = monotonic_ns();
            let t_out = now;
            cmd.header = Header {
                seq: cmd_seq,
                stamp_ns: js.header.stamp_ns,
                sim_time_s: sim_s,
                sent_ns: now,
            };
            cmd.answers_seq = js.header.seq;
            cmd_pub.publish(&cmd)?;
            if !cx.diag.stopped() {
                answered = Some(js);
            }
            // The plant latches by its own timer in real time and does not wait for this event,
            // but tools do (`hfpc replay --lockstep` against a real-time controller); not sending
            // it measured no faster (docs/performance.md).
            notify(&cmd_notifier)?;
            // A sample of a host stall (published or answered more than T late) is answered, but
            // its command cannot be latched in time: the plant holds the one in force, so the
            // law's assumption that its command acts from t_k + d does not hold for it, and the
            // update law (eqs. 37–46) would integrate errors the command never shaped. Measured:
            // with these signals an 80 ms stall drove π̂ onto its projection bounds and the
            // tracking error to 0.1 m for the rest of the run. The same holds for a command that
            // leaves after its latch instant t_k + d (the plant holds the previous one over
            // [t_k + d, t_{k+1} + d)) and for the sample after it (the compensation of spec §7.4
            // predicted the state at t_k + d under a command that was not applied). Measured: a
            // 60 s run through a burst of host preemption (probe p99 5 ms) with these signals
            // drove π̂1 from 16.5 to its projection bound in 0.2 s and then faulted.
            let late = sched
                .command_deadline_ns(&js.header)
                .is_some_and(|latch| now > latch);
            let latched_as_assumed = !late && !prev_late;
            prev_late = late;
            if adaptive && has_signals && !in_stall && latched_as_assumed {
                let (header, answers_seq) = (cmd.header, js.header.seq);
                sig_pub.publish_with(|body| {
                    body.header = header;
                    body.answers_seq = answers_seq;
                })?;
                notify(&sig_notifier)?;
                last_signals_seq = js.header.seq;
            }
            // From the scheduled t_k on the host's clock; from the sample's publication in
            // simulated time (its stamp is not on this clock).
            let origin = match stamp_now {
                Some(_) => js.header.stamp_ns,
                None => js.header.sent_ns,
            };
            let sample_to_command_ns = now.saturating_sub(origin);
            if late {
                // Late command (not counted twice when its sample was counted missing, nor when a
                // host stall made it late).
                if js.header.seq > missed_upto && !in_stall {
                    mon.missed();
                }
            } else {
                mon.met();
            }
            // The outputs are out. What follows waits for no input and delays no output: the
            // cycle's statistics (each record touches a histogram's counters, cold after a period
            // of other processes), its telemetry row, and the loans for the next cycle's outputs
            // (the loan's work off the path from the next sample to its command).
            let done = monotonic_ns();
            mon.wakeup(wakeup_ns);
            mon.sample_to_command(sample_to_command_ns);
            if let (Some(i), Some(c)) = (inputs_ns, core_ns) {
                prof[0].record(i);
                prof[1].record(c);
            }
            prof[2].record(done.saturating_sub(t_out));
            mon.exec(done.saturating_sub(woke));
            sched.cycle_done(done.saturating_sub(woke));
            core.record_cycle(&pi_hat[..p]);
            cmd_pub.reloan()?;
            sig_pub.reloan()?;
            prof[3].record(monotonic_ns().saturating_sub(done));

            if js.header.seq >= last_seq_of_run {
                finished = true;
                sched.lose_grid();
                telemetry_written = finish_telemetry(&cx, core.as_mut());
                let split = core.profile().unwrap_or_default();
                tracing::info!(
                    law_p50_p99_us = ?us(split.law),
                    telemetry_p50_p99_us = ?us(split.telemetry),
                    cycles = mon.cycles,
                    misses = mon.deadline_misses,
                    exec_p50_p99_us = ?us(mon.exec_time.percentiles()),
                    inputs_p50_p99_us = ?us(prof[0].percentiles()),
                    core_p50_p99_us = ?us(prof[1].percentiles()),
                    outputs_p50_p99_us = ?us(prof[2].percentiles()),
                    after_outputs_p50_p99_us = ?us(prof[3].percentiles()),
                    "controller run over; waiting for SIGTERM"
                );
                if let Some(path) = cx.args.profile.as_deref() {
                    let profile = hfpc_rt::report::CycleProfile {
                        exec_ns: mon.exec_time.percentiles().into(),
                        law_ns: split.law.into(),
                        inputs_ns: prof[0].percentiles().into(),
                        core_ns: prof[1].percentiles().into(),
                        outputs_ns: prof[2].percentiles().into(),
                        after_outputs_ns: prof[3].percentiles().into(),
                    };
                    write_profile(path, &profile);
                }
                // Reported once the run's files (telemetry, profile) are complete: `hfpc run`
                // reads them when every service has finished.
                cx.diag.set_state(ServiceState::Finished, &mon, sim_s)?;
            } else if mon.cycles == 1 {
                cx.diag.set_state(ServiceState::Running, &mon, sim_s)?;
            }
        }
        if safety_after_outputs {
            let stopped_before = cx.diag.stopped();
            poll_safety(&mut cx, &safety, &mut contact_lost_since)?;
            if let (false, true, Some(j)) = (stopped_before, cx.diag.stopped(), answered) {
                // A stop that came while this cycle ran: its sample is answered again, with
                // 0 V. The plant latches the newest command answering sample k at t_k + d, so
                // the stop takes effect at the latch it would have had if polled before the
                // cycle.
                cmd_seq += 1;
                send_stop(cmd_pub.publisher(), &cmd_notifier, &j, cmd_seq, n)?;
            }
            cx.diag.tick(&mon, sim_s)?;
        }
    }
    if !telemetry_written {
        finish_telemetry(&cx, core.as_mut());
    }
    cx.diag.set_state(ServiceState::Stopping, &mon, sim_s)?;
    tracing::info!("controller stopping");
    Ok(0)
}

/// Poll `<root>/safety`: an e-stop latches `FAULT_ESTOP` (the caller answers with 0 V), an
/// enable clears the latched faults.
fn poll_safety(
    cx: &mut Context,
    safety: &SafetyEvents,
    contact_lost_since: &mut Option<f64>,
) -> Result<(), ServiceError> {
    match safety.poll()? {
        Some(SafetyRequest::Estop) => {
            cx.diag.latch(
                FAULT_ESTOP,
                "e-stop raised on the safety service: commanding 0 V",
            );
        }
        Some(SafetyRequest::Enable) => {
            cx.diag.enable();
            *contact_lost_since = None;
        }
        None => {}
    }
    Ok(())
}

fn finish_telemetry(cx: &Context, core: &mut dyn ControllerCore) -> bool {
    let Some(path) = cx.args.telemetry.as_deref() else {
        return true;
    };
    match core.finish_telemetry() {
        Ok(Some((rows, dropped))) => {
            tracing::info!(path = %path.display(), rows, dropped, "telemetry written");
            true
        }
        Ok(None) => true,
        Err(e) => {
            tracing::error!(path = %path.display(), "telemetry: {e}");
            false
        }
    }
}

/// Write the run's cycle profile (`--profile`); a failure is logged, the run goes on.
fn write_profile(path: &std::path::Path, profile: &hfpc_rt::report::CycleProfile) {
    let written = serde_json::to_vec_pretty(profile)
        .map_err(|e| e.to_string())
        .and_then(|b| std::fs::write(path, b).map_err(|e| e.to_string()));
    match written {
        Ok(()) => tracing::info!(path = %path.display(), "cycle profile written"),
        Err(e) => tracing::error!(path = %path.display(), "cycle profile: {e}"),
    }
}

/// The throttles of the controller's logs of what a peer can repeat every cycle, one per kind
/// ([`crate::throttle`]).
#[derive(Debug)]
struct RefusalLogs {
    sample: Throttle,
    estimate: Throttle,
    new_plant: Throttle,
    new_estimator: Throttle,
}

impl Default for RefusalLogs {
    fn default() -> Self {
        RefusalLogs {
            sample: Throttle::refusals(),
            estimate: Throttle::refusals(),
            new_plant: Throttle::refusals(),
            new_estimator: Throttle::refusals(),
        }
    }
}
