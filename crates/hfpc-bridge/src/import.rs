//! The remote side: `hfpc/<remote root>/**` from Zenoh onto the local bus under another root,
//! and the local `<root>/safety` out to the robot's bridge (docs/deploy.md).
//!
//! One thread takes the samples in arrival order (a Zenoh FIFO of [`IMPORT_QUEUE`]; when it is
//! full Zenoh holds the link, so a slow importer is told by TCP, not by a lost sample), decodes
//! each with the message type its key names ([`hfpc_msgs::codec`]) and publishes it on the
//! local service of the same name under the local root, with the QoS of every hfpc service, so
//! `hfpc stats`, `hfpc record` and `hfpc view` read it as they read a deployment. A sample that
//! does not decode, or whose encoding names another message type, is refused and counted.
//! Between samples it drains its listener on the local `<root>/safety` and sends each e-stop or
//! enable on `hfpc/<remote root>/safety` (the robot's bridge decides about the enable).

use crate::keys::{channels_of, Channel, KeySpace, ENABLE_PAYLOAD, ESTOP_PAYLOAD};
use crate::{BridgeError, BridgeOptions};
use hfpc_bus::{
    create_listener, create_node, drain_ids, open_latest, open_queue, open_safety_event, Pub,
    PubSub, ServiceNames, SAFETY_EVENT_ENABLE, SAFETY_EVENT_ESTOP, SIGNALS_QUEUE_DEPTH,
};
use hfpc_msgs::codec::{BusMessage, MessageKind};
use hfpc_msgs::{
    AdaptationSignals, ForceSensor, JointState, MotorCommand, NodeDiagnostics, ParameterEstimate,
};
use iceoryx2::port::publisher::PublisherCreateError;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use zenoh::bytes::Encoding;
use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::pubsub::Subscriber;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::{Locality, Sample};
use zenoh::Wait;

/// Depth of the importer's Zenoh queue (samples).
pub const IMPORT_QUEUE: usize = 16_384;

/// How often late local subscribers are handed the last message (ns).
const REFRESH_NS: u64 = 100_000_000;

/// Samples published between two looks at the local safety listener.
const DRAIN_BATCH: usize = 256;

/// What an importer did.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ImportReport {
    /// Messages published on the local bus, per local service.
    pub published: BTreeMap<String, u64>,
    /// Samples refused (not decodable, another message type, or a key not carried).
    pub refused: u64,
    /// The reason of the last refusal.
    pub last_refusal: String,
    /// E-stops sent to the robot.
    pub estops_sent: u64,
    /// Enables sent to the robot (its bridge forwards them only with `allow_remote_commands`).
    pub enables_sent: u64,
}

trait Inbound {
    fn local(&self) -> &str;
    fn publish(&mut self, sample: &Sample) -> Result<(), String>;
    /// Hand the last message to subscribers that connected since (`hfpc stats` started after
    /// the run ended still sees the final diagnostics).
    fn refresh(&self) -> Result<(), String>;
}

struct Import<T: BusMessage> {
    local: String,
    _service: PubSub<T>,
    publisher: Pub<T>,
    encoding: Encoding,
}

impl<T: BusMessage> Inbound for Import<T> {
    fn local(&self) -> &str {
        &self.local
    }
    fn publish(&mut self, sample: &Sample) -> Result<(), String> {
        if sample.encoding() != &self.encoding {
            return Err(format!(
                "{}: encoding {} is not {}",
                sample.key_expr(),
                sample.encoding(),
                self.encoding
            ));
        }
        let m = T::decode_json(&sample.payload().to_bytes()).map_err(|e| e.to_string())?;
        hfpc_bus::publish(&self.publisher, m).map_err(|e| e.to_string())
    }
    fn refresh(&self) -> Result<(), String> {
        hfpc_bus::update_connections(&self.publisher).map_err(|e| e.to_string())
    }
}

