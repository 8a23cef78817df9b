//! The plant-side runtime: the bus (every service of docs/bus.md the plant owns), the
//! fixed-period loop, deadline monitoring, the command watchdog, the e-stop and the
//! diagnostics, around any [`Driver`].
//!
//! Real time: samples k = 0 … N are scheduled at t_k = t0 + kT on absolute CLOCK_MONOTONIC
//! deadlines. At the wakeup for t_k the driver is written over [t_{k−1}, t_k) in
//! [`Driver::steps_per_period`] sub-steps; the command answering sample k−1 is latched at the
//! fixed instant t_{k−1} + d (d = `timing.realtime_actuation_delay_s`, as a fieldbus drive
//! latches at its sync instant) when it was published by then, and held until the next latch;
//! then sample k (state at t_k) is read and published. A command published after its latch
//! instant is a missed command (never applied; the previous one stays); after
//! `timing.watchdog_missed_commands` consecutive misses the voltages are zeroed and the fault is
//! latched. A period the plant itself served more than one period late (a host stall: the
//! controller was stopped with it) is not a missed command: up to
//! `timing.host_stall_ride_through_s` the command in force is held and the watchdog's count
//! stands still (hfpc_rt::stall, docs/safety.md).
//!
//! Lockstep: sample k is published at simulated time kT; the runtime waits for the command that
//! answers it, then the driver advances one period with it ([`Driver::advance_period`]; the
//! driver latches it at kT + d itself, deterministically).

use crate::driver::{CycleTime, Driver, DriverError, JointArray};
use crate::guard::ActiveDriver;
use crate::settings::{DriverSettings, RunPlan};
use core::time::Duration;
use hfpc_bus::safety::{SafetyEvents, SafetyRequest};
use hfpc_bus::*;
use hfpc_rt::process::{Mode, ServiceFailure, EXIT_ALREADY_RUNNING, EXIT_CONFIG, EXIT_FAULT};
use hfpc_rt::{monotonic_ns, signals, DeadlineMonitor, PeriodicTimer};
use iceoryx2::prelude::PortFactory;

/// Time the real-time grid starts after the controller was seen (ns).
const START_LEAD_NS: u64 = 20_000_000;
/// Poll slice while waiting: bounds the reaction to SIGTERM.
const POLL: Duration = Duration::from_millis(50);

