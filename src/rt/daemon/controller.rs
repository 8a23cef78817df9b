//! `hfpc-controller`: one control cycle per sample (docs/bus.md).
//!
//! Wakes on the plant's sample event (WaitSet), computes the command with the newest parameter
//! estimate, publishes it (and the adaptation signals for the estimator). A timerfd in the same
//! WaitSet is the controller's own deadline timer: a sample that is not there T/2 after its
//! nominal instant counts as a miss. A command published after the next sample's instant is a
//! miss too. When the estimator is absent or stale for `runtime.estimator_timeout_s`, the
//! controller keeps its last estimate, flags "adaptation frozen" and goes on (real time).
//! In lockstep mode the adaptive controller waits for the estimate of the previous period.

use super::{core_err, Context, Mode, ServiceArgs, ServiceError, EXIT_FAULT};
use crate::bus::*;
use crate::rt::{monotonic_ns, signals, DeadlineMonitor, TimerFd};
use core::time::Duration;
use iceoryx2::prelude::{ipc, CallbackProgression, SignalHandlingMode, WaitSetBuilder};

const POLL: Duration = Duration::from_millis(50);

fn iox(op: &'static str, service: String) -> impl Fn(String) -> BusError {
    move |message| BusError::Iceoryx {
        op,
        service: service.clone(),
        message,
    }
}