fn import_of<T: BusMessage>(
    node: &hfpc_bus::IoxNode,
    local: &Channel,
) -> Result<Box<dyn Inbound>, BridgeError> {
    let service = if T::KIND == MessageKind::AdaptationSignals {
        open_queue::<T>(node, &local.service, SIGNALS_QUEUE_DEPTH)?
    } else {
        open_latest::<T>(node, &local.service)?
    };
    let publisher = service.publisher_builder().create().map_err(|e| match e {
        PublisherCreateError::ExceedsMaxSupportedPublishers => BridgeError::RootInUse {
            service: local.service.clone(),
        },
        other => BridgeError::Bus(hfpc_bus::BusError::Iceoryx {
            op: "create publisher",
            service: local.service.clone(),
            message: format!("{other:?}"),
        }),
    })?;
    Ok(Box::new(Import {
        local: local.service.clone(),
        _service: service,
        publisher,
        encoding: Encoding::APPLICATION_JSON.with_schema(T::TYPE_NAME),
    }))
}

fn open_import(node: &hfpc_bus::IoxNode, local: &Channel) -> Result<Box<dyn Inbound>, BridgeError> {
    match local.kind {
        MessageKind::JointState => import_of::<JointState>(node, local),
        MessageKind::ForceSensor => import_of::<ForceSensor>(node, local),
        MessageKind::MotorCommand => import_of::<MotorCommand>(node, local),
        MessageKind::AdaptationSignals => import_of::<AdaptationSignals>(node, local),
        MessageKind::ParameterEstimate => import_of::<ParameterEstimate>(node, local),
        MessageKind::NodeDiagnostics => import_of::<NodeDiagnostics>(node, local),
    }
}

/// A running importer; [`Importer::stop`] ends it.
pub struct Importer {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<(), BridgeError>>>,
    report: Arc<Mutex<ImportReport>>,
}

impl std::fmt::Debug for Importer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Importer").finish_non_exhaustive()
    }
}

impl Importer {
    /// Import `opts.services` of the robot's `remote_root` onto the local bus (iceoryx2
    /// `prefix`) under `local_root`. Returns once the local services and the Zenoh subscriber
    /// exist.
    pub fn start(
        session: &zenoh::Session,
        remote_root: &str,
        local_root: &str,
        prefix: Option<&str>,
        opts: &BridgeOptions,
    ) -> Result<Importer, BridgeError> {
        opts.validate()?;
        let remote = KeySpace::new(remote_root, "bridge.remote_root")?;
        KeySpace::new(local_root, "runtime.service_root")?;
        let (remote_names, local_names) = (
            ServiceNames::new(remote_root),
            ServiceNames::new(local_root),
        );
        // Remote and local channels pair up: the same services in the same order.
        let pairs: Vec<(String, Channel)> = channels_of(&opts.services, &remote_names)
            .into_iter()
            .zip(channels_of(&opts.services, &local_names))
            .map(|(r, l)| (remote.key(&r.relative), l))
            .collect();
        let sub = session
            .declare_subscriber(remote.all())
            .allowed_origin(Locality::Remote)
            .with(FifoChannel::new(IMPORT_QUEUE))
            .wait()
            .map_err(|e| BridgeError::zenoh(format!("declare subscriber {}", remote.all()), e))?;
        let safety_pub = session
            .declare_publisher(remote.safety())
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .express(true)
            .wait()
            .map_err(|e| BridgeError::zenoh(format!("declare publisher {}", remote.safety()), e))?;
        let stop = Arc::new(AtomicBool::new(false));
        let report = Arc::new(Mutex::new(ImportReport::default()));
        let (ready_tx, ready_rx) = mpsc::channel();
        let thread = {
            let (stop, report) = (stop.clone(), report.clone());
            let prefix = prefix.map(str::to_string);
            std::thread::Builder::new()
                .name("hfpc-bridge-import".into())
                .spawn(move || {
                    import_loop(
                        sub,
                        safety_pub,
                        pairs,
                        &local_names,
                        prefix.as_deref(),
                        &stop,
                        &report,
                        ready_tx,
                    )
                })
                .map_err(|e| BridgeError::zenoh("spawn import thread", e))?
        };
        let mut importer = Importer {
            stop,
            thread: Some(thread),
            report,
        };
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(importer),
            Ok(Err(e)) => {
                let _ = importer.halt();
                Err(e)
            }
            Err(_) => Err(importer
                .halt()
                .err()
                .unwrap_or_else(|| BridgeError::zenoh("start", "the import thread ended"))),
        }
    }

    /// A copy of the report so far.
    pub fn report(&self) -> ImportReport {
        self.report
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Whether the import thread still runs.
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    fn halt(&mut self) -> Result<(), BridgeError> {
        self.stop.store(true, Ordering::SeqCst);
        match self.thread.take() {
            Some(t) => t
                .join()
                .unwrap_or_else(|_| Err(BridgeError::zenoh("join", "the import thread panicked"))),
            None => Ok(()),
        }
    }

    /// Stop; the report, or the error the thread ended with.
    pub fn stop(mut self) -> Result<ImportReport, BridgeError> {
        self.halt()?;
        Ok(self.report())
    }
}

