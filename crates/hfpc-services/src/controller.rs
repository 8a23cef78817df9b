//! `hfpc-controller`: one control cycle per sample (docs/bus.md).
//!
//! Wakes on the plant's sample event (WaitSet), computes the command with the newest parameter
//! estimate, publishes it (and the adaptation signals for the estimator). A timerfd in the same
//! WaitSet is the controller's own deadline timer: a sample that is not there T/2 after its
//! nominal instant counts as a miss; so does a command published after its latch instant
//! t_k + d (`runtime.realtime_actuation_delay_s`). A late controller always answers the newest
//! sample; the samples it skipped are counted as stale inputs. When the estimator is absent
//! or stale for `runtime.estimator_timeout_s`, the controller keeps its last estimate, flags
//! "adaptation frozen" and goes on (real time).
//! In lockstep mode the adaptive controller waits for the estimate of the previous period.
//! The controller streams the run's telemetry (one row per sample) to `--telemetry FILE`
//! through a bounded queue and a writer thread off the control cycle
//! ([`crate::telemetry_stream`]); the file is complete at the end of the run, or on SIGTERM.

use super::{core_err, Context, Mode, ServiceArgs, ServiceError};
use crate::cores::ControllerCore;
use core::time::Duration;
use hfpc_bus::safety::{SafetyEvents, SafetyRequest};
use hfpc_bus::*;
use hfpc_rt::{monotonic_ns, signals, DeadlineMonitor, LatencyHistogram, TimerFd};
use iceoryx2::prelude::{ipc, CallbackProgression, SignalHandlingMode, WaitSetBuilder};

const POLL: Duration = Duration::from_millis(50);

fn iox(op: &'static str, service: String, e: impl core::fmt::Debug) -> BusError {
    BusError::Iceoryx {
        op,
        service,
        message: format!("{e:?}"),
    }
}

