//! The bus overhead. One plant→controller→plant round trip through hfpc's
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
//! Both variants open their ports on hfpc's service type (`hfpc_bus::PooledIpc`), so the
//! difference is hfpc's message path, not the process-local handles.
//!
//! The round trip is timed on the plant side (publish → valid answer received). Both peer
//! processes hold the ports of both variants and alternate between them in short blocks
//! (ABBA order), so a phase of the shared machine hits both variants alike; each run starts a
//! fresh pair of processes.

use super::{
    exe, fmt_ratio, init_child_logging, median, parse_child_json, ratio, unique_prefix, us,
    BenchError, Common, Dist, Machine, Report,
};
use core::mem::size_of;
use core::time::Duration;
use hfpc_bus::*;
use hfpc_config::Config;
use hfpc_rt::{monotonic_ns, s_to_ns, LatencyHistogram, PeriodicTimer, TimerFd};
use iceoryx2::prelude::{
    CallbackProgression, PortFactory, ServiceName, SignalHandlingMode, WaitSet, WaitSetBuilder,
    WaitSetGuard, ZeroCopySend,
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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// hfpc's services, QoS, WaitSet, validation.
    Hfpc = 0,
    /// Bare iceoryx2 ping-pong of the same sizes, the controller side waiting in a WaitSet
    /// (the wakeup mechanism of `hfpc-controller`): the baseline.
    BareWaitSet = 1,
    /// Bare ping-pong, the controller side blocking on the listener itself (as iceoryx2's own
    /// event benchmark).
    Bare = 2,
}

/// All variants, in output order.
pub const VARIANTS: [Variant; 3] = [Variant::Hfpc, Variant::BareWaitSet, Variant::Bare];

impl Variant {
    /// Key in the output.
    pub fn key(self) -> &'static str {
        match self {
            Variant::Hfpc => "hfpc",
            Variant::BareWaitSet => "bare_waitset",
            Variant::Bare => "bare",
        }
    }
}

/// Which end of the round trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Sends the samples, times the round trips.
    Plant,
    /// Answers.
    Controller,
}

impl std::str::FromStr for Side {
    type Err = String;
    fn from_str(s: &str) -> Result<Side, String> {
        match s {
            "plant" => Ok(Side::Plant),
            "controller" => Ok(Side::Controller),
            _ => Err(format!("`{s}` is not a side (plant | controller)")),
        }
    }
}

/// One peer process of a run. Both peers hold the ports of both variants and follow the same
/// schedule: warm-up blocks, then `rounds` rounds of one block of each variant, the order
/// rotating from round to round, so that every variant sees the same machine state.
#[derive(Debug, Clone)]
pub struct PeerSpec {
    /// End.
    pub side: Side,
    /// iceoryx2 prefix of the run.
    pub prefix: String,
    /// Round trips per block.
    pub block: u64,
    /// Rounds (each: one timed block per variant).
    pub rounds: u64,
    /// Warm-up round trips per variant (not timed).
    pub warmup: u64,
    /// 0 = back to back; else one round trip per period on an absolute grid (ns).
    pub period_ns: u64,
}

impl PeerSpec {
    /// The schedule: (variant, round trips, timed) in order.
    fn schedule(&self) -> Vec<(Variant, u64, bool)> {
        let mut v: Vec<_> = VARIANTS.iter().map(|&x| (x, self.warmup, false)).collect();
        for r in 0..self.rounds as usize {
            // Rotate the order from round to round (a drift hits every variant alike).
            for i in 0..VARIANTS.len() {
                v.push((VARIANTS[(i + r) % VARIANTS.len()], self.block, true));
            }
        }
        v
    }
}