impl Drop for Importer {
    fn drop(&mut self) {
        let _ = self.halt();
    }
}

#[allow(clippy::too_many_arguments)]
fn import_loop(
    sub: Subscriber<FifoChannelHandler<Sample>>,
    safety_pub: zenoh::pubsub::Publisher<'static>,
    pairs: Vec<(String, Channel)>,
    local_names: &ServiceNames,
    prefix: Option<&str>,
    stop: &AtomicBool,
    report: &Mutex<ImportReport>,
    ready: mpsc::Sender<Result<(), BridgeError>>,
) -> Result<(), BridgeError> {
    let opened = (|| {
        let node = create_node(
            &format!("hfpc-bridge-import-{}", std::process::id()),
            prefix,
        )?;
        let mut ports: HashMap<String, Box<dyn Inbound>> = HashMap::new();
        for (key, local) in &pairs {
            ports.insert(key.clone(), open_import(&node, local)?);
        }
        let safety = open_safety_event(&node, &local_names.safety())?;
        let listener = create_listener(&safety)?;
        Ok::<_, BridgeError>((node, ports, safety, listener))
    })();
    let (_node, mut ports, _safety, listener) = match opened {
        Ok(p) => {
            let _ = ready.send(Ok(()));
            p
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return Ok(());
        }
    };
    let lock = || report.lock().unwrap_or_else(|p| p.into_inner());
    let mut refreshed_ns = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let now = hfpc_rt::monotonic_ns();
        if now.saturating_sub(refreshed_ns) > REFRESH_NS {
            refreshed_ns = now;
            for p in ports.values() {
                if let Err(reason) = p.refresh() {
                    tracing::warn!(%reason, "update_connections failed");
                }
            }
        }
        // Requests first: an e-stop waits for no sample.
        let (mut estop, mut enable) = (0u64, 0u64);
        drain_ids(&listener, |id| match id {
            SAFETY_EVENT_ESTOP => estop += 1,
            SAFETY_EVENT_ENABLE => enable += 1,
            _ => {}
        })?;
        for (n, payload) in [(estop, ESTOP_PAYLOAD), (enable, ENABLE_PAYLOAD)] {
            if n > 0 {
                safety_pub
                    .put(payload)
                    .wait()
                    .map_err(|e| BridgeError::zenoh("put safety request", e))?;
                let mut r = lock();
                if payload == ESTOP_PAYLOAD {
                    r.estops_sent += 1;
                } else {
                    r.enables_sent += 1;
                }
            }
        }
        let first = sub
            .recv_timeout(Duration::from_millis(1))
            .map_err(|e| BridgeError::zenoh("receive", e))?;
        let mut next = first;
        let mut taken = 0;
        while let Some(sample) = next {
            taken += 1;
            let key = sample.key_expr().as_str();
            let outcome = match ports.get_mut(key) {
                Some(port) => port.publish(&sample).map(|()| port.local().to_string()),
                None => Err(format!("{key}: not a carried service")),
            };
            {
                let mut r = lock();
                match outcome {
                    Ok(local) => *r.published.entry(local).or_default() += 1,
                    Err(reason) => {
                        tracing::warn!(%reason, "sample refused");
                        r.refused += 1;
                        r.last_refusal = reason;
                    }
                }
            }
            next = if taken < DRAIN_BATCH {
                sub.try_recv()
                    .map_err(|e| BridgeError::zenoh("receive", e))?
            } else {
                None
            };
        }
    }
    Ok(())
}
