//! Item 2 of issue 8: the bus overhead. One plant→controller→plant round trip through hfpc's
//! own message path against a bare iceoryx2 ping-pong of the same payload sizes with the same
//! wakeup mechanism (iceoryx2 events), two processes per variant, interleaved runs.
//!
//! **hfpc path** (the very functions the services use, `src/bus`): the plant side publishes a
//! `ForceSensor` and a `JointState` ("latest value" services, one publisher each) and notifies
//! the joint-state event; the controller side wakes in an iceoryx2 `WaitSet` that also holds its
//! deadline `timerfd`, drains the listener, takes the newest joint state and the force sample of
//! the same `seq`, validates both, polls the parameter-estimate subscriber, publishes a
//! `MotorCommand` answering the sample, notifies, re-arms its deadline timer; the plant side
//! waits on the command event, takes the newest command, validates it and checks that it
//! answers its sample (the lockstep plant's loop). No control law is computed (that is item 1).
//!
//! **bare ping-pong**: one `[u8; 288]` message (= JointState + ForceSensor) one way and one
//! `[u8; 112]` (= MotorCommand) back, default-like QoS (no history, buffer 1), a notifier and a
//! listener (`timed_wait`) on each side; no WaitSet, no validation, no second message.
//!
//! The round trip is timed on the plant side (publish → valid answer received).

use super::{
    exe, fmt_ratio, init_child_logging, median, parse_child_json, ratio, unique_prefix, us,
    BenchError, Common, Dist, Machine, Report,
};
use crate::bus::*;
use crate::config::Config;
use crate::rt::{monotonic_ns, s_to_ns, LatencyHistogram, PeriodicTimer, TimerFd};
use core::mem::size_of;
use core::time::Duration;
use iceoryx2::prelude::{
    ipc, CallbackProgression, PortFactory, ServiceName, SignalHandlingMode, WaitSetBuilder,
    ZeroCopySend,
};
use std::process::{Command, Stdio};

/// Bytes plant → controller per round trip (JointState + ForceSensor).
pub const REQUEST_BYTES: usize = size_of::<JointState>() + size_of::<ForceSensor>();
/// Bytes controller → plant per round trip (MotorCommand).
pub const REPLY_BYTES: usize = size_of::<MotorCommand>();

/// Wait slice (as the services).
const POLL: Duration = Duration::from_millis(50);
/// Give up when the peer does not answer for this long (ns).
const PEER_TIMEOUT_NS: u64 = 10_000_000_000;

/// Which message path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Variant {
    /// hfpc's services, QoS, WaitSet, validation.
    Hfpc,
    /// Bare iceoryx2 ping-pong of the same sizes.
    Bare,
}

impl Variant {
    fn name(self) -> &'static str {
        match self {
            Variant::Hfpc => "hfpc",
            Variant::Bare => "bare",
        }
    }
}

/// Which end of the round trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Side {
    /// Sends the sample, times the round trip.
    Plant,
    /// Answers.
    Controller,
}

/// One peer process of a run.
#[derive(Debug, Clone)]
pub struct PeerSpec {
    /// Message path.
    pub variant: Variant,
    /// End.
    pub side: Side,
    /// iceoryx2 prefix of the run.
    pub prefix: String,
    /// Round trips timed (after the warm-up).
    pub round_trips: u64,
    /// Round trips before timing.
    pub warmup: u64,
    /// 0 = back to back; else one round trip per period on an absolute grid (ns).
    pub period_ns: u64,
}

fn iox(op: &'static str, service: &str, e: impl core::fmt::Debug) -> BenchError {
    BenchError::Bus(BusError::Iceoryx {
        op,
        service: service.to_string(),
        message: format!("{e:?}"),
    })
}

fn timeout(what: &str) -> BenchError {
    BenchError::Child(format!(
        "bus bench: {what} for {} s",
        PEER_TIMEOUT_NS / 1_000_000_000
    ))
}