/// Run the controller service; returns the exit code.
pub fn run(args: ServiceArgs) -> Result<u8, ServiceError> {
    let mut cx = Context::new(Role::Controller, args)?;
    let mut core =
        crate::rt::wiring::controller_core(&cx.cfg).map_err(core_err(Role::Controller))?;
    let limits = Limits::from_config(&cx.cfg);
    let n = core.n_joints();
    let p = core.n_params();
    if n as u32 != limits.n_joints || n > MAX_JOINTS || p > MAX_BASE_PARAMS {
        return Err(ServiceError::Setup(format!(
            "controller has {n} joints and {p} parameters; the bus carries {MAX_JOINTS} / {MAX_BASE_PARAMS}, the config {} joints",
            limits.n_joints
        )));
    }
    let adaptive = core.adaptive();
    let mut pi_hat = [0.0; MAX_BASE_PARAMS];
    core.initial_estimate(&mut pi_hat[..p]);

    // Inputs first (so the plant, which waits for our command publisher, finds them connected).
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

    let deadline_timer = TimerFd::new().map_err(|e| ServiceError::Setup(e.to_string()))?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| ServiceError::Setup(format!("WaitSet: {e:?}")))?;
    let sample_guard = waitset
        .attach_notification(&sample_listener)
        .map_err(|e| ServiceError::Setup(format!("WaitSet attach: {e:?}")))?;
    let timer_guard = waitset
        .attach_notification(&deadline_timer)
        .map_err(|e| ServiceError::Setup(format!("WaitSet attach: {e:?}")))?;

    cx.apply_sched();
    let lockstep = cx.args.mode == Mode::Lockstep;
    let timeout_periods = ((cx.cfg.runtime.estimator_timeout_s / cx.cfg.controller.period_s)
        .round() as u64)
        .max(1);
    let mut mon = DeadlineMonitor::new(cx.period_ns);
    let mut js = JointState::zeroed();
    let mut cmd = MotorCommand::zeroed();
    let mut sig = AdaptationSignals::zeroed();
    let mut est = ParameterEstimate::zeroed();
    let mut have_est = false;
    let mut cmd_seq = 0_u64;
    let mut last_seq = 0_u64;
    let mut sim_ns = 0_u64;
    let mut timer_armed_for = 0_u64;
    let mut timer_missed_upto = 0_u64;
    let mut latest_js: Option<JointState> = None;
    let mut latest_fs: Option<ForceSensor> = None;
    let mut latest_est: Option<ParameterEstimate> = None;
    if adaptive {
        cx.diag.msg.flags |= FLAG_ADAPTATION_FROZEN;
    }
    tracing::info!(
        mode = cx.args.mode.name(),
        adaptive,
        periods = cx.periods,
        "controller ready"
    );
    cx.diag.set_state(ServiceState::Ready, &mon, 0)?;

    let mut finished = false;
    let mut faulted = false;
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
            .map_err(|e| iox("WaitSet wait", cx.names.joint_state())(format!("{e:?}")))?;
        if timer_event {
            deadline_timer.drain();
            if !finished && timer_armed_for > last_seq {
                // Sample `timer_armed_for` did not come within its deadline.
                mon.missed();
                timer_missed_upto = timer_armed_for;
                timer_armed_for += 1;
                let at = js.header.stamp_ns
                    + (timer_armed_for - last_seq) * cx.period_ns
                    + cx.period_ns / 2;
                deadline_timer
                    .arm_at(at)
                    .map_err(|e| ServiceError::Setup(e.to_string()))?;
            }
        }
        if sample_event {
            drain(&sample_listener)?;
        }
        cx.diag.tick(&mon, sim_ns)?;
        if finished {
            continue;
        }
        // The newest sample, with the force sample of the same sequence number (the plant
        // publishes force, then joints, then notifies; a race is retried).
        take_latest(&js_sub, &mut latest_js)?;
        let Some(j) = latest_js else { continue };
        if j.header.seq <= last_seq {
            continue;
        }
        let woke = monotonic_ns();
        let mut matched = false;
        for _ in 0..100 {
            take_latest(&fs_sub, &mut latest_fs)?;
            if latest_fs.map(|f| f.header.seq) == Some(j.header.seq) {
                matched = true;
                break;
            }
            if latest_fs.map(|f| f.header.seq > j.header.seq) == Some(true) {
                break;
            }
            std::thread::yield_now();
        }
        let (Some(f), true) = (latest_fs, matched) else {
            mon.stale();
            last_seq = j.header.seq;
            continue;
        };
        if let Err(r) = j.validate(&limits).and_then(|_| f.validate(&limits)) {
            mon.refused(r.code());
            tracing::warn!(seq = j.header.seq, reason = %r, "refused sample");
            last_seq = j.header.seq;
            continue;
        }
        if last_seq > 0 && j.header.seq > last_seq + 1 {
            mon.stale_inputs += j.header.seq - last_seq - 1;
        }
        js = j;
        let fs = f;
        last_seq = js.header.seq;
        sim_ns = js.header.sim_time_ns;
        mon.wakeup(woke.saturating_sub(js.header.sent_ns));

        // The estimate: lockstep waits for the one answering the previous period.
        if adaptive {
            let want = js.header.seq - 1;
            loop {
                take_latest(&est_sub, &mut latest_est)?;
                if let Some(e) = latest_est.take() {
                    match e.validate(&limits) {
                        Ok(()) if !have_est || e.answers_seq >= est.answers_seq => {
                            est = e;
                            have_est = true;
                            pi_hat[..p].copy_from_slice(&e.pi_hat[..p]);
                        }
                        Ok(()) => mon.stale(),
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
                est_listener
                    .timed_wait(|_| {}, POLL)
                    .map_err(|e| iox("timed_wait", cx.names.parameter_estimate())(format!("{e:?}")))?;
                cx.diag.tick(&mon, sim_ns)?;
                let now = monotonic_ns();
                if now - last_wait_log > 5_000_000_000 {
                    tracing::warn!(want, "lockstep: still waiting for the parameter estimate");
                    last_wait_log = now;
                }
            }
            let frozen = !have_est || want > est.answers_seq + timeout_periods;
            if have_est && est.answers_seq < want && !lockstep {
                mon.stale();
            }
            let flag = cx.diag.msg.flags & FLAG_ADAPTATION_FROZEN != 0;
            if frozen != flag {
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

        let t_s = sim_ns as f64 * 1e-9;
        if let Err(e) = core.cycle(t_s, &js, &fs, &pi_hat[..p], &mut cmd, &mut sig) {
            // Fail safe: a disabled command, fault latched.
            tracing::error!(seq = js.header.seq, "control cycle failed: {e}");
            cx.diag.msg.fault_bits |= FAULT_COMPUTATION;
            cmd.enable = 0;
            cmd.n_joints = n as u32;
            cmd.voltage_v = [0.0; MAX_JOINTS];
            faulted = true;
        }
        cmd_seq += 1;
        let now = monotonic_ns();
        cmd.header = Header {
            seq: cmd_seq,
            stamp_ns: js.header.stamp_ns,
            sim_time_ns: sim_ns,
            sent_ns: now,
        };
        cmd.answers_seq = js.header.seq;
        publish(&cmd_pub, cmd)?;
        notify(&cmd_notifier)?;
        if adaptive && !faulted {
            sig.header = cmd.header;
            sig.answers_seq = js.header.seq;
            publish(&sig_pub, sig)?;
            notify(&sig_notifier)?;
        }
        let origin = if lockstep {
            js.header.sent_ns
        } else {
            js.header.stamp_ns
        };
        mon.sample_to_command(now.saturating_sub(origin));
        if !lockstep && now > js.header.stamp_ns + cx.period_ns {
            // Late command (not counted twice when the deadline timer already counted it).
            if js.header.seq > timer_missed_upto {
                mon.missed();
            }
        } else {
            mon.met();
        }
        core.record(t_s, &js, &fs, &cmd, &pi_hat[..p]);
        mon.exec(monotonic_ns() - woke);

        if js.header.seq >= cx.periods || faulted {
            finished = true;
            deadline_timer
                .disarm()
                .map_err(|e| ServiceError::Setup(e.to_string()))?;
            if let Some(path) = cx.args.telemetry.clone() {
                match core.write_telemetry(&path) {
                    Ok(()) => tracing::info!(path = %path.display(), "telemetry written"),
                    Err(e) => tracing::error!(path = %path.display(), "telemetry: {e}"),
                }
            }
            let state = if faulted {
                ServiceState::Fault
            } else {
                ServiceState::Finished
            };
            cx.diag.set_state(state, &mon, sim_ns)?;
            tracing::info!(
                cycles = mon.cycles,
                misses = mon.deadline_misses,
                "controller run over; waiting for SIGTERM"
            );
        } else {
            if mon.cycles == 1 {
                cx.diag.set_state(ServiceState::Running, &mon, sim_ns)?;
            }
            if !lockstep {
                timer_armed_for = js.header.seq + 1;
                deadline_timer
                    .arm_at(js.header.stamp_ns + cx.period_ns + cx.period_ns / 2)
                    .map_err(|e| ServiceError::Setup(e.to_string()))?;
            }
        }
    }
    cx.diag.set_state(ServiceState::Stopping, &mon, sim_ns)?;
    tracing::info!("controller stopping");
    Ok(if faulted { EXIT_FAULT } else { 0 })
}
