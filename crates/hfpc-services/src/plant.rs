//! `hfpc-plant`: the simulated arm + motors, the clock master (docs/bus.md).
//!
//! Real time: samples k = 0 … N are scheduled at t_k = t0 + kT on absolute CLOCK_MONOTONIC
//! deadlines. At the wakeup for t_k the plant integrates [t_{k−1}, t_k) in T/h physics steps;
//! the command answering sample k−1 is latched at the fixed instant t_{k−1} + d (d =
//! `runtime.realtime_actuation_delay_s`, as a fieldbus drive latches at its sync instant) when
//! it was published by then, and held until the next latch; then sample k (state at t_k) is
//! published. A command published after its latch instant is a missed command (never applied;
//! the previous one stays); after `runtime.watchdog_missed_commands` consecutive misses the
//! voltages are zeroed and the fault is latched.
//!
//! Lockstep: sample k is published at simulated time kT; the plant waits for the command that
//! answers it, then advances one period with it, latched at kT + d (`plant.actuation_delay_s`;
//! deterministic, as `hfpc simulate`).

use super::{core_err, Context, Mode, ServiceArgs, ServiceError, EXIT_FAULT};
use crate::cores::{CoreError, PlantCore};
use core::time::Duration;
use hfpc_bus::safety::{SafetyEvents, SafetyRequest};
use hfpc_bus::*;
use hfpc_rt::{monotonic_ns, signals, DeadlineMonitor, PeriodicTimer};
use iceoryx2::prelude::PortFactory;

/// Time the real-time grid starts after the controller was seen (ns).
const START_LEAD_NS: u64 = 20_000_000;
/// Poll slice while waiting: bounds the reaction to SIGTERM.
const POLL: Duration = Duration::from_millis(50);

struct Ports {
    /// The voltages the drives hold at each sample (docs/bus.md `<root>/applied_voltage`).
    applied_pub: Pub<MotorCommand>,
    safety: SafetyEvents,
    js_pub: Pub<JointState>,
    fs_pub: Pub<ForceSensor>,
    sample_notifier: Notifier,
    cmd_service: PubSub<MotorCommand>,
    cmd_sub: Sub<MotorCommand>,
    cmd_listener: Listener,
}

/// How the loop ended.
struct Outcome {
    terminated: bool,
    sim_time_s: f64,
}

/// Run the plant service with the driver of `[plant] driver`; returns the exit code.
pub fn run(args: ServiceArgs) -> Result<u8, ServiceError> {
    serve(args, crate::driver::from_config)
}