/// Entry point of `hfpc bench peer`: the plant side prints `{"round_trip_ns": [...]}`.
pub fn child_main(cfg: &Config, spec: &PeerSpec) -> Result<(), BenchError> {
    init_child_logging();
    let sched = match spec.side {
        Side::Plant => (&cfg.runtime.plant, "runtime.plant"),
        Side::Controller => (&cfg.runtime.controller, "runtime.controller"),
    };
    let node = create_node(
        &format!(
            "hfpc-bench-{}-{}",
            spec.variant.name(),
            side_name(spec.side)
        ),
        Some(spec.prefix.as_str()),
    )?;
    let total = spec.warmup + spec.round_trips;
    match (spec.variant, spec.side) {
        (Variant::Hfpc, Side::Plant) => {
            let rt = hfpc_plant(cfg, &node, spec, sched)?;
            print_round_trips(&rt)
        }
        (Variant::Hfpc, Side::Controller) => hfpc_controller(cfg, &node, total, sched),
        (Variant::Bare, Side::Plant) => {
            let rt = bare_plant(&node, spec, sched)?;
            print_round_trips(&rt)
        }
        (Variant::Bare, Side::Controller) => bare_controller(&node, total, sched),
    }
}

fn side_name(s: Side) -> &'static str {
    match s {
        Side::Plant => "plant",
        Side::Controller => "controller",
    }
}

fn print_round_trips(rt: &[u64]) -> Result<(), BenchError> {
    let line = serde_json::to_string(&serde_json::json!({ "round_trip_ns": rt }))
        .map_err(|e| BenchError::Io(e.to_string()))?;
    println!("{line}");
    Ok(())
}

type Sched<'a> = (&'a crate::config::SchedConfig, &'a str);

