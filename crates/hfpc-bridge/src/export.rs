//! The robot side: bus services out to Zenoh, and the safety service in (docs/deploy.md).
//!
//! One thread drains the iceoryx2 subscribers every poll interval (absolute-deadline sleep)
//! and puts every message, JSON-encoded, on its key with reliable delivery and blocking
//! congestion control: a slow network stalls this thread, whose queues of
//! [`RECORDER_BUFFER_DEPTH`] then drop the oldest (iceoryx2 safe overflow), never a
//! real-time service. A channel is not drained before a remote subscriber matches its key, so
//! the start of a run waits on the bus (up to that depth) instead of being put to nobody.
//!
//! A second thread takes `hfpc/<root>/**` from remote sessions only, so a slow data direction
//! never delays an e-stop: an e-stop is always forwarded to the local `<root>/safety`; an enable
//! only with `allow_remote_commands`; any other key or payload is refused; each is logged,
//! counted and listed in the report.

use crate::keys::{channels_of, Channel, KeySpace, ENABLE_PAYLOAD, ESTOP_PAYLOAD};
use crate::{BridgeError, BridgeOptions};
use hfpc_bus::{
    create_node, create_notifier, create_subscriber_with_buffer, notify_id, open_latest,
    open_queue, open_safety_event, PubSub, ServiceNames, Sub, RECORDER_BUFFER_DEPTH,
    SAFETY_EVENT_ENABLE, SAFETY_EVENT_ESTOP, SIGNALS_QUEUE_DEPTH,
};
use hfpc_msgs::codec::{BusMessage, MessageKind};
use hfpc_msgs::{
    AdaptationSignals, ForceSensor, JointState, MotorCommand, NodeDiagnostics, ParameterEstimate,
};
use hfpc_rt::{monotonic_ns, sleep_until_ns};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use zenoh::bytes::Encoding;
use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, Sample};
use zenoh::Wait;

/// How often the exporter drains the bus (its latency floor): 1 ms, as the viewer.
pub const POLL_INTERVAL: Duration = Duration::from_millis(1);

/// The report lists this many requests from the wire (a flood is still counted).
pub const MAX_LISTED_REQUESTS: usize = 1024;

/// A request that arrived from the wire, and what the bridge did with it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RemoteRequest {
    /// The Zenoh key it came on.
    pub key: String,
    /// `estop`, `enable` or `other`.
    pub request: &'static str,
    /// Whether it was forwarded to the local `<root>/safety`.
    pub forwarded: bool,
    /// Why it was refused (empty when forwarded).
    pub reason: &'static str,
    /// `CLOCK_MONOTONIC` ns of its arrival.
    pub at_ns: u64,
}

/// What an exporter did.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ExportReport {
    /// Messages put on Zenoh, per iceoryx2 service.
    pub sent: BTreeMap<String, u64>,
    /// E-stops forwarded to the local bus.
    pub estops_forwarded: u64,
    /// Enables forwarded (`allow_remote_commands` on).
    pub enables_forwarded: u64,
    /// Requests from the wire refused (an enable without `allow_remote_commands`, any other
    /// key or payload).
    pub refused: u64,
    /// Every request from the wire, in order.
    pub requests: Vec<RemoteRequest>,
}

/// One exported channel: an iceoryx2 subscriber and the Zenoh publisher of its key.
trait Outbound {
    fn channel(&self) -> &Channel;
    /// Put every pending message; returns how many.
    fn forward(&mut self, buf: &mut Vec<u8>) -> Result<u64, BridgeError>;
    fn matched(&mut self) -> Result<bool, BridgeError>;
}

struct Export<T: BusMessage> {
    channel: Channel,
    _service: PubSub<T>,
    sub: Sub<T>,
    publisher: Publisher<'static>,
    matched: bool,
}

/// Open one exported channel (in the thread that uses it: iceoryx2 ports stay on their thread).
fn export_of<T: BusMessage>(
    node: &hfpc_bus::IoxNode,
    session: &zenoh::Session,
    keys: &KeySpace,
    channel: Channel,
) -> Result<Box<dyn Outbound>, BridgeError> {
    let service = if T::KIND == MessageKind::AdaptationSignals {
        open_queue::<T>(node, &channel.service, SIGNALS_QUEUE_DEPTH)?
    } else {
        open_latest::<T>(node, &channel.service)?
    };
    let sub = create_subscriber_with_buffer(&service, RECORDER_BUFFER_DEPTH)?;
    let key = keys.key(&channel.relative);
    let publisher = session
        .declare_publisher(key.clone())
        .encoding(Encoding::APPLICATION_JSON.with_schema(T::TYPE_NAME))
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| BridgeError::zenoh(format!("declare publisher {key}"), e))?;
    Ok(Box::new(Export {
        channel,
        _service: service,
        sub,
        publisher,
        matched: false,
    }))
}