/// The driver runtime ([`crate::driver::serve`]): build the driver with `factory`,
/// configure it, open the bus, wait for the controller, activate it and run the loop.
pub fn serve(
    args: ServiceArgs,
    factory: impl FnOnce(&hfpc_config::Config) -> Result<Box<dyn PlantCore>, CoreError>,
) -> Result<u8, ServiceError> {
    let cfg = Context::load(&args)?;
    let mut core = factory(&cfg).map_err(core_err(Role::Plant))?;
    core.configure().map_err(core_err(Role::Plant))?;
    let mut cx = Context::new(Role::Plant, args, cfg)?;
    let limits = cx.cfg.bus_limits();
    let n = core.n_joints();
    if n > MAX_JOINTS || n as u32 != limits.n_joints {
        return Err(ServiceError::Setup(format!(
            "plant has {n} joints, the bus carries at most {MAX_JOINTS} and the config has {}",
            limits.n_joints
        )));
    }
    let js_service = open_latest::<JointState>(&cx.node, &cx.names.joint_state())?;
    let fs_service = open_latest::<ForceSensor>(&cx.node, &cx.names.force_sensor())?;
    let js_event = open_event(&cx.node, &cx.names.joint_state())?;
    let cmd_service = open_latest::<MotorCommand>(&cx.node, &cx.names.motor_command())?;
    let cmd_event = open_event(&cx.node, &cx.names.motor_command())?;
    let applied_service = open_latest::<MotorCommand>(&cx.node, &cx.names.applied_voltage())?;
    let ports = Ports {
        applied_pub: create_publisher(&applied_service, Role::Plant)?,
        safety: SafetyEvents::open(&cx.node, &cx.names)?,
        js_pub: create_publisher(&js_service, Role::Plant)?,
        fs_pub: create_publisher(&fs_service, Role::Plant)?,
        sample_notifier: create_notifier(&js_event)?,
        cmd_sub: create_subscriber(&cmd_service)?,
        cmd_listener: create_listener(&cmd_event)?,
        cmd_service,
    };
    let sched = cx.apply_sched();
    let mut mon = DeadlineMonitor::new(cx.period_ns);
    tracing::info!(
        mode = cx.args.mode.name(),
        periods = cx.periods,
        period_ns = cx.period_ns,
        root = cx.names.root(),
        fifo = ?sched.fifo_priority,
        "plant ready"
    );
    cx.diag.set_state(ServiceState::Ready, &mon, 0.0)?;

    // Wait for the controller (its command publisher exists once its sample subscriber does).
    while ports.cmd_service.dynamic_config().number_of_publishers() == 0 {
        if signals::termination_requested() {
            return stop(&mut cx, &mon, 0.0);
        }
        std::thread::sleep(POLL);
        cx.diag.tick(&mon, 0.0)?;
    }
    core.activate().map_err(core_err(Role::Plant))?;
    tracing::info!(driver = core.name(), "driver active");
    cx.diag.set_state(ServiceState::Running, &mon, 0.0)?;
    let outcome = match cx.args.mode {
        Mode::Lockstep => lockstep(&mut cx, &ports, core.as_mut(), &limits, &mut mon)?,
        Mode::Realtime => realtime(&mut cx, &ports, core.as_mut(), &limits, &mut mon)?,
    };
    // The run is over (or SIGTERM): the drives are disabled and released.
    if let Err(e) = core.deactivate() {
        tracing::error!(driver = core.name(), "deactivate: {e}");
    }
    let end_s = outcome.sim_time_s;
    if outcome.terminated {
        return stop(&mut cx, &mon, end_s);
    }
    let faulted = cx.diag.msg.fault_bits & FAULTS_FATAL != 0;
    let state = if faulted {
        ServiceState::Fault
    } else {
        ServiceState::Finished
    };
    cx.diag.set_state(state, &mon, end_s)?;
    tracing::info!(
        cycles = mon.cycles,
        misses = mon.deadline_misses,
        overruns = mon.overruns,
        "plant run over; waiting for SIGTERM"
    );
    while !signals::termination_requested() {
        std::thread::sleep(POLL);
        poll_safety(&mut cx, &ports, core.as_mut())?;
        cx.diag.tick(&mon, end_s)?;
    }
    stop(&mut cx, &mon, end_s)?;
    Ok(if faulted { EXIT_FAULT } else { 0 })
}

fn stop(cx: &mut Context, mon: &DeadlineMonitor, sim_s: f64) -> Result<u8, ServiceError> {
    cx.diag.set_state(ServiceState::Stopping, mon, sim_s)?;
    tracing::info!("plant stopping");
    Ok(0)
}

/// Sense, stamp and publish sample `seq` (force first, then joints, then the event).
fn publish_sample(
    ports: &Ports,
    core: &mut dyn PlantCore,
    seq: u64,
    stamp_ns: Option<u64>,
    js: &mut JointState,
    fs: &mut ForceSensor,
) -> Result<f64, ServiceError> {
    let t_s = core.sense(js, fs);
    let now = monotonic_ns();
    let h = Header {
        seq,
        // Lockstep: the simulated instant; real time: the scheduled CLOCK_MONOTONIC instant.
        stamp_ns: stamp_ns.unwrap_or_else(|| hfpc_rt::s_to_ns(t_s)),
        sim_time_s: t_s,
        sent_ns: now,
    };
    js.header = h;
    fs.header = h;
    publish(&ports.fs_pub, *fs)?;
    publish(&ports.js_pub, *js)?;
    notify(&ports.sample_notifier)?;
    Ok(t_s)
}