fn hfpc_plant(
    cfg: &Config,
    node: &IoxNode,
    spec: &PeerSpec,
    sched: Sched<'_>,
) -> Result<Vec<u64>, BenchError> {
    let names = ServiceNames::new(&cfg.runtime.service_root);
    let js_service = open_latest::<JointState>(node, &names.joint_state())?;
    let fs_service = open_latest::<ForceSensor>(node, &names.force_sensor())?;
    let js_event = open_event(node, &names.joint_state())?;
    let cmd_service = open_latest::<MotorCommand>(node, &names.motor_command())?;
    let cmd_event = open_event(node, &names.motor_command())?;
    let js_pub = create_publisher(&js_service, Role::Plant)?;
    let fs_pub = create_publisher(&fs_service, Role::Plant)?;
    let notifier = create_notifier(&js_event)?;
    let cmd_sub = create_subscriber(&cmd_service)?;
    let cmd_listener = create_listener(&cmd_event)?;
    crate::rt::sched::apply(sched.0, "bench-plant", sched.1);
    let start = monotonic_ns();
    while cmd_service.dynamic_config().number_of_publishers() == 0 {
        if monotonic_ns() - start > PEER_TIMEOUT_NS {
            return Err(timeout("no controller side"));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let limits = Limits::from_config(cfg);
    let n = (limits.n_joints as usize).min(MAX_JOINTS);
    let mut js = JointState::zeroed();
    let mut fs = ForceSensor::zeroed();
    js.n_joints = n as u32;
    fs.normal_force_n = 10.0;
    fs.in_contact = 1;
    let total = spec.warmup + spec.round_trips;
    let mut out = Vec::with_capacity(spec.round_trips as usize);
    let mut grid =
        (spec.period_ns > 0).then(|| PeriodicTimer::starting_in(20_000_000, spec.period_ns));
    for k in 0..total {
        if let Some(g) = grid.as_mut() {
            g.wait();
        }
        let seq = k + 1;
        for j in 0..n {
            let x = 1e-3 * ((k + j as u64) % 1000) as f64;
            js.q[j] = x;
            js.qd[j] = -x;
            js.current_a[j] = 0.1 * x;
        }
        let t0 = monotonic_ns();
        let h = Header {
            seq,
            stamp_ns: t0,
            sim_time_s: k as f64 * cfg.controller.period_s,
            sent_ns: t0,
        };
        js.header = h;
        fs.header = h;
        publish(&fs_pub, fs)?;
        publish(&js_pub, js)?;
        notify(&notifier)?;
        loop {
            let mut latest = None;
            take_latest(&cmd_sub, &mut latest)?;
            if let Some(c) = latest {
                c.validate(&limits)
                    .map_err(|r| BenchError::Child(format!("refused command: {r}")))?;
                if c.answers_seq == seq {
                    break;
                }
            }
            if monotonic_ns() - t0 > PEER_TIMEOUT_NS {
                return Err(timeout("no command"));
            }
            wait_event(&cmd_listener, POLL)?;
        }
        let t1 = monotonic_ns();
        if k >= spec.warmup {
            out.push(t1 - t0);
        }
    }
    Ok(out)
}

fn hfpc_controller(
    cfg: &Config,
    node: &IoxNode,
    total: u64,
    sched: Sched<'_>,
) -> Result<(), BenchError> {
    let names = ServiceNames::new(&cfg.runtime.service_root);
    let period_ns = s_to_ns(cfg.controller.period_s);
    // Inputs first, then outputs (as the controller service).
    let js_service = open_latest::<JointState>(node, &names.joint_state())?;
    let fs_service = open_latest::<ForceSensor>(node, &names.force_sensor())?;
    let js_event = open_event(node, &names.joint_state())?;
    let est_service = open_latest::<ParameterEstimate>(node, &names.parameter_estimate())?;
    let js_sub = create_subscriber(&js_service)?;
    let fs_sub = create_subscriber(&fs_service)?;
    let sample_listener = create_listener(&js_event)?;
    let est_sub = create_subscriber(&est_service)?;
    let cmd_service = open_latest::<MotorCommand>(node, &names.motor_command())?;
    let cmd_event = open_event(node, &names.motor_command())?;
    let cmd_pub = create_publisher(&cmd_service, Role::Controller)?;
    let cmd_notifier = create_notifier(&cmd_event)?;
    let deadline_timer = TimerFd::new().map_err(|e| BenchError::Io(e.to_string()))?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| iox("create", "WaitSet", e))?;
    let sample_guard = waitset
        .attach_notification(&sample_listener)
        .map_err(|e| iox("attach", "WaitSet", e))?;
    let timer_guard = waitset
        .attach_notification(&deadline_timer)
        .map_err(|e| iox("attach", "WaitSet", e))?;
    crate::rt::sched::apply(sched.0, "bench-controller", sched.1);
    let limits = Limits::from_config(cfg);
    let n = (limits.n_joints as usize).min(MAX_JOINTS);
    let mut cmd = MotorCommand::zeroed();
    let mut latest_js: Option<JointState> = None;
    let mut latest_fs: Option<ForceSensor> = None;
    let mut latest_est: Option<ParameterEstimate> = None;
    let mut last_seq = 0;
    let mut cmd_seq = 0;
    let mut served = 0;
    let mut last_activity = monotonic_ns();
    while served < total {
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
            .map_err(|e| iox("wait", "WaitSet", e))?;
        if timer_event {
            deadline_timer.drain();
        }
        if sample_event {
            drain(&sample_listener)?;
        }
        take_latest(&js_sub, &mut latest_js)?;
        let fresh = latest_js.filter(|j| j.header.seq > last_seq);
        let Some(j) = fresh else {
            if monotonic_ns() - last_activity > PEER_TIMEOUT_NS {
                return Err(timeout("no sample"));
            }
            continue;
        };
        let mut matched = false;
        for _ in 0..100 {
            take_latest(&fs_sub, &mut latest_fs)?;
            match latest_fs.map(|f| f.header.seq) {
                Some(s) if s == j.header.seq => {
                    matched = true;
                    break;
                }
                Some(s) if s > j.header.seq => break,
                _ => std::thread::yield_now(),
            }
        }
        let (Some(fs), true) = (latest_fs, matched) else {
            last_seq = j.header.seq;
            continue;
        };
        j.validate(&limits)
            .and_then(|_| fs.validate(&limits))
            .map_err(|r| BenchError::Child(format!("refused sample: {r}")))?;
        take_latest(&est_sub, &mut latest_est)?;
        last_seq = j.header.seq;
        last_activity = monotonic_ns();
        cmd_seq += 1;
        cmd.n_joints = n as u32;
        cmd.enable = 1;
        for k in 0..n {
            cmd.voltage_v[k] = -2.0 * j.q[k] - 0.1 * j.qd[k];
        }
        let now = monotonic_ns();
        cmd.header = Header {
            seq: cmd_seq,
            stamp_ns: j.header.stamp_ns,
            sim_time_s: j.header.sim_time_s,
            sent_ns: now,
        };
        cmd.answers_seq = j.header.seq;
        publish(&cmd_pub, cmd)?;
        notify(&cmd_notifier)?;
        deadline_timer
            .arm_at(j.header.stamp_ns + period_ns + period_ns / 2)
            .map_err(|e| BenchError::Io(e.to_string()))?;
        served += 1;
    }
    Ok(())
}

type Request = [u8; REQUEST_BYTES];
type Reply = [u8; REPLY_BYTES];

fn bare_service<T: core::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &IoxNode,
    name: &str,
) -> Result<PubSub<T>, BenchError> {
    let sn = ServiceName::new(name).map_err(|e| iox("name", name, e))?;
    node.service_builder(&sn)
        .publish_subscribe::<T>()
        .history_size(0)
        .subscriber_max_buffer_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| iox("open_or_create", name, e))
}