fn setup(e: impl core::fmt::Display) -> ServiceError {
    ServiceError::Setup(e.to_string())
}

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
             {MAX_BASE_PARAMS}, the config {} joints",
            limits.n_joints
        )));
    }
    let adaptive = core.adaptive();
    let mut pi_hat = [0.0; MAX_BASE_PARAMS];
    core.initial_estimate(&mut pi_hat[..p]);

    // Inputs first (the plant waits for our command publisher and then finds them connected).
    let js_service = open_latest::<JointState>(&cx.node, &cx.names.joint_state())?;
    let fs_service = open_latest::<ForceSensor>(&cx.node, &cx.names.force_sensor())?;
    let js_event = open_event(&cx.node, &cx.names.joint_state())?;
    let est_service = open_latest::<ParameterEstimate>(&cx.node, &cx.names.parameter_estimate())?;
    let est_event = open_event(&cx.node, &cx.names.parameter_estimate())?;
    let js_sub = create_subscriber(&js_service)?;
    let fs_sub = create_subscriber(&fs_service)?;
    let sample_listener = create_listener(&js_event)?;
    let est_sub = create_subscriber(&est_service)?;
    let est_listener = create_listener(&est_event)?;
    let sig_service = open_queue::<AdaptationSignals>(
        &cx.node,
        &cx.names.adaptation_signals(),
        SIGNALS_QUEUE_DEPTH,
    )?;
    let sig_event = open_event(&cx.node, &cx.names.adaptation_signals())?;
    let sig_pub = create_publisher(&sig_service, Role::Controller)?;
    let sig_notifier = create_notifier(&sig_event)?;
    let cmd_service = open_latest::<MotorCommand>(&cx.node, &cx.names.motor_command())?;
    let cmd_event = open_event(&cx.node, &cx.names.motor_command())?;
    let cmd_pub = create_publisher(&cmd_service, Role::Controller)?;
    let cmd_notifier = create_notifier(&cmd_event)?;
    let safety = SafetyEvents::open(&cx.node, &cx.names)?;
    let limits_cfg = cx.cfg.safety.clone();
    let plant_timeout_ns = (limits_cfg.plant_timeout_s.min(1e6) * 1e9) as u64;
    let max_age_ns = (limits_cfg.max_input_age_s.min(1e6) * 1e9) as u64;

    let deadline_timer = TimerFd::new().map_err(setup)?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| setup(format!("WaitSet: {e:?}")))?;
    let sample_guard = waitset
        .attach_notification(&sample_listener)
        .map_err(|e| setup(format!("WaitSet attach: {e:?}")))?;
    let timer_guard = waitset
        .attach_notification(&deadline_timer)
        .map_err(|e| setup(format!("WaitSet attach: {e:?}")))?;

    let lockstep = cx.args.mode == Mode::Lockstep;
    let timeout_periods =
        ((cx.cfg.runtime.estimator_timeout_s / cx.cfg.controller.period_s).round() as u64).max(1);
    let last_seq_of_run = cx.periods + 1;
    let mut mon = DeadlineMonitor::with_ride_through(
        cx.period_ns,
        hfpc_rt::s_to_ns(cx.cfg.runtime.host_stall_ride_through_s),
    );
    // Real time: the plant latches the command at t_k + d; a command sent later is a miss.
    let latch_ns = hfpc_rt::s_to_ns(cx.cfg.plant.actuation_delay_s);
    let mut js = JointState::zeroed();
    let mut cmd = MotorCommand::zeroed();
    let mut sig = AdaptationSignals::zeroed();
    let mut est = ParameterEstimate::zeroed();
    let mut have_est = false;
    let mut cmd_seq = 0_u64;
    let mut last_seq = 0_u64;
    // Sample seq of the last adaptation signals sent (lockstep waits for their estimate).
    let mut last_signals_seq = 0_u64;
    let mut sim_s = 0.0;
    let mut timer_armed_for = 0_u64;
    // The instant the deadline timer is armed for: the controller's own schedule, against
    // which it measures its own lateness (hfpc_rt::stall).
    let mut timer_at: Option<u64> = None;
    // Estimator freeze after a host stall ridden through: the periods the stall skipped are
    // not the estimator's, until it answers the sample the controller resumed with.
    let mut est_credit = (0_u64, 0_u64);
    let mut timer_missed_upto = 0_u64;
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
    // validation), the control core (law, telemetry row), outputs (publish + notify).
    let mut prof = [
        LatencyHistogram::new(),
        LatencyHistogram::new(),
        LatencyHistogram::new(),
    ];
    let mut finished = false;
    let mut telemetry_written = false;
    let mut last_wait_log = monotonic_ns();
    while !signals::termination_requested() {
        let mut sample_event = false;
        let mut timer_event = false;
        waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&sample_guard) {
                        sample_event = true;
                    }
                    if id.has_event_from(&timer_guard) {
                        timer_event = true;
                    }
                    CallbackProgression::Continue
                },
                POLL,
            )
            .map_err(|e| iox("WaitSet wait", cx.names.joint_state(), e))?;
        // Own lateness behind the deadline timer's instant: > T means the controller itself
        // was not running (a host stall), not that its inputs failed.
        let own_late_ns = match (timer_at, lockstep) {
            (Some(at), false) => monotonic_ns().saturating_sub(at),
            _ => 0,
        };
        let own_stall = mon.stalls.observe(own_late_ns);
        if timer_event {
            deadline_timer.drain();
            timer_at = None;
            if !finished && timer_armed_for > last_seq {
                // Sample `timer_armed_for` did not come within its deadline (not a miss when
                // the controller itself was stalled past it).
                if !own_stall.excused() {
                    mon.missed();
                }
                timer_missed_upto = timer_armed_for;
                timer_armed_for = timer_armed_for.saturating_add(1);
                // The peer's stamp is validated, not trusted not to overflow.
                let at = js
                    .header
                    .stamp_ns
                    .saturating_add(
                        (timer_armed_for - last_seq)
                            .saturating_mul(cx.period_ns)
                            .saturating_add(cx.period_ns / 2),
                    )
                    .max(monotonic_ns().saturating_add(cx.period_ns / 2));
                deadline_timer.arm_at(at).map_err(setup)?;
                timer_at = Some(at);
            }
        }
        if sample_event {
            drain(&sample_listener)?;
        }
        match safety.poll()? {
            Some(SafetyRequest::Estop) => {
                cx.diag.latch(
                    FAULT_ESTOP,
                    "e-stop raised on the safety service: commanding 0 V",
                );
            }
            Some(SafetyRequest::Enable) => {
                cx.diag.enable();
                contact_lost_since = None;
            }
            None => {}
        }
        cx.diag.tick(&mon, sim_s)?;
        if finished {
            continue;
        }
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
                // Not the controller's misses: stop the deadline timer while the plant is away.
                deadline_timer.disarm().map_err(setup)?;
                timer_at = None;
                timer_armed_for = 0;
            } else {
                cx.diag.msg.flags &= !FLAG_PLANT_ABSENT;
            }
            cx.diag.publish(&mon, sim_s)?;
        }
        // The newest sample with the force sample of the same sequence number (the plant
        // publishes force, then joints, then notifies).
        take_latest(&js_sub, &mut latest_js)?;
        let Some(j) = latest_js else { continue };
        if j.header.seq < last_seq && j.header.seq > 0 {
            // Sequence numbers restarted: a new plant instance (the old one died).
            tracing::warn!(
                seq = j.header.seq,
                last_seq,
                "a new plant instance: following its samples"
            );
            last_seq = 0;
            last_signals_seq = 0;
            timer_armed_for = 0;
            timer_missed_upto = 0;
            latest_fs = None;
            est.answers_seq = 0;
        }
        if j.header.seq <= last_seq {
            continue;
        }
        let woke = monotonic_ns();
        let last = (last_seq, last_sample_ns, js.header.stamp_ns);
        if let Some(why) = implausible(&j, last, woke, cx.period_ns, lockstep) {
            // Not a sample this plant can have published: refused as stale, answered 0 V,
            // safe stop. Its seq is not followed (a seq far ahead would end the run).
            mon.stale();
            cx.diag.latch(
                FAULT_STALE_INPUT,
                format_args!("sample {} refused: {why}", j.header.seq),
            );
            if j.n_joints as usize == n {
                cmd_seq += 1;
                send_stop(&cmd_pub, &cmd_notifier, &j, cmd_seq, n)?;
            }
            continue;
        }
        last_sample_ns = woke;
        if cx.diag.msg.flags & FLAG_PLANT_ABSENT != 0 {
            cx.diag.msg.flags &= !FLAG_PLANT_ABSENT;
            tracing::info!(seq = j.header.seq, "plant back: samples flowing");
        }
        let (j, matched) = newest_pair(&js_sub, &fs_sub, j, &mut latest_js, &mut latest_fs)?;
        let (Some(fs), true) = (latest_fs, matched) else {
            mon.stale();
            last_seq = j.header.seq;
            continue;
        };
        if let Err(r) = j.validate(&limits).and_then(|_| fs.validate(&limits)) {
            mon.refused(r.code());
            tracing::warn!(seq = j.header.seq, reason = %r, "refused sample");
            cx.diag.latch(
                FAULT_BAD_INPUT,
                format_args!("sample {} refused: {r}", j.header.seq),
            );
            last_seq = j.header.seq;
            if j.n_joints as usize == n {
                // Answer it with 0 V so the drive sees a live, stopped controller.
                cmd_seq += 1;
                send_stop(&cmd_pub, &cmd_notifier, &j, cmd_seq, n)?;
            }
            continue;
        }
        // Host stalls: the plant's own lateness in publishing the sample (it stamps the
        // scheduled instant and sends when it ran) plus the controller's own lateness. Within
        // the ride-through bound that much of the sample's age is the host's, not a peer's.
        let plant_late_ns = j.header.sent_ns.saturating_sub(j.header.stamp_ns);
        let excused_ns = if lockstep {
            0
        } else {
            mon.stalls
                .excusable_ns(plant_late_ns.saturating_add(own_late_ns))
        };
        let in_stall = excused_ns > cx.period_ns;
        if !lockstep {
            let age_ns = woke.saturating_sub(j.header.stamp_ns);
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
        mon.wakeup(woke.saturating_sub(js.header.sent_ns));

        // The estimate: lockstep waits for the one answering the previous period's signals.
        if adaptive {
            let want = last_signals_seq;
            loop {
                take_latest(&est_sub, &mut latest_est)?;
                if let Some(e) = latest_est.take() {
                    match e.validate(&limits) {
                        Ok(()) => {
                            // Latest-value QoS delivers only newer publications; a smaller
                            // sequence number is a restarted estimator (it starts at its prior).
                            if have_est && e.header.seq < est.header.seq {
                                tracing::warn!(
                                    "a new estimator instance: adaptation resumes from its estimate"
                                );
                            }
                            est = e;
                            have_est = true;
                            pi_hat[..p].copy_from_slice(&e.pi_hat[..p]);
                        }
                        Err(r) => {
                            mon.refused(r.code());
                            tracing::warn!(reason = %r, "refused parameter estimate");
                        }
                    }
                }
                if !lockstep || (have_est && est.answers_seq >= want) {
                    break;
                }
                if signals::termination_requested() {
                    break;
                }
                wait_event(&est_listener, POLL)?;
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
            if have_est && est.answers_seq.saturating_add(1) < js.header.seq && !lockstep {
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
            break;
        }

        let has_signals = if cx.diag.stopped() {
            // Safe stop: 0 V, drives disabled, no adaptation, until `hfpc enable`.
            cmd.n_joints = n as u32;
            false
        } else {
            let t_core = monotonic_ns();
            prof[0].record(t_core.saturating_sub(woke));
            let cycled = core.cycle(&js, &fs, &pi_hat[..p], &mut cmd, &mut sig);
            prof[1].record(monotonic_ns().saturating_sub(t_core));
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
        publish(&cmd_pub, cmd)?;
        // The plant latches by its own timer in real time and does not wait for this event,
        // but tools do (`hfpc replay --lockstep` against a real-time controller); not sending
        // it measured no faster (docs/performance.md).
        notify(&cmd_notifier)?;
        // A sample of a host stall (published or answered more than T late) is answered, but
        // its command cannot be latched in time: the plant holds the one in force, so the
        // law's assumption that its command acts from t_k + d does not hold for it, and the
        // update law (eqs. 37–46) would integrate errors the command never shaped. Measured:
        // with these signals an 80 ms stall drove π̂ onto its projection bounds and the
        // tracking error to 0.1 m for the rest of the run.
        if adaptive && has_signals && !in_stall {
            sig.header = cmd.header;
            sig.answers_seq = js.header.seq;
            publish(&sig_pub, sig)?;
            notify(&sig_notifier)?;
            last_signals_seq = js.header.seq;
        }
        let origin = if lockstep {
            js.header.sent_ns
        } else {
            js.header.stamp_ns
        };
        mon.sample_to_command(now.saturating_sub(origin));
        if !lockstep && now > js.header.stamp_ns.saturating_add(latch_ns) {
            // Late command (not counted twice when the deadline timer already counted it, nor
            // when a host stall made it late).
            if js.header.seq > timer_missed_upto && !in_stall {
                mon.missed();
            }
        } else {
            mon.met();
        }
        let done = monotonic_ns();
        prof[2].record(done.saturating_sub(t_out));
        mon.exec(done.saturating_sub(woke));

        if js.header.seq >= last_seq_of_run {
            finished = true;
            deadline_timer.disarm().map_err(setup)?;
            timer_at = None;
            telemetry_written = finish_telemetry(&cx, core.as_mut());
            cx.diag.set_state(ServiceState::Finished, &mon, sim_s)?;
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
                "controller run over; waiting for SIGTERM"
            );
        } else {
            if mon.cycles == 1 {
                cx.diag.set_state(ServiceState::Running, &mon, sim_s)?;
            }
            if !lockstep {
                timer_armed_for = js.header.seq.saturating_add(1);
                // Not in the past (a sample published late by a stalled plant): the timer is
                // the controller's own schedule, its lateness is measured against it.
                let at = js
                    .header
                    .stamp_ns
                    .saturating_add(cx.period_ns + cx.period_ns / 2)
                    .max(now.saturating_add(cx.period_ns / 2));
                deadline_timer.arm_at(at).map_err(setup)?;
                timer_at = Some(at);
            }
        }
    }
    if !telemetry_written {
        finish_telemetry(&cx, core.as_mut());
    }
    cx.diag.set_state(ServiceState::Stopping, &mon, sim_s)?;
    tracing::info!("controller stopping");
    Ok(0)
}

/// Samples a plant ahead of this one by more than this many sequence numbers, beyond one per
/// period elapsed since the last sample, are not its samples (a plant numbers at most one
/// sample per period of its grid).
const SEQ_SLACK: u64 = 10;

/// Why sample `j` cannot come from the plant whose last sample `last` = (seq, receive instant,
/// its stamp) was (`woke` = now): in real time, an instant (`CLOCK_MONOTONIC`, this host's)
/// more than a period in the future; a sequence number further ahead than twice the periods
/// elapsed plus [`SEQ_SLACK`] — elapsed on this side or on the plant's grid (its stamps,
/// checked not to be in the future), whichever is longer: a plant resumed after a host stall
/// numbers the periods it skipped, a controller resumed before it read an old sample last.
/// `None` for a plausible sample.
fn implausible(
    j: &JointState,
    (last_seq, last_sample_ns, last_stamp_ns): (u64, u64, u64),
    woke: u64,
    period_ns: u64,
    lockstep: bool,
) -> Option<&'static str> {
    if !lockstep && j.header.stamp_ns > woke.saturating_add(period_ns) {
        return Some("its time stamp is in the future");
    }
    let grid_ns = if lockstep {
        0
    } else {
        j.header.stamp_ns.saturating_sub(last_stamp_ns)
    };
    let elapsed = woke.saturating_sub(last_sample_ns).max(grid_ns) / period_ns.max(1);
    let bound = elapsed.saturating_mul(2).saturating_add(SEQ_SLACK);
    if last_seq > 0 && j.header.seq.saturating_sub(last_seq) > bound {
        return Some("its sequence number is further ahead than the periods elapsed");
    }
    None
}