/// Why the driver runtime could not serve.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The settings or the driver's configuration are unusable (nothing was started).
    #[error(transparent)]
    Config(#[from] hfpc_settings::ConfigError),
    /// The driver failed a lifecycle call (configure, activate).
    #[error("driver {driver}: {error}")]
    Driver {
        /// The driver's name.
        driver: &'static str,
        /// What it reported.
        error: DriverError,
    },
    /// The driver does not fit the settings (joint count).
    #[error("driver {driver} has {n} joints, the settings say limits.n_joints = {expected} (the bus carries at most {max})")]
    Joints {
        /// The driver's name.
        driver: &'static str,
        /// Its joints.
        n: usize,
        /// The settings' joints.
        expected: u32,
        /// The bus's capacity.
        max: usize,
    },
    /// Transport failure (or a second plant: [`BusError::AlreadyRunning`]).
    #[error(transparent)]
    Bus(#[from] BusError),
}

impl From<DriverError> for ServeError {
    /// A driver's own error while it was built or configured.
    fn from(error: DriverError) -> ServeError {
        ServeError::Driver {
            driver: "driver",
            error,
        }
    }
}

impl ServiceFailure for ServeError {
    fn exit_code(&self) -> u8 {
        match self {
            ServeError::Config(_) | ServeError::Joints { .. } => EXIT_CONFIG,
            ServeError::Driver { error, .. } if error.kind == crate::FaultKind::Config => {
                EXIT_CONFIG
            }
            ServeError::Bus(BusError::AlreadyRunning { .. }) => EXIT_ALREADY_RUNNING,
            _ => 1,
        }
    }
}

struct Ports {
    /// The voltages the drives hold at each sample (docs/bus.md `<root>/applied_voltage`).
    applied_pub: AheadPublisher<MotorCommand>,
    safety: SafetyEvents,
    js_pub: AheadPublisher<JointState>,
    fs_pub: AheadPublisher<ForceSensor>,
    sample_notifier: Notifier,
    cmd_service: PubSub<MotorCommand>,
    cmd_sub: Sub<MotorCommand>,
}

/// The state of one serve: bus, diagnostics, plan.
struct Plant {
    ports: Ports,
    diag: Diagnostics,
    plan: RunPlan,
    limits: Limits,
    watchdog: u64,
    /// Header of the last sample published.
    last_sample: Header,
    /// `header.seq` of the last valid command taken (0: none yet).
    last_command_seq: u64,
    _node: IoxNode,
}

/// How the loop ended.
struct Outcome {
    terminated: bool,
    sim_time_s: f64,
}

/// Serve `driver` as the role `plant` with `settings` in `mode` (`duration_s` overrides
/// `timing.duration_s`): configure it, open the bus, wait for the controller, activate it, run
/// the loop, deactivate it. Returns the exit code (0, or [`EXIT_FAULT`] when a fatal fault
/// latched).
pub fn serve(
    driver: &mut dyn Driver,
    settings: &DriverSettings,
    mode: Mode,
    duration_s: Option<f64>,
) -> Result<u8, ServeError> {
    settings.validate()?;
    let plan = settings.plan(mode, duration_s)?;
    let limits = settings.bus_limits();
    let n = driver.n_joints();
    if n == 0 || n > MAX_JOINTS || n as u32 != limits.n_joints {
        return Err(ServeError::Joints {
            driver: driver.name(),
            n,
            expected: limits.n_joints,
            max: MAX_JOINTS,
        });
    }
    let name = driver.name();
    driver.configure().map_err(|error| ServeError::Driver {
        driver: name,
        error,
    })?;
    let names = ServiceNames::new(&settings.bus.service_root);
    let prefix = settings.bus.iceoryx2_prefix.as_deref();
    let node = service_node(Role::Plant, prefix)?;
    let mut diag = Diagnostics::new(
        &node,
        &names,
        Role::Plant,
        mode == Mode::Lockstep,
        plan.period_ns,
        settings.bus.diagnostics_rate_hz,
    )?;
    let js_service = open_latest::<JointState>(&node, &names.joint_state())?;
    let fs_service = open_latest::<ForceSensor>(&node, &names.force_sensor())?;
    let js_event = open_event(&node, &names.joint_state())?;
    let cmd_service = open_latest::<MotorCommand>(&node, &names.motor_command())?;
    let cmd_event = open_event(&node, &names.motor_command())?;
    let applied_service = open_latest::<MotorCommand>(&node, &names.applied_voltage())?;
    let ports = Ports {
        applied_pub: AheadPublisher::new(
            create_publisher(&applied_service, Role::Plant)?,
            MotorCommand::zeroed(),
        )?,
        safety: SafetyEvents::open(&node, &names)?,
        js_pub: AheadPublisher::new(
            create_publisher(&js_service, Role::Plant)?,
            JointState::zeroed(),
        )?,
        fs_pub: AheadPublisher::new(
            create_publisher(&fs_service, Role::Plant)?,
            ForceSensor::zeroed(),
        )?,
        sample_notifier: create_notifier(&js_event)?,
        cmd_sub: create_subscriber(&cmd_service)?,
        cmd_service,
    };
    // Real time only: lockstep is simulated time (SCHED_FIFO would only starve the host).
    let sched = match mode {
        Mode::Realtime => hfpc_rt::sched::apply(&settings.sched, Role::Plant.name(), "sched"),
        Mode::Lockstep => hfpc_rt::sched::SchedOutcome::default(),
    };
    diag.msg.flags |= sched.flags();
    let mut mon = DeadlineMonitor::with_ride_through(
        plan.period_ns,
        hfpc_rt::s_to_ns(settings.timing.host_stall_ride_through_s),
    );
    tracing::info!(
        mode = mode.name(),
        periods = plan.periods,
        period_ns = plan.period_ns,
        root = names.root(),
        driver = name,
        fifo = ?sched.fifo_priority,
        "plant ready"
    );
    diag.set_state(ServiceState::Ready, &mon, 0.0)?;
    let mut p = Plant {
        ports,
        diag,
        plan,
        limits,
        watchdog: u64::from(settings.timing.watchdog_missed_commands),
        last_sample: Header::default(),
        last_command_seq: 0,
        _node: node,
    };

    // Wait for the controller (its command publisher exists once its sample subscriber does).
    while p.ports.cmd_service.dynamic_config().number_of_publishers() == 0 {
        if signals::termination_requested() {
            return stop(&mut p, &mon, 0.0);
        }
        std::thread::sleep(POLL);
        p.diag.tick(&mon, 0.0)?;
    }
    let mut active = ActiveDriver::activate(driver).map_err(|error| ServeError::Driver {
        driver: name,
        error,
    })?;
    tracing::info!(driver = name, "driver active");
    p.diag.set_state(ServiceState::Running, &mon, 0.0)?;
    // A bus error or a panic below drops `active`: the drives are disabled and released.
    let outcome = match mode {
        // Only simulated time waits for the command's event. In real time the command is
        // latched by this loop's own timer; a listener there would only fill its socket
        // and make every command's notification a system call for nobody.
        Mode::Lockstep => {
            let cmd_listener = create_listener(&cmd_event)?;
            lockstep(&mut p, &cmd_listener, &mut *active, &mut mon)?
        }
        Mode::Realtime => realtime(&mut p, &mut *active, &mut mon)?,
    };
    // The run is over (or SIGTERM): the drives are disabled and released.
    if let Err(e) = active.deactivate() {
        tracing::error!(driver = name, "deactivate: {e}");
    }
    let end_s = outcome.sim_time_s;
    if outcome.terminated {
        publish_released(&mut p, n)?;
        return stop(&mut p, &mon, end_s);
    }
    let faulted = p.diag.msg.fault_bits & FAULTS_FATAL != 0;
    let state = if faulted {
        ServiceState::Fault
    } else {
        ServiceState::Finished
    };
    p.diag.set_state(state, &mon, end_s)?;
    tracing::info!(
        cycles = mon.cycles,
        misses = mon.deadline_misses,
        overruns = mon.overruns,
        "plant run over; waiting for SIGTERM"
    );
    while !signals::termination_requested() {
        std::thread::sleep(POLL);
        poll_safety_released(&mut p)?;
        p.diag.tick(&mon, end_s)?;
    }
    stop(&mut p, &mon, end_s)?;
    Ok(if faulted { EXIT_FAULT } else { 0 })
}

fn stop(p: &mut Plant, mon: &DeadlineMonitor, sim_s: f64) -> Result<u8, ServeError> {
    p.diag.set_state(ServiceState::Stopping, mon, sim_s)?;
    tracing::info!("plant stopping");
    Ok(0)
}

/// Read, stamp and publish sample `seq` (force first, then joints, then the event). A read
/// error latches the driver's fault; the sample is still published (the drive's last values)
/// so the controller sees the stopped output.
fn publish_sample(
    p: &mut Plant,
    driver: &mut dyn Driver,
    seq: u64,
    stamp_ns: Option<u64>,
    js: &mut JointState,
    fs: &mut ForceSensor,
) -> Result<f64, ServeError> {
    let k = seq - 1;
    let time = CycleTime {
        time_s: k as f64 * p.plan.period_ns as f64 * 1e-9,
        period_s: p.plan.period_ns as f64 * 1e-9,
    };
    let t_s = match driver.read(time, js, fs) {
        Ok(t) => t,
        Err(e) => {
            fault(p, driver, &e);
            js.header.sim_time_s
        }
    };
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
    p.last_sample = h;
    p.ports.fs_pub.publish(fs)?;
    p.ports.js_pub.publish(js)?;
    notify(&p.ports.sample_notifier)?;
    Ok(t_s)
}

/// Latch the driver's error `e` (its kind's fault bit), zero the output, tell the driver.
fn fault(p: &mut Plant, driver: &mut dyn Driver, e: &DriverError) {
    if p.diag
        .latch(e.kind.fault_bit(), format_args!("{e}: voltages zeroed"))
    {
        driver.on_error(e);
    }
    driver.disable();
}

/// Newest command from the subscriber, validated; refusals are counted (logged once per
/// latch, not per message: a rogue peer must not flood the log from the loop).
fn newest_command(
    p: &mut Plant,
    mon: &mut DeadlineMonitor,
) -> Result<Option<MotorCommand>, ServeError> {
    newest_valid(&p.ports.cmd_sub, &p.limits, &mut p.diag, mon)
}

fn newest_valid(
    cmd_sub: &Sub<MotorCommand>,
    limits: &Limits,
    diag: &mut Diagnostics,
    mon: &mut DeadlineMonitor,
) -> Result<Option<MotorCommand>, ServeError> {
    let mut latest = None;
    take_latest(cmd_sub, &mut latest)?;
    Ok(match latest {
        Some(c) => match c.validate(limits) {
            Ok(()) => Some(c),
            Err(r) => {
                mon.refused(r.code());
                if diag.msg.fault_bits & FAULT_REFUSED_INPUT == 0 {
                    tracing::warn!(reason = %r, "refused motor command (further refusals are counted)");
                }
                diag.mark(FAULT_REFUSED_INPUT);
                None
            }
        },
        None => None,
    })
}

fn voltages(c: &MotorCommand, n: usize, out: &mut JointArray) {
    if c.enable == 1 {
        out[..n].copy_from_slice(&c.voltage_v[..n]);
    } else {
        out[..n].fill(0.0);
    }
}

/// Poll `<root>/safety`: an e-stop latches `FAULT_ESTOP` (the caller zeroes the output); an
/// enable clears the latched faults and re-arms the drive protections. Returns true when the
/// output is stopped afterwards.
fn poll_safety(p: &mut Plant, driver: &mut dyn Driver) -> Result<bool, ServeError> {
    match p.ports.safety.poll()? {
        Some(SafetyRequest::Estop) => {
            p.diag.latch(
                FAULT_ESTOP,
                "e-stop raised on the safety service: voltages zeroed",
            );
            driver.disable();
        }
        Some(SafetyRequest::Enable) if p.diag.msg.fault_bits & FAULT_COMPUTATION == 0 => {
            match driver.enable() {
                Ok(()) => {
                    p.diag.enable();
                }
                Err(e) => tracing::error!("re-enable refused by the driver: {e}"),
            }
        }
        Some(SafetyRequest::Enable) => {
            tracing::error!("re-enable refused: the physics failed, restart the plant");
        }
        None => {}
    }
    Ok(p.diag.stopped())
}

/// After the run the drive is released: an e-stop still latches (and shows in the
/// diagnostics), an enable only clears the latches.
fn poll_safety_released(p: &mut Plant) -> Result<(), ServeError> {
    match p.ports.safety.poll()? {
        Some(SafetyRequest::Estop) => {
            p.diag
                .latch(FAULT_ESTOP, "e-stop raised on the safety service");
        }
        Some(SafetyRequest::Enable) if p.diag.msg.fault_bits & FAULT_COMPUTATION == 0 => {
            p.diag.enable();
        }
        _ => {}
    }
    Ok(())
}

/// Drive protections after the physics: latch the tripped one. Returns true when stopped.
fn check_protection(p: &mut Plant, driver: &mut dyn Driver) -> bool {
    if let Some(e) = driver.poll_fault() {
        fault(p, driver, &e);
    }
    if p.diag.stopped() {
        driver.disable();
    }
    p.diag.stopped()
}

/// Publish the voltages held at sample `h` (`answers_seq` = the command in effect, 0 none).
fn publish_applied(
    p: &mut Plant,
    driver: &dyn Driver,
    h: Header,
    answers_seq: u64,
) -> Result<(), ServeError> {
    let n = driver.n_joints();
    let mut m = MotorCommand::zeroed();
    m.header = h;
    m.answers_seq = answers_seq;
    m.n_joints = n as u32;
    m.enable = u32::from(!p.diag.stopped() && answers_seq > 0);
    if p.diag.stopped() {
        // Stopped (a latched fault, an e-stop): the drives hold 0 V from this sample on, even
        // when the driver still shows the voltages of the period that tripped.
        m.voltage_v = [0.0; MAX_JOINTS];
    } else {
        m.voltage_v = *driver.applied_v();
        m.voltage_v[n..].fill(0.0);
    }
    p.ports.applied_pub.publish(&m)?;
    Ok(())
}

/// Loan the next period's samples, once this period's are out.
fn reloan(p: &mut Plant) -> Result<(), ServeError> {
    p.ports.fs_pub.reloan()?;
    p.ports.js_pub.reloan()?;
    p.ports.applied_pub.reloan()?;
    Ok(())
}

/// Stopped by SIGTERM mid-run (an operator, systemd, the death of `hfpc run`): the drives were
/// disabled; one last `<root>/applied_voltage` (0 V, `enable` 0, the seq after the last
/// sample's) tells whoever watches them.
fn publish_released(p: &mut Plant, n: usize) -> Result<(), ServeError> {
    let mut m = MotorCommand::zeroed();
    m.header = Header {
        seq: p.last_sample.seq.saturating_add(1),
        sent_ns: monotonic_ns(),
        ..p.last_sample
    };
    m.n_joints = n as u32;
    p.ports.applied_pub.publish(&m)?;
    Ok(())
}

/// A driver's computation failed: the run cannot go on.
fn computation_failed(p: &mut Plant, driver: &mut dyn Driver, k: u64, t_s: f64, e: &DriverError) {
    p.diag.mark(FAULT_COMPUTATION);
    tracing::error!(k, "plant stopped at t = {t_s:.4} s: {e}");
    driver.on_error(e);
}

fn lockstep(
    p: &mut Plant,
    cmd_listener: &Listener,
    driver: &mut dyn Driver,
    mon: &mut DeadlineMonitor,
) -> Result<Outcome, ServeError> {
    let n = driver.n_joints();
    let mut js = JointState::zeroed();
    let mut fs = ForceSensor::zeroed();
    let mut u = [0.0; MAX_JOINTS];
    let mut in_effect = 0_u64;
    let mut last_wait_log = monotonic_ns();
    let mut t_s = 0.0;
    let period_s = p.plan.period_ns as f64 * 1e-9;
    let spin_ns = hfpc_rt::s_to_ns(p.plan.lockstep_spin_s);
    // Samples k = 0 … N, as `hfpc simulate`: no advance after the last one.
    for k in 0..=p.plan.periods {
        let seq = k + 1;
        t_s = publish_sample(p, driver, seq, None, &mut js, &mut fs)?;
        publish_applied(p, driver, js.header, in_effect)?;
        reloan(p)?;
        let sent = js.header.sent_ns;
        let cmd = loop {
            poll_safety(p, driver)?;
            if signals::termination_requested() {
                return Ok(Outcome {
                    terminated: true,
                    sim_time_s: t_s,
                });
            }
            // The answer to sample k: polled in shared memory for `timing.lockstep_spin_s`
            // (the controller's cycle is short), then awaited on the event.
            let mut answer = None;
            let Plant {
                ports,
                limits,
                diag,
                ..
            } = &mut *p;
            spin_then_wait(cmd_listener, spin_ns, POLL, || {
                if let Some(c) = newest_valid(&ports.cmd_sub, limits, diag, mon)? {
                    if c.answers_seq == seq {
                        answer = Some(c);
                        return Ok::<_, ServeError>(true);
                    }
                    mon.stale();
                }
                Ok(false)
            })?;
            if let Some(c) = answer {
                break c;
            }
            p.diag.tick(mon, t_s)?;
            let now = monotonic_ns();
            if now.saturating_sub(last_wait_log) > 5_000_000_000 {
                tracing::warn!(seq, "lockstep: still waiting for the command");
                last_wait_log = now;
            }
        };
        let t0 = monotonic_ns();
        mon.wakeup(t0.saturating_sub(cmd.header.sent_ns));
        mon.sample_to_command(cmd.header.sent_ns.saturating_sub(sent));
        mon.met();
        if k < p.plan.periods {
            if poll_safety(p, driver)? {
                u = [0.0; MAX_JOINTS];
                in_effect = 0;
            } else {
                voltages(&cmd, n, &mut u);
                in_effect = cmd.answers_seq;
            }
            let time = CycleTime {
                time_s: t_s,
                period_s,
            };
            if let Err(e) = driver.advance_period(time, &u) {
                computation_failed(p, driver, k, t_s, &e);
                return Ok(Outcome {
                    terminated: false,
                    sim_time_s: t_s,
                });
            }
            if check_protection(p, driver) {
                in_effect = 0;
            }
        }
        mon.exec(monotonic_ns().saturating_sub(t0));
        p.diag.tick(mon, t_s)?;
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

/// A command numbered below the last one taken comes from a new controller instance (each
/// instance numbers its commands from 1; one publisher at a time): the controller that was
/// followed is gone, as when the watchdog trips, whether or not its replacement came back
/// within the watchdog's periods. The voltages are zeroed and `FAULT_WATCHDOG` latched until
/// `hfpc enable`: the new instance starts from its prior estimate and its own state, and an
/// operator decides that it drives (docs/safety.md). Returns true when it latched now.
fn new_controller_instance(p: &mut Plant, c: &MotorCommand) -> bool {
    let restarted = p.last_command_seq > 0 && c.header.seq < p.last_command_seq;
    p.last_command_seq = c.header.seq;
    restarted
        && p.diag.latch(
            FAULT_WATCHDOG,
            "a new controller instance (its commands numbered from 1 again); voltages zeroed \
             until `hfpc enable`",
        )
}

/// Count the command of seq `seq` as met or missed; trips the watchdog after
/// `timing.watchdog_missed_commands` consecutive misses (voltages zeroed, fault latched until
/// `hfpc enable`). A command that is not there in a period of a host stall ridden through
/// (`excused`) is neither: the command in force is held and the run of misses stands still.
fn account_command(
    p: &mut Plant,
    mon: &mut DeadlineMonitor,
    on_time: bool,
    excused: bool,
    applied: &mut JointArray,
) {
    if on_time {
        mon.met();
        return;
    }
    if excused {
        return;
    }
    mon.missed();
    let watchdog = p.watchdog;
    if p.diag.msg.fault_bits & FAULT_WATCHDOG == 0 && mon.consecutive_misses >= watchdog {
        *applied = [0.0; MAX_JOINTS];
        p.diag.latch(
            FAULT_WATCHDOG,
            format_args!(
                "watchdog: no command for {watchdog} consecutive periods; voltages zeroed"
            ),
        );
    }
}

fn realtime(
    p: &mut Plant,
    driver: &mut dyn Driver,
    mon: &mut DeadlineMonitor,
) -> Result<Outcome, ServeError> {
    let n = driver.n_joints();
    let steps = driver.steps_per_period().max(1) as u64;
    let period_s = p.plan.period_ns as f64 * 1e-9;
    let step_s = period_s / steps as f64;
    // Actuation delay d of real time, a whole number of sub-steps, 0 < d <= T (validated).
    let delay_s = p.plan.actuation_delay_s;
    let latch_step = ((delay_s / step_s).round() as u64).min(steps);
    let delay_ns = hfpc_rt::s_to_ns(delay_s);
    let mut js = JointState::zeroed();
    let mut fs = ForceSensor::zeroed();
    let mut applied = [0.0; MAX_JOINTS];
    driver.holding_voltages(&mut applied);
    let mut newest: Option<MotorCommand> = None;
    let mut last_answered: u64 = 0;
    let mut in_effect = 0_u64;
    let mut timer = PeriodicTimer::starting_in(START_LEAD_NS, p.plan.period_ns);
    tracing::info!(
        delay_s,
        latch_step,
        "real time: commands latched at t_k + d"
    );

    // Sample 0 at t0.
    let tick0 = timer.wait();
    mon.wakeup(tick0.latency_ns());
    // Host stalls: the plant's own lateness at the tick that published the sample being
    // answered, and at the tick that judges its command (crate::stall; docs/safety.md).
    let mut published_late = mon.stalls.observe(tick0.latency_ns());
    let mut t_s = publish_sample(p, driver, 1, Some(tick0.scheduled_ns), &mut js, &mut fs)?;
    mon.exec(monotonic_ns().saturating_sub(tick0.woke_ns));

    for k in 1..=p.plan.periods {
        if signals::termination_requested() {
            return Ok(Outcome {
                terminated: true,
                sim_time_s: t_s,
            });
        }
        let tick = timer.wait();
        mon.wakeup(tick.latency_ns());
        let judged_late = mon.stalls.observe(tick.latency_ns());
        // Served late by the plant itself (the host stopped, the controller with it): the
        // command of this period could not be judged fairly.
        let excused = published_late.excused() || judged_late.excused();
        published_late = judged_late;
        let prev_ns = timer.deadline_ns(k - 1);
        if poll_safety(p, driver)? {
            applied = [0.0; MAX_JOINTS];
            in_effect = 0;
        }

        // At the wakeup for t_k the physics of [t_{k−1}, t_k) is computed; every command sent
        // before the latch t_{k−1} + d is in by now.
        if let Some(c) = newest_command(p, mon)? {
            if new_controller_instance(p, &c) {
                applied = [0.0; MAX_JOINTS];
                in_effect = 0;
            }
            // Samples 1..=k are out: a command answering a later one is not an answer (taken
            // as the newest, it would shadow every valid command after it).
            if c.answers_seq > k {
                mon.stale();
            } else if c.answers_seq > last_answered {
                if c.answers_seq < k {
                    mon.stale();
                }
                // The command carries the stamp (scheduled instant) of the sample it answers.
                mon.sample_to_command(c.header.sent_ns.saturating_sub(c.header.stamp_ns));
                last_answered = c.answers_seq;
                newest = Some(c);
            }
        }
        let on_time = latch_command(newest, k, prev_ns.saturating_add(delay_ns));
        account_command(p, mon, on_time.is_some(), excused, &mut applied);
        let latch = on_time.filter(|_| !p.diag.stopped());
        if p.diag.stopped() {
            in_effect = 0;
        }
        let t_prev = (k - 1) as f64 * period_s;
        for j in 0..steps {
            if j == latch_step {
                if let Some(c) = &latch {
                    voltages(c, n, &mut applied);
                    in_effect = c.answers_seq;
                }
            }
            let time = CycleTime {
                time_s: t_prev + j as f64 * step_s,
                period_s: step_s,
            };
            if let Err(e) = driver.write(time, &applied) {
                if e.kind == crate::FaultKind::Computation {
                    computation_failed(p, driver, k, t_s, &e);
                    return Ok(Outcome {
                        terminated: false,
                        sim_time_s: t_s,
                    });
                }
                fault(p, driver, &e);
                applied = [0.0; MAX_JOINTS];
                in_effect = 0;
            }
        }
        if latch_step == steps {
            // d = T: latched at t_k, acts from the next period on.
            if let Some(c) = &latch {
                voltages(c, n, &mut applied);
                in_effect = c.answers_seq;
            }
        }
        if check_protection(p, driver) {
            applied = [0.0; MAX_JOINTS];
            in_effect = 0;
        }
        t_s = publish_sample(p, driver, k + 1, Some(tick.scheduled_ns), &mut js, &mut fs)?;
        publish_applied(p, driver, js.header, in_effect)?;
        mon.exec(monotonic_ns().saturating_sub(tick.woke_ns));
        reloan(p)?;
        p.diag.tick(mon, t_s)?;
    }
    // Wait one more period for the command answering the last sample (the watchdog's view).
    let tick = timer.wait();
    let excused = published_late.excused() || mon.stalls.observe(tick.latency_ns()).excused();
    let last_ns = timer.deadline_ns(p.plan.periods);
    if let Some(c) = newest_command(p, mon)? {
        if c.answers_seq > last_answered && c.answers_seq <= p.plan.periods + 1 {
            mon.sample_to_command(c.header.sent_ns.saturating_sub(c.header.stamp_ns));
            newest = Some(c);
        }
    }
    let on_time =
        latch_command(newest, p.plan.periods + 1, last_ns.saturating_add(delay_ns)).is_some();
    account_command(p, mon, on_time, excused, &mut applied);
    Ok(Outcome {
        terminated: false,
        sim_time_s: t_s,
    })
}