fn bare_event(node: &IoxNode, name: &str) -> Result<Event, BenchError> {
    let sn = ServiceName::new(name).map_err(|e| iox("name", name, e))?;
    node.service_builder(&sn)
        .event()
        .open_or_create()
        .map_err(|e| iox("open_or_create event", name, e))
}

const A2B: &str = "hfpc-bench/bare/a2b";
const B2A: &str = "hfpc-bench/bare/b2a";

fn bare_plant(node: &IoxNode, spec: &PeerSpec, sched: Sched<'_>) -> Result<Vec<u64>, BenchError> {
    let a2b = bare_service::<Request>(node, A2B)?;
    let b2a = bare_service::<Reply>(node, B2A)?;
    let a2b_ev = bare_event(node, A2B)?;
    let b2a_ev = bare_event(node, B2A)?;
    let publisher = a2b
        .publisher_builder()
        .create()
        .map_err(|e| iox("create publisher", A2B, e))?;
    let subscriber = b2a
        .subscriber_builder()
        .create()
        .map_err(|e| iox("create subscriber", B2A, e))?;
    let notifier = a2b_ev
        .notifier_builder()
        .create()
        .map_err(|e| iox("create notifier", A2B, e))?;
    let listener = b2a_ev
        .listener_builder()
        .create()
        .map_err(|e| iox("create listener", B2A, e))?;
    crate::rt::sched::apply(sched.0, "bench-plant", sched.1);
    let start = monotonic_ns();
    while b2a.dynamic_config().number_of_publishers() == 0 {
        if monotonic_ns() - start > PEER_TIMEOUT_NS {
            return Err(timeout("no controller side"));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut request: Request = [0; REQUEST_BYTES];
    let total = spec.warmup + spec.round_trips;
    let mut out = Vec::with_capacity(spec.round_trips as usize);
    let mut grid =
        (spec.period_ns > 0).then(|| PeriodicTimer::starting_in(20_000_000, spec.period_ns));
    for k in 0..total {
        if let Some(g) = grid.as_mut() {
            g.wait();
        }
        let seq = k + 1;
        request[8..].fill((k % 251) as u8);
        let t0 = monotonic_ns();
        request[..8].copy_from_slice(&seq.to_le_bytes());
        publisher
            .send_copy(request)
            .map_err(|e| iox("send", A2B, e))?;
        notifier.notify().map_err(|e| iox("notify", A2B, e))?;
        loop {
            match subscriber.receive().map_err(|e| iox("receive", B2A, e))? {
                Some(s) if s.payload()[..8] == seq.to_le_bytes() => break,
                Some(_) => {}
                None => {
                    if monotonic_ns() - t0 > PEER_TIMEOUT_NS {
                        return Err(timeout("no reply"));
                    }
                    listener
                        .timed_wait(|_| {}, POLL)
                        .map_err(|e| iox("timed_wait", B2A, e))?;
                }
            }
        }
        let t1 = monotonic_ns();
        if k >= spec.warmup {
            out.push(t1 - t0);
        }
    }
    Ok(out)
}

fn bare_controller(node: &IoxNode, total: u64, sched: Sched<'_>) -> Result<(), BenchError> {
    let a2b = bare_service::<Request>(node, A2B)?;
    let b2a = bare_service::<Reply>(node, B2A)?;
    let a2b_ev = bare_event(node, A2B)?;
    let b2a_ev = bare_event(node, B2A)?;
    let subscriber = a2b
        .subscriber_builder()
        .create()
        .map_err(|e| iox("create subscriber", A2B, e))?;
    let listener = a2b_ev
        .listener_builder()
        .create()
        .map_err(|e| iox("create listener", A2B, e))?;
    let publisher = b2a
        .publisher_builder()
        .create()
        .map_err(|e| iox("create publisher", B2A, e))?;
    let notifier = b2a_ev
        .notifier_builder()
        .create()
        .map_err(|e| iox("create notifier", B2A, e))?;
    crate::rt::sched::apply(sched.0, "bench-controller", sched.1);
    let mut reply: Reply = [0; REPLY_BYTES];
    let mut served = 0;
    let mut last_activity = monotonic_ns();
    while served < total {
        listener
            .timed_wait(|_| {}, POLL)
            .map_err(|e| iox("timed_wait", A2B, e))?;
        let mut got = false;
        while let Some(s) = subscriber.receive().map_err(|e| iox("receive", A2B, e))? {
            reply[..8].copy_from_slice(&s.payload()[..8]);
            reply[8] = s.payload()[8];
            publisher
                .send_copy(reply)
                .map_err(|e| iox("send", B2A, e))?;
            notifier.notify().map_err(|e| iox("notify", B2A, e))?;
            served += 1;
            got = true;
        }
        if got {
            last_activity = monotonic_ns();
        } else if monotonic_ns() - last_activity > PEER_TIMEOUT_NS {
            return Err(timeout("no request"));
        }
    }
    Ok(())
}

/// Sizes of a bus benchmark.
#[derive(Debug, Clone)]
pub struct BusSpec {
    /// Timed round trips per variant (split over the runs).
    pub round_trips: u64,
    /// Interleaved runs per variant.
    pub runs: u32,
    /// Warm-up round trips per run.
    pub warmup: u64,
    /// 0 = back to back, else paced (ns).
    pub period_ns: u64,
}

fn spawn_peer(
    c: &Common,
    variant: Variant,
    side: Side,
    prefix: &str,
    round_trips: u64,
    spec: &BusSpec,
) -> Result<std::process::Child, BenchError> {
    let mut cmd = Command::new(exe()?);
    cmd.args(["bench", "peer", "--config"]).arg(&c.config);
    for s in &c.sets {
        cmd.arg("--set").arg(s);
    }
    cmd.args(["--variant", variant.name(), "--side", side_name(side)])
        .args(["--prefix", prefix])
        .arg("--round-trips")
        .arg(round_trips.to_string())
        .arg("--warmup")
        .arg(spec.warmup.to_string())
        .arg("--period-ns")
        .arg(spec.period_ns.to_string())
        .stdin(Stdio::null())
        .stdout(if side == Side::Plant {
            Stdio::piped()
        } else {
            Stdio::null()
        });
    cmd.spawn()
        .map_err(|e| BenchError::Child(format!("cannot start a bus peer: {e}")))
}

/// One run of one variant: two processes; returns the round trips (ns).
fn run_pair(
    c: &Common,
    variant: Variant,
    round_trips: u64,
    spec: &BusSpec,
) -> Result<Vec<u64>, BenchError> {
    let prefix = unique_prefix(&format!("bus{}", variant.name()));
    let mut ctrl = spawn_peer(c, variant, Side::Controller, &prefix, round_trips, spec)?;
    let plant = match spawn_peer(c, variant, Side::Plant, &prefix, round_trips, spec) {
        Ok(p) => p,
        Err(e) => {
            let _ = ctrl.kill();
            let _ = ctrl.wait();
            return Err(e);
        }
    };
    let out = plant
        .wait_with_output()
        .map_err(|e| BenchError::Child(format!("bus peer: {e}")));
    let ctrl_status = ctrl.wait();
    let out = out?;
    if !out.status.success() {
        return Err(BenchError::Child(format!(
            "{} plant-side peer failed ({})",
            variant.name(),
            out.status
        )));
    }
    match ctrl_status {
        Ok(s) if s.success() => {}
        other => {
            return Err(BenchError::Child(format!(
                "{} controller-side peer failed ({other:?})",
                variant.name()
            )))
        }
    }
    let v = parse_child_json("bus peer", &out.stdout)?;
    let rt: Vec<u64> = serde_json::from_value(v["round_trip_ns"].clone())
        .map_err(|e| BenchError::Child(format!("bus peer output: {e}")))?;
    if rt.len() as u64 != round_trips {
        return Err(BenchError::Child(format!(
            "bus peer timed {} round trips, expected {round_trips}",
            rt.len()
        )));
    }
    Ok(rt)
}

/// Run the bus benchmark.
pub fn run(c: &Common, spec: &BusSpec) -> Result<Report, BenchError> {
    let cfg = c.load(&[])?;
    let mut machine = Machine::start();
    let runs = spec.runs.max(1);
    let per_run = (spec.round_trips / u64::from(runs)).max(1);
    let mut hist = [LatencyHistogram::new(), LatencyHistogram::new()];
    let mut per_run_p50 = [Vec::new(), Vec::new()];
    let mut per_run_p99 = [Vec::new(), Vec::new()];
    for r in 0..runs {
        // Alternate the order so that a drift of the machine hits both variants alike.
        let order = if r % 2 == 0 {
            [Variant::Bare, Variant::Hfpc]
        } else {
            [Variant::Hfpc, Variant::Bare]
        };
        for v in order {
            let i = v as usize;
            let rt = run_pair(c, v, per_run, spec)?;
            let mut h = LatencyHistogram::new();
            for &x in &rt {
                h.record(x);
                hist[i].record(x);
            }
            let d = Dist::of(&h);
            per_run_p50[i].push(d.p50 as f64);
            per_run_p99[i].push(d.p99 as f64);
        }
    }
    machine.finish();
    let hfpc = Dist::of(&hist[Variant::Hfpc as usize]);
    let bare = Dist::of(&hist[Variant::Bare as usize]);
    let r50 = ratio(hfpc.p50 as f64, bare.p50 as f64);
    let r99 = ratio(hfpc.p99 as f64, bare.p99 as f64);
    let per_run_ratio_p50: Vec<Option<f64>> = per_run_p50[0]
        .iter()
        .zip(&per_run_p50[1])
        .map(|(h, b)| ratio(*h, *b))
        .collect();
    let med_run_ratio = median(
        &per_run_ratio_p50
            .iter()
            .flatten()
            .copied()
            .collect::<Vec<_>>(),
    );
    const GOAL: f64 = 1.3;
    let json = serde_json::json!({
        "bench": "bus",
        "quick": c.quick,
        "machine": machine,
        "request_bytes": REQUEST_BYTES,
        "reply_bytes": REPLY_BYTES,
        "runs": runs,
        "round_trips_per_run": per_run,
        "warmup_per_run": spec.warmup,
        "period_ns": spec.period_ns,
        "sched": {
            "plant_side": super::sched_json(&cfg.runtime.plant),
            "controller_side": super::sched_json(&cfg.runtime.controller),
        },
        "hfpc": hfpc,
        "bare": bare,
        "ratio_p50": r50,
        "ratio_p99": r99,
        "per_run_ratio_p50": per_run_ratio_p50,
        "median_per_run_ratio_p50": med_run_ratio,
        "goal_ratio_max": GOAL,
        "meets_goal_p50": r50.map(|r| r <= GOAL),
        "meets_goal_p99": r99.map(|r| r <= GOAL),
    });
    let mut t = String::new();
    t.push_str(&format!(
        "hfpc bench bus: plant→controller→plant round trip, {runs} interleaved runs × {per_run} round trips per variant{}\n",
        if spec.period_ns > 0 {
            format!(", one per {} µs", spec.period_ns / 1000)
        } else {
            ", back to back".into()
        }
    ));
    t.push_str(&format!(
        "  payload {REQUEST_BYTES} B out (JointState + ForceSensor), {REPLY_BYTES} B back (MotorCommand); event wakeups on both sides\n"
    ));
    t.push_str(&format!(
        "  {:<16}{:>14}{:>16}{:>10}{:>8}\n",
        "round trip", "hfpc bus", "bare iceoryx2", "ratio", "goal"
    ));
    for (name, h, b, r) in [
        ("p50", hfpc.p50, bare.p50, r50),
        ("p99", hfpc.p99, bare.p99, r99),
        (
            "p99.9",
            hfpc.p999,
            bare.p999,
            ratio(hfpc.p999 as f64, bare.p999 as f64),
        ),
        (
            "max",
            hfpc.max,
            bare.max,
            ratio(hfpc.max as f64, bare.max as f64),
        ),
    ] {
        let goal = if name == "p50" || name == "p99" {
            format!("≤ {GOAL}")
        } else {
            String::new()
        };
        t.push_str(&format!(
            "  {:<16}{:>14}{:>16}{:>10}{:>8}\n",
            name,
            us(h as f64),
            us(b as f64),
            fmt_ratio(r),
            goal
        ));
    }
    t.push_str(&format!(
        "  median of the per-run p50 ratios: {med_run_ratio:.2}×\n  {}\n",
        machine.line()
    ));
    Ok(Report { json, text: t })
}
