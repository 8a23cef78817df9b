//! The live viewer: a Foxglove WebSocket server (the Foxglove SDK) fed from the bus.
//!
//! One thread subscribes to every service of the deployment, as the recorder does
//! (`hfpc_record::channels`, queues of [`RECORDER_BUFFER_DEPTH`]), drains them every
//! `poll_interval` (absolute-deadline sleep, never a busy poll) and hands each message to the
//! SDK: on its own channel as today's JSON + JSON Schema (encoded only while a client is
//! subscribed), and to the [`SceneStream`] whose well-known messages go out on the
//! `<root>/foxglove/*` channels. The SDK's server runs on its own tokio runtime. Nothing of
//! this runs in a real-time process: the viewer is a thread of `hfpc run` or the process
//! `hfpc view`, and the services only see one more subscriber per service.
//!
//! Log times: the simulated clock in lockstep (`header.stamp_ns`, ns since the start of the
//! run), the wall clock in real time (`header.stamp_ns` + CLOCK_REALTIME − CLOCK_MONOTONIC).

use super::scene::{Emitted, SceneRates, SceneStream, WellKnown};
use super::ViewError;
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle,
};
use hfpc_bus::{
    create_node, create_subscriber_with_buffer, open_latest, open_queue, AdaptationSignals,
    BusError, ForceSensor, JointState, MotorCommand, NodeDiagnostics, ParameterEstimate, PubSub,
    ServiceNames, Sub, RECORDER_BUFFER_DEPTH, SIGNALS_QUEUE_DEPTH,
};
use hfpc_record::{channels, BusMessage, BusRef, MessageKind};
use hfpc_rt::{monotonic_ns, sleep_until_ns};
use iceoryx2::prelude::PortFactory;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Which clock the log times are on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogClock {
    /// Lockstep: the simulated clock (`header.stamp_ns`).
    Simulated,
    /// Real time: the wall clock (CLOCK_REALTIME ns).
    Wall,
}

/// Options of a viewer.
#[derive(Debug, Clone)]
pub struct ViewerOptions {
    /// `runtime.service_root`.
    pub root: String,
    /// `runtime.iceoryx2_prefix`.
    pub prefix: Option<String>,
    /// Host to listen on (default 127.0.0.1).
    pub host: String,
    /// Port (default 8765; 0 = any free port, see [`Viewer::port`]).
    pub port: u16,
    /// Clock of the log times.
    pub clock: LogClock,
    /// Drain period (default 1 ms).
    pub poll_interval: Duration,
    /// Output rates of the scene.
    pub rates: SceneRates,
}

/// The default address of the viewer.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

impl ViewerOptions {
    /// Options for a root and prefix on [`DEFAULT_ADDR`].
    pub fn new(root: &str, prefix: Option<&str>, clock: LogClock) -> ViewerOptions {
        ViewerOptions {
            root: root.to_string(),
            prefix: prefix.map(str::to_string),
            host: "127.0.0.1".into(),
            port: 8765,
            clock,
            poll_interval: Duration::from_millis(1),
            rates: SceneRates::default(),
        }
    }

    /// Set host and port from `HOST:PORT` (or a bare `PORT`).
    pub fn with_addr(mut self, addr: &str) -> Result<ViewerOptions, ViewError> {
        let bad = |reason: &str| ViewError::Address {
            addr: addr.to_string(),
            reason: reason.to_string(),
        };
        let (host, port) = match addr.rsplit_once(':') {
            Some((h, p)) => (h.trim_matches(['[', ']']).to_string(), p),
            None => (self.host.clone(), addr),
        };
        if host.is_empty() {
            return Err(bad("no host"));
        }
        self.port = port
            .parse()
            .map_err(|_| bad("the port is not a number 0–65535"))?;
        self.host = host;
        Ok(self)
    }
}

/// What a viewer forwarded.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct ViewReport {
    /// Bus messages received, per topic.
    pub received: BTreeMap<String, u64>,
    /// Well-known messages made, per topic.
    pub made: BTreeMap<String, u64>,
    /// Joint states the scene could not use.
    pub refused: u64,
    /// Clients seen subscribing (all channels).
    pub subscriptions: u64,
}

#[derive(Default)]
struct Listener {
    subscriptions: AtomicU64,
    transforms_subscriptions: AtomicU64,
    transforms_topic: String,
}

impl ServerListener for Listener {
    fn on_subscribe(&self, _client: Client, channel: ChannelView) {
        self.subscriptions.fetch_add(1, Ordering::SeqCst);
        if channel.topic() == self.transforms_topic {
            self.transforms_subscriptions.fetch_add(1, Ordering::SeqCst);
        }
    }
}

/// A running viewer; [`Viewer::stop`] ends it.
pub struct Viewer {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<ViewReport, ViewError>>>,
    server: Option<WebSocketServerHandle>,
    listener: Arc<Listener>,
    port: u16,
    /// The SDK context: its channels close when it is dropped.
    _context: Arc<Context>,
}

impl std::fmt::Debug for Viewer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viewer").field("port", &self.port).finish()
    }
}