/// p50 and p99 in µs, for the log.
fn us(p: hfpc_bus::Percentiles) -> (f64, f64) {
    (p.p50_ns as f64 * 1e-3, p.p99_ns as f64 * 1e-3)
}

/// Answer sample `j` with a stopped command (0 V, `enable = 0`).
fn send_stop(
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
fn check_limits(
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
fn newest_pair(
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
        assert_eq!(implausible(&sample(11, now), last, now, T, false), None);
        let stalled = (10, now - 20 * T, now - 20 * T);
        assert_eq!(implausible(&sample(40, now), stalled, now, T, false), None);
        // The controller resumed first and read the old sample just now; the plant resumes
        // 80 periods on along its grid: plausible by its stamps.
        let read_late = (10, now, now - 80 * T);
        assert_eq!(
            implausible(&sample(90, now), read_late, now, T, false),
            None
        );
        // A plant restarted (seq 1) is not refused here (the caller follows it).
        assert_eq!(
            implausible(&sample(1, now), (0, now, 0), now, T, false),
            None
        );
        // Far ahead of the periods elapsed: refused, in both modes.
        for lockstep in [false, true] {
            for seq in [10 + (1 << 40), u64::MAX] {
                assert!(implausible(&sample(seq, now), last, now, T, lockstep).is_some());
            }
        }
        // Stamped in the future (real time): 10 s ahead, near u64 overflow.
        let future = sample(11, now + 10 * 1_000_000_000);
        assert!(implausible(&future, last, now, T, false).is_some());
        assert!(implausible(&sample(11, u64::MAX), last, now, T, false).is_some());
        // Lockstep stamps are simulated time, not this host's clock.
        assert_eq!(implausible(&sample(11, u64::MAX), last, now, T, true), None);
    }
}