impl<T: BusMessage> Outbound for Export<T> {
    fn channel(&self) -> &Channel {
        &self.channel
    }
    fn forward(&mut self, buf: &mut Vec<u8>) -> Result<u64, BridgeError> {
        let mut n = 0;
        while let Some(m) = hfpc_bus::take_next(&self.sub)? {
            buf.clear();
            m.encode_json(buf);
            self.publisher
                .put(buf.as_slice())
                .wait()
                .map_err(|e| BridgeError::zenoh(format!("put {}", self.publisher.key_expr()), e))?;
            n += 1;
        }
        Ok(n)
    }
    fn matched(&mut self) -> Result<bool, BridgeError> {
        if !self.matched {
            self.matched = self
                .publisher
                .matching_status()
                .wait()
                .map_err(|e| BridgeError::zenoh("matching status", e))?
                .matching();
        }
        Ok(self.matched)
    }
}

fn open_export(
    kind: MessageKind,
    node: &hfpc_bus::IoxNode,
    session: &zenoh::Session,
    keys: &KeySpace,
    channel: Channel,
) -> Result<Box<dyn Outbound>, BridgeError> {
    match kind {
        MessageKind::JointState => export_of::<JointState>(node, session, keys, channel),
        MessageKind::ForceSensor => export_of::<ForceSensor>(node, session, keys, channel),
        MessageKind::MotorCommand => export_of::<MotorCommand>(node, session, keys, channel),
        MessageKind::AdaptationSignals => {
            export_of::<AdaptationSignals>(node, session, keys, channel)
        }
        MessageKind::ParameterEstimate => {
            export_of::<ParameterEstimate>(node, session, keys, channel)
        }
        MessageKind::NodeDiagnostics => export_of::<NodeDiagnostics>(node, session, keys, channel),
    }
}

#[derive(Default)]
struct Shared {
    report: Mutex<ExportReport>,
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, ExportReport> {
        self.report.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A running exporter; [`Exporter::stop`] ends it.
pub struct Exporter {
    stop: Arc<AtomicBool>,
    data: Option<JoinHandle<Result<(), BridgeError>>>,
    safety: Option<JoinHandle<Result<(), BridgeError>>>,
    shared: Arc<Shared>,
}

impl std::fmt::Debug for Exporter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Exporter").finish_non_exhaustive()
    }
}

impl Exporter {
    /// Export `opts.services` of `root` (iceoryx2 `prefix`) on `session`. Returns once every
    /// subscriber exists on the bus and on the wire.
    pub fn start(
        session: &zenoh::Session,
        root: &str,
        prefix: Option<&str>,
        opts: &BridgeOptions,
    ) -> Result<Exporter, BridgeError> {
        opts.validate()?;
        let keys = KeySpace::new(root, "runtime.service_root")?;
        let names = ServiceNames::new(root);
        let channels = channels_of(&opts.services, &names);
        let stop = Arc::new(AtomicBool::new(false));
        let shared = Arc::new(Shared::default());

        let remote = session
            .declare_subscriber(keys.all())
            .allowed_origin(Locality::Remote)
            .with(FifoChannel::new(256))
            .wait()
            .map_err(|e| BridgeError::zenoh(format!("declare subscriber {}", keys.all()), e))?;
        let (ready_tx, ready_rx) = mpsc::channel();
        let safety = {
            let (stop, shared, keys, names) =
                (stop.clone(), shared.clone(), keys.clone(), names.clone());
            let (prefix, allow) = (prefix.map(str::to_string), opts.allow_remote_commands);
            let ready = ready_tx.clone();
            std::thread::Builder::new()
                .name("hfpc-bridge-safety".into())
                .spawn(move || {
                    safety_loop(
                        remote,
                        &keys,
                        &names,
                        prefix.as_deref(),
                        allow,
                        &stop,
                        &shared,
                        ready,
                    )
                })
                .map_err(|e| BridgeError::zenoh("spawn safety thread", e))?
        };
        let data = {
            let (stop, shared, session) = (stop.clone(), shared.clone(), session.clone());
            let prefix = prefix.map(str::to_string);
            std::thread::Builder::new()
                .name("hfpc-bridge-export".into())
                .spawn(move || {
                    data_loop(
                        &session,
                        &keys,
                        channels,
                        prefix.as_deref(),
                        &stop,
                        &shared,
                        ready_tx,
                    )
                })
                .map_err(|e| BridgeError::zenoh("spawn export thread", e))?
        };
        let mut exporter = Exporter {
            stop,
            data: Some(data),
            safety: Some(safety),
            shared,
        };
        for _ in 0..2 {
            match ready_rx.recv() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    let _ = exporter.halt();
                    return Err(e);
                }
                Err(_) => {
                    return Err(exporter
                        .halt()
                        .err()
                        .unwrap_or_else(|| BridgeError::zenoh("start", "a thread ended")))
                }
            }
        }
        Ok(exporter)
    }

    /// A copy of the report so far.
    pub fn report(&self) -> ExportReport {
        self.shared.lock().clone()
    }

    /// Whether both threads still run.
    pub fn is_running(&self) -> bool {
        [&self.data, &self.safety]
            .iter()
            .all(|t| t.as_ref().is_some_and(|t| !t.is_finished()))
    }

    fn halt(&mut self) -> Result<(), BridgeError> {
        self.stop.store(true, Ordering::SeqCst);
        let mut first = Ok(());
        for t in [self.data.take(), self.safety.take()].into_iter().flatten() {
            let r = t
                .join()
                .unwrap_or_else(|_| Err(BridgeError::zenoh("join", "a bridge thread panicked")));
            if first.is_ok() {
                first = r;
            }
        }
        first
    }

    /// Stop both threads; the report, or the first error a thread ended with.
    pub fn stop(mut self) -> Result<ExportReport, BridgeError> {
        self.halt()?;
        Ok(self.report())
    }
}