pub(crate) fn iox(op: &'static str, service: &str, e: impl core::fmt::Debug) -> BenchError {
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

/// Entry point of `hfpc bench peer`: the plant side prints
/// `{"hfpc": [round trip ns …], "bare": […]}`.
pub fn child_main(cfg: &Config, spec: &PeerSpec) -> Result<(), BenchError> {
    init_child_logging();
    let node = create_node(
        &format!("hfpc-bench-{}", side_name(spec.side)),
        Some(spec.prefix.as_str()),
    )?;
    match spec.side {
        Side::Plant => {
            let mut hfpc = HfpcPlant::new(cfg, &node)?;
            let mut bare = BarePlant::new(&node)?;
            hfpc_rt::sched::apply(&cfg.runtime.plant, "bench-plant", "runtime.plant");
            hfpc.wait_for_peer()?;
            bare.wait_for_peer()?;
            let mut out = [Vec::new(), Vec::new(), Vec::new()];
            let mut grid = (spec.period_ns > 0)
                .then(|| PeriodicTimer::starting_in(20_000_000, spec.period_ns));
            for (variant, n, timed) in spec.schedule() {
                for _ in 0..n {
                    if let Some(g) = grid.as_mut() {
                        g.wait();
                    }
                    let rt = match variant {
                        Variant::Hfpc => hfpc.round_trip()?,
                        Variant::Bare | Variant::BareWaitSet => bare.round_trip()?,
                    };
                    if timed {
                        out[variant as usize].push(rt);
                    }
                }
            }
            let line = serde_json::to_string(&serde_json::json!({
                "hfpc": out[Variant::Hfpc as usize],
                "bare_waitset": out[Variant::BareWaitSet as usize],
                "bare": out[Variant::Bare as usize],
            }))
            .map_err(|e| BenchError::Io(e.to_string()))?;
            println!("{line}");
            Ok(())
        }
        Side::Controller => {
            let hfpc = HfpcController::new(cfg, &node)?;
            let bare = BareController::new(&node)?;
            let waitset = WaitSetBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<PooledIpc>()
                .map_err(|e| iox("create", "WaitSet", e))?;
            let wakeups = Wakeups {
                sample: waitset
                    .attach_notification(&hfpc.sample_listener)
                    .map_err(|e| iox("attach", "WaitSet", e))?,
                timer: waitset
                    .attach_notification(&hfpc.deadline_timer)
                    .map_err(|e| iox("attach", "WaitSet", e))?,
                waitset: &waitset,
            };
            let bare_waitset = WaitSetBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<PooledIpc>()
                .map_err(|e| iox("create", "WaitSet", e))?;
            let bare_guard = bare_waitset
                .attach_notification(&bare.listener)
                .map_err(|e| iox("attach", "WaitSet", e))?;
            hfpc_rt::sched::apply(
                &cfg.runtime.controller,
                "bench-controller",
                "runtime.controller",
            );
            let mut st = ControllerState::default();
            for (variant, n, _) in spec.schedule() {
                match variant {
                    Variant::Hfpc => hfpc.serve(&mut st, &wakeups, n)?,
                    Variant::Bare => {
                        for _ in 0..n {
                            bare.serve_one()?;
                        }
                    }
                    Variant::BareWaitSet => {
                        for _ in 0..n {
                            bare.serve_one_waitset(&bare_waitset, &bare_guard)?;
                        }
                    }
                }
            }
            Ok(())
        }
    }
}

fn side_name(s: Side) -> &'static str {
    match s {
        Side::Plant => "plant",
        Side::Controller => "controller",
    }
}

/// The plant end of hfpc's message path (as `hfpc-plant` in lockstep).
struct HfpcPlant {
    js_pub: Pub<JointState>,
    fs_pub: Pub<ForceSensor>,
    notifier: Notifier,
    cmd_service: PubSub<MotorCommand>,
    cmd_sub: Sub<MotorCommand>,
    cmd_listener: Listener,
    limits: Limits,
    n: usize,
    period_s: f64,
    js: JointState,
    fs: ForceSensor,
    k: u64,
}

impl HfpcPlant {
    fn new(cfg: &Config, node: &IoxNode) -> Result<Self, BenchError> {
        let names = ServiceNames::new(&cfg.runtime.service_root);
        let js_service = open_latest::<JointState>(node, &names.joint_state())?;
        let fs_service = open_latest::<ForceSensor>(node, &names.force_sensor())?;
        let js_event = open_event(node, &names.joint_state())?;
        let cmd_service = open_latest::<MotorCommand>(node, &names.motor_command())?;
        let cmd_event = open_event(node, &names.motor_command())?;
        let limits = cfg.bus_limits();
        let n = (limits.n_joints as usize).min(MAX_JOINTS);
        let mut js = JointState::zeroed();
        let mut fs = ForceSensor::zeroed();
        js.n_joints = n as u32;
        fs.normal_force_n = 10.0;
        fs.in_contact = 1;
        Ok(HfpcPlant {
            js_pub: create_publisher(&js_service, Role::Plant)?,
            fs_pub: create_publisher(&fs_service, Role::Plant)?,
            notifier: create_notifier(&js_event)?,
            cmd_sub: create_subscriber(&cmd_service)?,
            cmd_listener: create_listener(&cmd_event)?,
            cmd_service,
            limits,
            n,
            period_s: cfg.controller.period_s,
            js,
            fs,
            k: 0,
        })
    }