/// Newest command from the subscriber, validated; refusals are counted.
fn newest_command(
    ports: &Ports,
    limits: &Limits,
    mon: &mut DeadlineMonitor,
    fault_bits: &mut u32,
) -> Result<Option<MotorCommand>, ServiceError> {
    let mut latest = None;
    take_latest(&ports.cmd_sub, &mut latest)?;
    Ok(match latest {
        Some(c) => match c.validate(limits) {
            Ok(()) => Some(c),
            Err(r) => {
                mon.refused(r.code());
                *fault_bits |= FAULT_REFUSED_INPUT;
                tracing::warn!(reason = %r, "refused motor command");
                None
            }
        },
        None => None,
    })
}

fn voltages(c: &MotorCommand, n: usize, out: &mut [f64; MAX_JOINTS]) {
    if c.enable == 1 {
        out[..n].copy_from_slice(&c.voltage_v[..n]);
    } else {
        out[..n].fill(0.0);
    }
}

/// Poll `<root>/safety`: an e-stop latches `FAULT_ESTOP` (the caller zeroes the output); an
/// enable clears the latched faults and re-arms the drive protections. Returns true when the
/// output is stopped afterwards.
fn poll_safety(
    cx: &mut Context,
    ports: &Ports,
    core: &mut dyn PlantCore,
) -> Result<bool, ServiceError> {
    match ports.safety.poll()? {
        Some(SafetyRequest::Estop) => {
            cx.diag.latch(
                FAULT_ESTOP,
                "e-stop raised on the safety service: voltages zeroed",
            );
            core.disable();
        }
        Some(SafetyRequest::Enable) if cx.diag.msg.fault_bits & FAULT_COMPUTATION == 0 => {
            core.enable().map_err(core_err(Role::Plant))?;
            cx.diag.enable();
        }
        Some(SafetyRequest::Enable) => {
            tracing::error!("re-enable refused: the physics failed, restart the plant");
        }
        None => {}
    }
    Ok(cx.diag.stopped())
}

/// Drive protections after physics: latch the tripped one. Returns true when stopped.
fn check_protection(cx: &mut Context, core: &mut dyn PlantCore) -> bool {
    if let Some((bit, why)) = core.faults() {
        cx.diag.latch(bit, &format!("{why}: voltages zeroed"));
    }
    if cx.diag.stopped() {
        core.disable();
    }
    cx.diag.stopped()
}

/// Publish the voltages held at sample `h` (`answers_seq` = the command in effect, 0 none).
fn publish_applied(
    ports: &Ports,
    core: &dyn PlantCore,
    h: Header,
    answers_seq: u64,
    stopped: bool,
) -> Result<(), ServiceError> {
    let n = core.n_joints();
    let mut m = MotorCommand::zeroed();
    m.header = h;
    m.answers_seq = answers_seq;
    m.n_joints = n as u32;
    m.enable = u32::from(!stopped && answers_seq > 0);
    m.voltage_v[..n].copy_from_slice(&core.applied_v()[..n]);
    publish(&ports.applied_pub, m)?;
    Ok(())
}