fn bus_channel(
    ctx: &Arc<Context>,
    topic: &str,
    schema_name: &str,
    schema: Vec<u8>,
) -> Result<Arc<RawChannel>, ViewError> {
    ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(schema_name, "jsonschema", schema))
        .build_raw()
        .map_err(|e| ViewError::Server {
            message: format!("channel {topic}: {e}"),
        })
}

impl Viewer {
    /// Open every service of the deployment, create the channels, start the server on
    /// `opts.host:opts.port`. Returns once the subscribers exist and the server listens.
    pub fn start(opts: ViewerOptions, scene: SceneStream) -> Result<Viewer, ViewError> {
        let names = ServiceNames::new(&opts.root);
        let specs = channels(&names);
        let ctx = Context::new();
        let mut bus = Vec::new();
        for s in &specs {
            let schema = serde_json::to_vec(&s.kind.json_schema()).unwrap_or_default();
            bus.push(bus_channel(&ctx, &s.service, s.kind.type_name(), schema)?);
        }
        let mut known = Vec::new();
        for k in WellKnown::ALL {
            known.push(bus_channel(
                &ctx,
                &k.topic(&opts.root),
                k.schema_name(),
                k.schema(),
            )?);
        }
        let listener = Arc::new(Listener {
            transforms_topic: WellKnown::Transforms.topic(&opts.root),
            ..Default::default()
        });
        let server = ctx
            .websocket_server()
            .name(format!("hfpc {}", names.root()))
            .bind(opts.host.clone(), opts.port)
            .message_backlog_size(16_384)
            .listener(listener.clone())
            .start_blocking()
            .map_err(|e| ViewError::Server {
                message: format!("listening on {}:{}: {e}", opts.host, opts.port),
            })?;
        let port = server.port();
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let thread = {
            let stop = stop.clone();
            let listener = listener.clone();
            std::thread::Builder::new()
                .name("hfpc-view".into())
                .spawn(move || {
                    view_loop(
                        &opts, &specs, bus, known, scene, &stop, &listener, &ready_tx,
                    )
                })
                .map_err(|e| ViewError::Server {
                    message: format!("viewer thread: {e}"),
                })?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = thread.join();
                server.stop().wait_blocking();
                return Err(e);
            }
            Err(_) => {
                let _ = thread.join();
                server.stop().wait_blocking();
                return Err(ViewError::Server {
                    message: "the viewer thread ended before it was ready".into(),
                });
            }
        }
        Ok(Viewer {
            stop,
            thread: Some(thread),
            server: Some(server),
            listener,
            port,
            _context: ctx,
        })
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Wait until a client subscribes to the link frames (or `timeout`); true if one did.
    pub fn wait_for_subscriber(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if self
                .listener
                .transforms_subscriptions
                .load(Ordering::SeqCst)
                > 0
            {
                return true;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        false
    }

    /// Drain once more, stop the server and report.
    pub fn stop(mut self) -> Result<ViewReport, ViewError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<ViewReport, ViewError> {
        self.stop.store(true, Ordering::SeqCst);
        let r = match self.thread.take().map(|h| h.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(ViewError::Server {
                message: "the viewer thread panicked".into(),
            }),
            None => Err(ViewError::Server {
                message: "already stopped".into(),
            }),
        };
        if let Some(s) = self.server.take() {
            // Waits for the clients' connections to close.
            s.stop().wait_blocking();
        }
        r
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.finish();
        }
    }
}

/// One subscribed service.
trait Tap {
    fn drain(&self, sink: &mut dyn FnMut(BusRef<'_>)) -> Result<(), BusError>;
}

struct TapOf<T: BusMessage> {
    _service: PubSub<T>,
    sub: Sub<T>,
    topic: String,
    wrap: for<'a> fn(&'a T) -> BusRef<'a>,
}

impl<T: BusMessage> Tap for TapOf<T> {
    fn drain(&self, sink: &mut dyn FnMut(BusRef<'_>)) -> Result<(), BusError> {
        loop {
            match self.sub.receive() {
                Ok(Some(sample)) => {
                    let m = *sample.payload();
                    sink((self.wrap)(&m));
                }
                Ok(None) => return Ok(()),
                Err(e) => {
                    return Err(BusError::Iceoryx {
                        op: "receive",
                        service: self.topic.clone(),
                        message: format!("{e:?}"),
                    })
                }
            }
        }
    }
}

fn tap<T: BusMessage>(
    service: PubSub<T>,
    topic: &str,
    wrap: for<'a> fn(&'a T) -> BusRef<'a>,
) -> Result<Box<dyn Tap>, BusError> {
    let depth = RECORDER_BUFFER_DEPTH.min(service.static_config().subscriber_max_buffer_size());
    let sub = create_subscriber_with_buffer(&service, depth)?;
    Ok(Box::new(TapOf {
        _service: service,
        sub,
        topic: topic.to_string(),
        wrap,
    }))
}

fn encode(msg: BusRef<'_>, out: &mut Vec<u8>) {
    match msg {
        BusRef::JointState(m) => m.encode_json(out),
        BusRef::ForceSensor(m) => m.encode_json(out),
        BusRef::MotorCommand(m) => m.encode_json(out),
        BusRef::AdaptationSignals(m) => m.encode_json(out),
        BusRef::ParameterEstimate(m) => m.encode_json(out),
        BusRef::NodeDiagnostics(m) => m.encode_json(out),
    }
}

/// CLOCK_REALTIME − CLOCK_MONOTONIC (ns).
fn realtime_offset_ns() -> i128 {
    let real = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0);
    real - i128::from(monotonic_ns())
}