    fn wait_for_peer(&self) -> Result<(), BenchError> {
        let start = monotonic_ns();
        while self.cmd_service.dynamic_config().number_of_publishers() == 0 {
            if monotonic_ns() - start > PEER_TIMEOUT_NS {
                return Err(timeout("no controller side"));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }

    fn round_trip(&mut self) -> Result<u64, BenchError> {
        let k = self.k;
        self.k += 1;
        let seq = k + 1;
        for j in 0..self.n {
            let x = 1e-3 * ((k + j as u64) % 1000) as f64;
            self.js.q[j] = x;
            self.js.qd[j] = -x;
            self.js.current_a[j] = 0.1 * x;
        }
        let t0 = monotonic_ns();
        let h = Header {
            seq,
            stamp_ns: t0,
            sim_time_s: k as f64 * self.period_s,
            sent_ns: t0,
        };
        self.js.header = h;
        self.fs.header = h;
        publish(&self.fs_pub, self.fs)?;
        publish(&self.js_pub, self.js)?;
        notify(&self.notifier)?;
        loop {
            let mut latest = None;
            take_latest(&self.cmd_sub, &mut latest)?;
            if let Some(c) = latest {
                c.validate(&self.limits)
                    .map_err(|r| BenchError::Child(format!("refused command: {r}")))?;
                if c.answers_seq == seq {
                    break;
                }
            }
            if monotonic_ns() - t0 > PEER_TIMEOUT_NS {
                return Err(timeout("no command"));
            }
            wait_event(&self.cmd_listener, POLL)?;
        }
        Ok(monotonic_ns() - t0)
    }
}

/// The controller end of hfpc's message path (as `hfpc-controller`, without the control law):
/// the ports (borrowed by the WaitSet's guards for the whole run) …
struct HfpcController {
    js_sub: Sub<JointState>,
    fs_sub: Sub<ForceSensor>,
    sample_listener: Listener,
    est_sub: Sub<ParameterEstimate>,
    cmd_pub: Pub<MotorCommand>,
    cmd_notifier: Notifier,
    deadline_timer: TimerFd,
    limits: Limits,
    n: usize,
    period_ns: u64,
}

/// … and its state.
#[derive(Default)]
struct ControllerState {
    cmd: Option<MotorCommand>,
    latest_js: Option<JointState>,
    latest_fs: Option<ForceSensor>,
    latest_est: Option<ParameterEstimate>,
    last_seq: u64,
    cmd_seq: u64,
}

/// The controller's WaitSet with the sample listener and the deadline timer attached.
struct Wakeups<'w, 'a> {
    waitset: &'w WaitSet<PooledIpc>,
    sample: WaitSetGuard<'w, 'a, PooledIpc>,
    timer: WaitSetGuard<'w, 'a, PooledIpc>,
}

impl HfpcController {
    fn new(cfg: &Config, node: &IoxNode) -> Result<Self, BenchError> {
        let names = ServiceNames::new(&cfg.runtime.service_root);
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
        let limits = cfg.bus_limits();
        let n = (limits.n_joints as usize).min(MAX_JOINTS);
        Ok(HfpcController {
            js_sub,
            fs_sub,
            sample_listener,
            est_sub,
            cmd_pub,
            cmd_notifier,
            deadline_timer,
            limits,
            n,
            period_ns: s_to_ns(cfg.controller.period_s),
        })
    }

    /// Answer the next `count` samples.
    fn serve(
        &self,
        st: &mut ControllerState,
        w: &Wakeups<'_, '_>,
        count: u64,
    ) -> Result<(), BenchError> {
        let mut served = 0;
        let mut last_activity = monotonic_ns();
        while served < count {
            let mut sample_event = false;
            let mut timer_event = false;
            w.waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        if id.has_event_from(&w.sample) {
                            sample_event = true;
                        }
                        if id.has_event_from(&w.timer) {
                            timer_event = true;
                        }
                        CallbackProgression::Continue
                    },
                    POLL,
                )
                .map_err(|e| iox("wait", "WaitSet", e))?;
            if timer_event {
                self.deadline_timer.drain();
            }
            if sample_event {
                drain(&self.sample_listener)?;
            }
            take_latest(&self.js_sub, &mut st.latest_js)?;
            let last_seq = st.last_seq;
            let Some(j) = st.latest_js.filter(|j| j.header.seq > last_seq) else {
                if monotonic_ns() - last_activity > PEER_TIMEOUT_NS {
                    return Err(timeout("no sample"));
                }
                continue;
            };
            let mut matched = false;
            for _ in 0..100 {
                take_latest(&self.fs_sub, &mut st.latest_fs)?;
                match st.latest_fs.map(|f| f.header.seq) {
                    Some(s) if s == j.header.seq => {
                        matched = true;
                        break;
                    }
                    Some(s) if s > j.header.seq => break,
                    _ => std::thread::yield_now(),
                }
            }
            let (Some(fs), true) = (st.latest_fs, matched) else {
                return Err(BenchError::Child(format!(
                    "no force sample for joint state {}",
                    j.header.seq
                )));
            };
            j.validate(&self.limits)
                .and_then(|_| fs.validate(&self.limits))
                .map_err(|r| BenchError::Child(format!("refused sample: {r}")))?;
            take_latest(&self.est_sub, &mut st.latest_est)?;
            st.last_seq = j.header.seq;
            last_activity = monotonic_ns();
            st.cmd_seq += 1;
            let n = self.n;
            let cmd = st.cmd.get_or_insert_with(MotorCommand::zeroed);
            cmd.n_joints = n as u32;
            cmd.enable = 1;
            for k in 0..n {
                cmd.voltage_v[k] = -2.0 * j.q[k] - 0.1 * j.qd[k];
            }
            let now = monotonic_ns();
            cmd.header = Header {
                seq: st.cmd_seq,
                stamp_ns: j.header.stamp_ns,
                sim_time_s: j.header.sim_time_s,
                sent_ns: now,
            };
            cmd.answers_seq = j.header.seq;
            publish(&self.cmd_pub, *cmd)?;
            notify(&self.cmd_notifier)?;
            self.deadline_timer
                .arm_at(j.header.stamp_ns + self.period_ns + self.period_ns / 2)
                .map_err(|e| BenchError::Io(e.to_string()))?;
            served += 1;
        }
        Ok(())
    }
}