fn lockstep(
    cx: &mut Context,
    ports: &Ports,
    core: &mut dyn PlantCore,
    limits: &Limits,
    mon: &mut DeadlineMonitor,
) -> Result<Outcome, ServiceError> {
    let n = core.n_joints();
    let mut js = JointState::zeroed();
    let mut fs = ForceSensor::zeroed();
    let mut u = [0.0; MAX_JOINTS];
    let mut in_effect = 0_u64;
    let mut last_wait_log = monotonic_ns();
    let mut t_s = 0.0;
    // Samples k = 0 … N, as `hfpc simulate`: no advance after the last one.
    for k in 0..=cx.periods {
        let seq = k + 1;
        t_s = publish_sample(ports, core, seq, None, &mut js, &mut fs)?;
        publish_applied(ports, core, js.header, in_effect, cx.diag.stopped())?;
        let sent = js.header.sent_ns;
        let cmd = loop {
            poll_safety(cx, ports, core)?;
            if signals::termination_requested() {
                return Ok(Outcome {
                    terminated: true,
                    sim_time_s: t_s,
                });
            }
            if let Some(c) = newest_command(ports, limits, mon, &mut cx.diag.msg.fault_bits)? {
                if c.answers_seq == seq {
                    break c;
                }
                mon.stale();
            }
            wait_event(&ports.cmd_listener, POLL)?;
            cx.diag.tick(mon, t_s)?;
            let now = monotonic_ns();
            if now - last_wait_log > 5_000_000_000 {
                tracing::warn!(seq, "lockstep: still waiting for the command");
                last_wait_log = now;
            }
        };
        let t0 = monotonic_ns();
        mon.wakeup(t0.saturating_sub(cmd.header.sent_ns));
        mon.sample_to_command(cmd.header.sent_ns.saturating_sub(sent));
        mon.met();
        if k < cx.periods {
            if poll_safety(cx, ports, core)? {
                u = [0.0; MAX_JOINTS];
                in_effect = 0;
            } else {
                voltages(&cmd, n, &mut u);
                in_effect = cmd.answers_seq;
            }
            if let Err(e) = core.advance_period(&u[..n]) {
                cx.diag.msg.fault_bits |= FAULT_COMPUTATION;
                tracing::error!(seq, "plant stopped at t = {t_s:.4} s: {e}");
                return Ok(Outcome {
                    terminated: false,
                    sim_time_s: t_s,
                });
            }
            if check_protection(cx, core) {
                in_effect = 0;
            }
        }
        mon.exec(monotonic_ns() - t0);
        cx.diag.tick(mon, t_s)?;
    }
    Ok(Outcome {
        terminated: false,
        sim_time_s: t_s,
    })
}

/// The timing contract of docs/bus.md: the command answering sample k−1 (seq k, taken at
/// t_{k−1}) is latched at t_{k−1} + d — when it was published by then — and held until the
/// next latch. It is returned (to be applied from the latch) or, when late or absent, None: a
/// deadline miss, the previous command stays.
fn latch_command(newest: Option<MotorCommand>, seq: u64, latch_ns: u64) -> Option<MotorCommand> {
    newest.filter(|c| c.answers_seq == seq && c.header.sent_ns <= latch_ns)
}

/// Count the command of seq `seq` as met or missed; trips the watchdog after
/// `runtime.watchdog_missed_commands` consecutive misses (voltages zeroed, fault latched
/// until `hfpc enable`).
fn account_command(
    cx: &mut Context,
    mon: &mut DeadlineMonitor,
    on_time: bool,
    watchdog: u64,
    applied: &mut [f64; MAX_JOINTS],
) {
    if on_time {
        mon.met();
        return;
    }
    mon.missed();
    if cx.diag.msg.fault_bits & FAULT_WATCHDOG == 0 && mon.consecutive_misses >= watchdog {
        *applied = [0.0; MAX_JOINTS];
        cx.diag.latch(
            FAULT_WATCHDOG,
            &format!("watchdog: no command for {watchdog} consecutive periods; voltages zeroed"),
        );
    }
}