#[allow(clippy::too_many_arguments)]
fn view_loop(
    opts: &ViewerOptions,
    specs: &[hfpc_record::ChannelSpec],
    bus: Vec<Arc<RawChannel>>,
    known: Vec<Arc<RawChannel>>,
    mut scene: SceneStream,
    stop: &AtomicBool,
    listener: &Listener,
    ready: &mpsc::Sender<Result<(), ViewError>>,
) -> Result<ViewReport, ViewError> {
    let opened = create_node(
        &format!("hfpc-view-{}", std::process::id()),
        opts.prefix.as_deref(),
    )
    .and_then(|node| {
        let mut taps: Vec<Box<dyn Tap>> = Vec::new();
        for s in specs {
            let t = &s.service;
            taps.push(match s.kind {
                MessageKind::JointState => {
                    tap::<JointState>(open_latest(&node, t)?, t, |m| BusRef::JointState(m))?
                }
                MessageKind::ForceSensor => {
                    tap::<ForceSensor>(open_latest(&node, t)?, t, |m| BusRef::ForceSensor(m))?
                }
                MessageKind::MotorCommand => {
                    tap::<MotorCommand>(open_latest(&node, t)?, t, |m| BusRef::MotorCommand(m))?
                }
                MessageKind::AdaptationSignals => {
                    tap::<AdaptationSignals>(open_queue(&node, t, SIGNALS_QUEUE_DEPTH)?, t, |m| {
                        BusRef::AdaptationSignals(m)
                    })?
                }
                MessageKind::ParameterEstimate => {
                    tap::<ParameterEstimate>(open_latest(&node, t)?, t, |m| {
                        BusRef::ParameterEstimate(m)
                    })?
                }
                MessageKind::NodeDiagnostics => {
                    tap::<NodeDiagnostics>(open_latest(&node, t)?, t, |m| {
                        BusRef::NodeDiagnostics(m)
                    })?
                }
            });
        }
        Ok((node, taps))
    });
    let (_node, taps) = match opened {
        Ok(v) => v,
        Err(e) => {
            let msg = e.to_string();
            let _ = ready.send(Err(ViewError::Bus(e)));
            return Err(ViewError::Server { message: msg });
        }
    };
    let _ = ready.send(Ok(()));
    let offset = match opts.clock {
        LogClock::Simulated => 0,
        LogClock::Wall => realtime_offset_ns(),
    };
    let log_time = |stamp_ns: u64| -> u64 {
        (i128::from(stamp_ns) + offset).clamp(0, i128::from(u64::MAX)) as u64
    };
    let mut report = ViewReport::default();
    let mut received = vec![0_u64; taps.len()];
    let mut made = [0_u64; WellKnown::ALL.len()];
    let mut buf = Vec::with_capacity(4096);
    let mut emitted: Vec<Emitted> = Vec::new();
    let period_ns = (opts.poll_interval.as_nanos() as u64).max(10_000);
    let mut next = monotonic_ns() + period_ns;
    let result = loop {
        let last = stop.load(Ordering::SeqCst);
        let mut err = None;
        for (i, t) in taps.iter().enumerate() {
            let channel = &bus[i];
            let r = t.drain(&mut |msg| {
                received[i] += 1;
                let time = log_time(msg.header().stamp_ns);
                if channel.has_sinks() {
                    buf.clear();
                    encode(msg, &mut buf);
                    channel.log_with_meta(&buf, PartialMetadata::with_log_time(time));
                }
                emitted.clear();
                scene.on_message(msg, time, &mut emitted);
                for e in &emitted {
                    made[e.kind.index()] += 1;
                    known[e.kind.index()]
                        .log_with_meta(&e.data, PartialMetadata::with_log_time(e.time_ns));
                }
            });
            if let Err(e) = r {
                err = Some(e);
                break;
            }
        }
        if let Some(e) = err {
            break Err(ViewError::Bus(e));
        }
        if last {
            break Ok(());
        }
        sleep_until_ns(next);
        let now = monotonic_ns();
        next += period_ns;
        if next <= now {
            next = now + period_ns;
        }
    };
    for (i, s) in specs.iter().enumerate() {
        report.received.insert(s.service.clone(), received[i]);
    }
    for k in WellKnown::ALL {
        report.made.insert(k.topic(&opts.root), made[k.index()]);
    }
    report.refused = scene.refused();
    report.subscriptions = listener.subscriptions.load(Ordering::SeqCst);
    result.map(|()| report)
}