pub(crate) type Request = [u8; REQUEST_BYTES];
pub(crate) type Reply = [u8; REPLY_BYTES];

pub(crate) fn bare_service<T: core::fmt::Debug + ZeroCopySend + Copy + 'static>(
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

pub(crate) fn bare_event(node: &IoxNode, name: &str) -> Result<Event, BenchError> {
    let sn = ServiceName::new(name).map_err(|e| iox("name", name, e))?;
    node.service_builder(&sn)
        .event()
        .open_or_create()
        .map_err(|e| iox("open_or_create event", name, e))
}

const A2B: &str = "hfpc-bench/bare/a2b";
const B2A: &str = "hfpc-bench/bare/b2a";

/// The plant end of the bare ping-pong.
struct BarePlant {
    b2a: PubSub<Reply>,
    publisher: Pub<Request>,
    subscriber: Sub<Reply>,
    notifier: Notifier,
    listener: Listener,
    request: Request,
    k: u64,
}

impl BarePlant {
    fn new(node: &IoxNode) -> Result<Self, BenchError> {
        let a2b = bare_service::<Request>(node, A2B)?;
        let b2a = bare_service::<Reply>(node, B2A)?;
        let a2b_ev = bare_event(node, A2B)?;
        let b2a_ev = bare_event(node, B2A)?;
        Ok(BarePlant {
            publisher: a2b
                .publisher_builder()
                .create()
                .map_err(|e| iox("create publisher", A2B, e))?,
            subscriber: b2a
                .subscriber_builder()
                .create()
                .map_err(|e| iox("create subscriber", B2A, e))?,
            notifier: a2b_ev
                .notifier_builder()
                .create()
                .map_err(|e| iox("create notifier", A2B, e))?,
            listener: b2a_ev
                .listener_builder()
                .create()
                .map_err(|e| iox("create listener", B2A, e))?,
            b2a,
            request: [0; REQUEST_BYTES],
            k: 0,
        })
    }