fn realtime(
    cx: &mut Context,
    ports: &Ports,
    core: &mut dyn PlantCore,
    limits: &Limits,
    mon: &mut DeadlineMonitor,
) -> Result<Outcome, ServiceError> {
    let n = core.n_joints();
    let steps = core.steps_per_period() as u64;
    // Actuation delay d (resolved for real time: runtime.realtime_actuation_delay_s), a whole
    // number of physics steps, 0 < d <= T (validated).
    let delay_s = cx.cfg.plant.actuation_delay_s;
    let latch_step = ((delay_s / cx.cfg.plant.step_s).round() as u64).min(steps);
    let delay_ns = hfpc_rt::s_to_ns(delay_s);
    let watchdog = u64::from(cx.cfg.runtime.watchdog_missed_commands);
    let mut js = JointState::zeroed();
    let mut fs = ForceSensor::zeroed();
    let mut applied = [0.0; MAX_JOINTS];
    core.holding_voltages(&mut applied[..n]);
    let mut newest: Option<MotorCommand> = None;
    let mut last_answered: u64 = 0;
    let mut in_effect = 0_u64;
    let mut timer = PeriodicTimer::starting_in(START_LEAD_NS, cx.period_ns);
    tracing::info!(
        delay_s,
        latch_step,
        "real time: commands latched at t_k + d"
    );

    // Sample 0 at t0.
    let tick0 = timer.wait();
    mon.wakeup(tick0.latency_ns());
    let mut t_s = publish_sample(ports, core, 1, Some(tick0.scheduled_ns), &mut js, &mut fs)?;
    mon.exec(monotonic_ns() - tick0.woke_ns);

    for k in 1..=cx.periods {
        if signals::termination_requested() {
            return Ok(Outcome {
                terminated: true,
                sim_time_s: t_s,
            });
        }
        let tick = timer.wait();
        mon.wakeup(tick.latency_ns());
        let prev_ns = timer.deadline_ns(k - 1);
        if poll_safety(cx, ports, core)? {
            applied = [0.0; MAX_JOINTS];
            in_effect = 0;
        }

        // At the wakeup for t_k the physics of [t_{k−1}, t_k) is computed; every command sent
        // before the latch t_{k−1} + d is in by now.
        if let Some(c) = newest_command(ports, limits, mon, &mut cx.diag.msg.fault_bits)? {
            if c.answers_seq > last_answered {
                if c.answers_seq < k {
                    mon.stale();
                }
                // The command carries the stamp (scheduled instant) of the sample it answers.
                mon.sample_to_command(c.header.sent_ns.saturating_sub(c.header.stamp_ns));
                last_answered = c.answers_seq;
                newest = Some(c);
            }
        }
        let on_time = latch_command(newest, k, prev_ns + delay_ns);
        account_command(cx, mon, on_time.is_some(), watchdog, &mut applied);
        let latch = on_time.filter(|_| !cx.diag.stopped());
        if cx.diag.stopped() {
            in_effect = 0;
        }
        for j in 0..steps {
            if j == latch_step {
                if let Some(c) = &latch {
                    voltages(c, n, &mut applied);
                    in_effect = c.answers_seq;
                }
            }
            if let Err(e) = core.step(&applied[..n]) {
                cx.diag.msg.fault_bits |= FAULT_COMPUTATION;
                tracing::error!(k, "plant stopped at t = {t_s:.4} s: {e}");
                return Ok(Outcome {
                    terminated: false,
                    sim_time_s: t_s,
                });
            }
        }
        if latch_step == steps {
            // d = T: latched at t_k, acts from the next period on.
            if let Some(c) = &latch {
                voltages(c, n, &mut applied);
                in_effect = c.answers_seq;
            }
        }
        if check_protection(cx, core) {
            applied = [0.0; MAX_JOINTS];
            in_effect = 0;
        }
        t_s = publish_sample(
            ports,
            core,
            k + 1,
            Some(tick.scheduled_ns),
            &mut js,
            &mut fs,
        )?;
        publish_applied(ports, core, js.header, in_effect, cx.diag.stopped())?;
        mon.exec(monotonic_ns() - tick.woke_ns);
        cx.diag.tick(mon, t_s)?;
    }
    // Wait one more period for the command answering the last sample (the watchdog's view).
    timer.wait();
    let last_ns = timer.deadline_ns(cx.periods);
    if let Some(c) = newest_command(ports, limits, mon, &mut cx.diag.msg.fault_bits)? {
        if c.answers_seq > last_answered {
            mon.sample_to_command(c.header.sent_ns.saturating_sub(c.header.stamp_ns));
            newest = Some(c);
        }
    }
    let on_time = latch_command(newest, cx.periods + 1, last_ns + delay_ns).is_some();
    account_command(cx, mon, on_time, watchdog, &mut applied);
    Ok(Outcome {
        terminated: false,
        sim_time_s: t_s,
    })
}