impl Drop for Exporter {
    fn drop(&mut self) {
        let _ = self.halt();
    }
}

fn data_loop(
    session: &zenoh::Session,
    keys: &KeySpace,
    channels: Vec<Channel>,
    prefix: Option<&str>,
    stop: &AtomicBool,
    shared: &Shared,
    ready: mpsc::Sender<Result<(), BridgeError>>,
) -> Result<(), BridgeError> {
    let opened = (|| {
        let node = create_node(
            &format!("hfpc-bridge-export-{}", std::process::id()),
            prefix,
        )?;
        let mut ports = Vec::new();
        for c in channels {
            ports.push(open_export(c.kind, &node, session, keys, c)?);
        }
        Ok::<_, BridgeError>((node, ports))
    })();
    let (_node, mut ports) = match opened {
        Ok(p) => {
            let _ = ready.send(Ok(()));
            p
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return Ok(());
        }
    };
    let mut buf = Vec::with_capacity(8192);
    let period_ns = POLL_INTERVAL.as_nanos() as u64;
    let mut next = monotonic_ns();
    while !stop.load(Ordering::Relaxed) {
        for p in ports.iter_mut() {
            if !p.matched()? {
                continue;
            }
            let n = p.forward(&mut buf)?;
            if n > 0 {
                *shared
                    .lock()
                    .sent
                    .entry(p.channel().service.clone())
                    .or_default() += n;
            }
        }
        next = next.saturating_add(period_ns).max(monotonic_ns());
        sleep_until_ns(next);
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn safety_loop(
    remote: Subscriber<FifoChannelHandler<Sample>>,
    keys: &KeySpace,
    names: &ServiceNames,
    prefix: Option<&str>,
    allow_enable: bool,
    stop: &AtomicBool,
    shared: &Shared,
    ready: mpsc::Sender<Result<(), BridgeError>>,
) -> Result<(), BridgeError> {
    let opened = (|| {
        let node = create_node(
            &format!("hfpc-bridge-safety-{}", std::process::id()),
            prefix,
        )?;
        let service = open_safety_event(&node, &names.safety())?;
        let notifier = create_notifier(&service)?;
        Ok::<_, BridgeError>((node, service, notifier))
    })();
    let (_node, _service, notifier) = match opened {
        Ok(p) => {
            let _ = ready.send(Ok(()));
            p
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return Ok(());
        }
    };
    let safety_key = keys.safety();
    while !stop.load(Ordering::Relaxed) {
        let sample = match remote.recv_timeout(Duration::from_millis(50)) {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(e) => return Err(BridgeError::zenoh("receive remote request", e)),
        };
        let at_ns = monotonic_ns();
        let key = sample.key_expr().as_str().to_string();
        let payload = sample.payload().to_bytes();
        let (request, verdict) = if key != safety_key {
            (
                "other",
                Err("only hfpc/<root>/safety is taken from the wire"),
            )
        } else if payload.as_ref() == ESTOP_PAYLOAD {
            ("estop", Ok(SAFETY_EVENT_ESTOP))
        } else if payload.as_ref() == ENABLE_PAYLOAD {
            if allow_enable {
                ("enable", Ok(SAFETY_EVENT_ENABLE))
            } else {
                ("enable", Err("bridge.allow_remote_commands is false"))
            }
        } else {
            ("other", Err("unknown safety payload"))
        };
        let forwarded = match verdict {
            Ok(id) => {
                notify_id(&notifier, id)?;
                tracing::warn!(key, request, "remote request forwarded to the local bus");
                true
            }
            Err(reason) => {
                tracing::warn!(key, request, reason, "remote request refused");
                false
            }
        };
        let mut r = shared.lock();
        match (request, forwarded) {
            ("estop", true) => r.estops_forwarded += 1,
            ("enable", true) => r.enables_forwarded += 1,
            _ => r.refused += 1,
        }
        if r.requests.len() < MAX_LISTED_REQUESTS {
            r.requests.push(RemoteRequest {
                key,
                request,
                forwarded,
                reason: verdict.err().unwrap_or(""),
                at_ns,
            });
        }
    }
    Ok(())
}