    fn wait_for_peer(&self) -> Result<(), BenchError> {
        let start = monotonic_ns();
        while self.b2a.dynamic_config().number_of_publishers() == 0 {
            if monotonic_ns() - start > PEER_TIMEOUT_NS {
                return Err(timeout("no controller side"));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }

    fn round_trip(&mut self) -> Result<u64, BenchError> {
        let k = self.k;
        self.k += 1;
        let seq = k + 1;
        self.request[8..].fill((k % 251) as u8);
        let t0 = monotonic_ns();
        self.request[..8].copy_from_slice(&seq.to_le_bytes());
        self.publisher
            .send_copy(self.request)
            .map_err(|e| iox("send", A2B, e))?;
        self.notifier.notify().map_err(|e| iox("notify", A2B, e))?;
        loop {
            match self
                .subscriber
                .receive()
                .map_err(|e| iox("receive", B2A, e))?
            {
                Some(s) if s.payload()[..8] == seq.to_le_bytes() => break,
                Some(_) => {}
                None => {
                    if monotonic_ns() - t0 > PEER_TIMEOUT_NS {
                        return Err(timeout("no reply"));
                    }
                    self.listener
                        .timed_wait(|_| {}, POLL)
                        .map_err(|e| iox("timed_wait", B2A, e))?;
                }
            }
        }
        Ok(monotonic_ns() - t0)
    }
}

/// The controller end of the bare ping-pong.
struct BareController {
    subscriber: Sub<Request>,
    listener: Listener,
    publisher: Pub<Reply>,
    notifier: Notifier,
}

impl BareController {
    fn new(node: &IoxNode) -> Result<Self, BenchError> {
        let a2b = bare_service::<Request>(node, A2B)?;
        let b2a = bare_service::<Reply>(node, B2A)?;
        let a2b_ev = bare_event(node, A2B)?;
        let b2a_ev = bare_event(node, B2A)?;
        // Inputs first, then outputs (the plant side waits for the reply publisher).
        let subscriber = a2b
            .subscriber_builder()
            .create()
            .map_err(|e| iox("create subscriber", A2B, e))?;
        let listener = a2b_ev
            .listener_builder()
            .create()
            .map_err(|e| iox("create listener", A2B, e))?;
        Ok(BareController {
            subscriber,
            listener,
            publisher: b2a
                .publisher_builder()
                .create()
                .map_err(|e| iox("create publisher", B2A, e))?,
            notifier: b2a_ev
                .notifier_builder()
                .create()
                .map_err(|e| iox("create notifier", B2A, e))?,
        })
    }

    /// Answer a pending request, if there is one.
    fn answer(&self) -> Result<bool, BenchError> {
        let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| iox("receive", A2B, e))?
        else {
            return Ok(false);
        };
        let mut reply: Reply = [0; REPLY_BYTES];
        reply[..8].copy_from_slice(&s.payload()[..8]);
        reply[8] = s.payload()[8];
        self.publisher
            .send_copy(reply)
            .map_err(|e| iox("send", B2A, e))?;
        self.notifier.notify().map_err(|e| iox("notify", B2A, e))?;
        Ok(true)
    }

    /// Wait for the next request (blocking on the listener) and answer it.
    fn serve_one(&self) -> Result<(), BenchError> {
        let start = monotonic_ns();
        loop {
            if self.answer()? {
                return Ok(());
            }
            if monotonic_ns() - start > PEER_TIMEOUT_NS {
                return Err(timeout("no request"));
            }
            self.listener
                .timed_wait(|_| {}, POLL)
                .map_err(|e| iox("timed_wait", A2B, e))?;
        }
    }

    /// Wait for the next request in a WaitSet (then drain the listener) and answer it.
    fn serve_one_waitset(
        &self,
        waitset: &WaitSet<PooledIpc>,
        guard: &WaitSetGuard<'_, '_, PooledIpc>,
    ) -> Result<(), BenchError> {
        let start = monotonic_ns();
        loop {
            let mut event = false;
            waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        if id.has_event_from(guard) {
                            event = true;
                        }
                        CallbackProgression::Continue
                    },
                    POLL,
                )
                .map_err(|e| iox("wait", "WaitSet", e))?;
            if event {
                drain(&self.listener)?;
            }
            if self.answer()? {
                return Ok(());
            }
            if monotonic_ns() - start > PEER_TIMEOUT_NS {
                return Err(timeout("no request"));
            }
        }
    }
}

/// Sizes of a bus benchmark.
#[derive(Debug, Clone)]
pub struct BusSpec {
    /// Timed round trips per variant (split over the runs and blocks).
    pub round_trips: u64,
    /// Runs: a fresh pair of peer processes each.
    pub runs: u32,
    /// Round trips per block (the variants alternate block by block).
    pub block: u64,
    /// Warm-up round trips per variant and run.
    pub warmup: u64,
    /// 0 = back to back, else paced (ns).
    pub period_ns: u64,
}

fn spawn_peer(
    c: &Common,
    side: Side,
    prefix: &str,
    rounds: u64,
    spec: &BusSpec,
) -> Result<std::process::Child, BenchError> {
    let mut cmd = Command::new(exe()?);
    cmd.args(["bench", "peer", "--config"]).arg(&c.config);
    for s in &c.sets {
        cmd.arg("--set").arg(s);
    }
    cmd.args(["--side", side_name(side), "--prefix", prefix])
        .arg("--block")
        .arg(spec.block.to_string())
        .arg("--rounds")
        .arg(rounds.to_string())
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

/// One run: a pair of peer processes; returns the round trips (ns) per variant
/// ([`VARIANTS`] order).
fn run_pair(c: &Common, rounds: u64, spec: &BusSpec) -> Result<Vec<Vec<u64>>, BenchError> {
    let prefix = unique_prefix("bus");
    let mut ctrl = spawn_peer(c, Side::Controller, &prefix, rounds, spec)?;
    let plant = match spawn_peer(c, Side::Plant, &prefix, rounds, spec) {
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
            "plant-side bus peer failed ({})",
            out.status
        )));
    }
    match ctrl_status {
        Ok(s) if s.success() => {}
        other => {
            return Err(BenchError::Child(format!(
                "controller-side bus peer failed ({other:?})"
            )))
        }
    }
    let v = parse_child_json("bus peer", &out.stdout)?;
    let get = |k: &str| -> Result<Vec<u64>, BenchError> {
        let rt: Vec<u64> = serde_json::from_value(v[k].clone())
            .map_err(|e| BenchError::Child(format!("bus peer output: {e}")))?;
        if rt.len() as u64 != rounds * spec.block {
            return Err(BenchError::Child(format!(
                "bus peer timed {} {k} round trips, expected {}",
                rt.len(),
                rounds * spec.block
            )));
        }
        Ok(rt)
    };
    VARIANTS.iter().map(|v| get(v.key())).collect()
}

/// Run the bus benchmark.
pub fn run(c: &Common, spec: &BusSpec) -> Result<Report, BenchError> {
    let cfg = c.load(&[])?;
    let mut machine = Machine::start();
    let runs = spec.runs.max(1);
    let block = spec.block.max(1);
    let spec = &BusSpec {
        block,
        ..spec.clone()
    };
    let rounds = (spec.round_trips / u64::from(runs) / block).max(1);
    let per_run = rounds * block;
    let nv = VARIANTS.len();
    let mut hist: Vec<LatencyHistogram> = (0..nv).map(|_| LatencyHistogram::new()).collect();
    let mut runs_dist: Vec<Vec<Dist>> = vec![Vec::new(); nv];
    for _ in 0..runs {
        let all = run_pair(c, rounds, spec)?;
        for (i, rt) in all.iter().enumerate() {
            let mut h = LatencyHistogram::new();
            for &x in rt {
                h.record(x);
                hist[i].record(x);
            }
            runs_dist[i].push(Dist::of(&h));
        }
    }
    machine.finish();
    let d: Vec<Dist> = hist.iter().map(Dist::of).collect();
    let (hfpc, base, bare) = (d[0], d[1], d[2]);
    let r = |a: u64, b: u64| ratio(a as f64, b as f64);
    let (r50, r99) = (r(hfpc.p50, base.p50), r(hfpc.p99, base.p99));
    let per_run_ratio = |q: fn(&Dist) -> u64| -> Vec<Option<f64>> {
        runs_dist[0]
            .iter()
            .zip(&runs_dist[1])
            .map(|(h, b)| r(q(h), q(b)))
            .collect()
    };
    let pr50 = per_run_ratio(|d| d.p50);
    let pr99 = per_run_ratio(|d| d.p99);
    let med = |v: &[Option<f64>]| median(&v.iter().flatten().copied().collect::<Vec<_>>());
    const GOAL: f64 = 1.3;
    let json = serde_json::json!({
        "bench": "bus",
        "quick": c.quick,
        "machine": machine,
        "request_bytes": REQUEST_BYTES,
        "reply_bytes": REPLY_BYTES,
        "runs": runs,
        "round_trips_per_run": per_run,
        "block": block,
        "warmup_per_run": spec.warmup,
        "period_ns": spec.period_ns,
        "sched": {
            "plant_side": super::sched_json(&cfg.runtime.plant),
            "controller_side": super::sched_json(&cfg.runtime.controller),
        },
        "hfpc": hfpc,
        "bare_waitset": base,
        "bare": bare,
        "ratio_p50": r50,
        "ratio_p99": r99,
        "ratio_p50_vs_listener": r(hfpc.p50, bare.p50),
        "ratio_p99_vs_listener": r(hfpc.p99, bare.p99),
        "waitset_cost_ratio_p50": r(base.p50, bare.p50),
        "per_run_ratio_p50": pr50,
        "per_run_ratio_p99": pr99,
        "median_per_run_ratio_p50": med(&pr50),
        "median_per_run_ratio_p99": med(&pr99),
        "goal_ratio_max": GOAL,
        "meets_goal_p50": r50.map(|r| r <= GOAL),
        "meets_goal_p99": r99.map(|r| r <= GOAL),
    });
    let mut t = String::new();
    t.push_str(&format!(
        "hfpc bench bus: plant→controller→plant round trip, {runs} runs × {per_run} round trips per variant, \
         variants alternating in blocks of {block}{}\n",
        if spec.period_ns > 0 {
            format!(", one per {} µs", spec.period_ns / 1000)
        } else {
            ", back to back".into()
        }
    ));
    t.push_str(&format!(
        "  payload {REQUEST_BYTES} B out (JointState + ForceSensor), {REPLY_BYTES} B back (MotorCommand); iceoryx2 events both ways\n"
    ));
    t.push_str(&format!(
        "  {:<10}{:>12}{:>20}{:>10}{:>8}{:>20}\n",
        "round trip", "hfpc bus", "bare (WaitSet)", "ratio", "goal", "bare (listener)"
    ));
    for (name, q) in [
        ("p50", (|d: &Dist| d.p50) as fn(&Dist) -> u64),
        ("p99", |d| d.p99),
        ("p99.9", |d| d.p999),
        ("max", |d| d.max),
    ] {
        let goal = if name == "p50" || name == "p99" {
            format!("≤ {GOAL}")
        } else {
            String::new()
        };
        t.push_str(&format!(
            "  {:<10}{:>12}{:>20}{:>10}{:>8}{:>20}\n",
            name,
            us(q(&hfpc) as f64),
            us(q(&base) as f64),
            fmt_ratio(r(q(&hfpc), q(&base))),
            goal,
            us(q(&bare) as f64),
        ));
    }
    t.push_str(&format!(
        "  median of the per-run ratios: p50 {:.2}×, p99 {:.2}×; the baseline's WaitSet vs a listener wait: {} at p50\n  {}\n",
        med(&pr50),
        med(&pr99),
        fmt_ratio(r(base.p50, bare.p50)),
        machine.line()
    ));
    Ok(Report { json, text: t })
}
