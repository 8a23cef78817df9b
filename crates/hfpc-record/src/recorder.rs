//! The recorder: every hfpc service under a root → one MCAP file.
//!
//! Two threads. The *receiver* opens every service with the bus's QoS, subscribes with a
//! queue of [`RECORDER_BUFFER_DEPTH`] samples (the services allow it, `src/bus/services.rs`),
//! and every `poll_interval` (1 ms; an absolute-deadline sleep, never a busy poll) drains all
//! queues, stamping each message with its receive time and checking its sequence number.
//! It only copies: a 1024-deep queue covers a second of a 1 kHz run, so the receiver loses
//! nothing as long as it is scheduled at all. The *writer* encodes the messages as JSON
//! ([`super::codec`]) and writes them to MCAP chunks (zstd), one channel per service; so
//! encoding and compression never delay the draining.
//!
//! MCAP fields: log time = receive time (`CLOCK_MONOTONIC` ns), publish time = the message's
//! `header.stamp_ns`, sequence = `header.seq` (mod 2³²). Metadata records: `hfpc.recording`
//! (root, prefix, clock, host offsets, written first), any the caller adds (e.g.
//! `hfpc.config`), and `hfpc.recording.summary` (per channel: received, first/last seq,
//! missing, gaps, out-of-order — written last).
//!
//! Sequence gaps are counted per channel: a message whose `seq` is more than one past the
//! previous one means `seq − last − 1` messages never reached the recorder (`missing`, in
//! `gaps` separate holes); a first `seq` above 1 means the recorder joined late
//! (`missed_before_first`); a `seq` not above the previous one is `out_of_order` (a restarted
//! publisher or a repeated history sample).

use super::codec::{BusMessage, CodecError, MessageKind};
use super::derived::{BusRef, Derived, DerivedMessage};
use hfpc_bus::{
    create_node, create_subscriber_with_buffer, open_latest, open_queue, AdaptationSignals,
    BusError, ForceSensor, IoxNode, JointState, MotorCommand, NodeDiagnostics, ParameterEstimate,
    PubSub, Role, ServiceNames, Sub, RECORDER_BUFFER_DEPTH, SIGNALS_QUEUE_DEPTH,
};
use hfpc_rt::{monotonic_ns, sleep_until_ns};
use iceoryx2::prelude::PortFactory;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// MCAP profile of hfpc recordings (no well-known profile applies).
pub const MCAP_PROFILE: &str = "hfpc";
/// Name of the metadata record written first.
pub const META_RECORDING: &str = "hfpc.recording";
/// Name of the metadata record with the per-channel counts and gaps (written last).
pub const META_SUMMARY: &str = "hfpc.recording.summary";
/// Name of the metadata record with the deployment configuration.
pub const META_CONFIG: &str = "hfpc.config";

/// Recording errors; each names the file or the service.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Transport failure.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// MCAP writing or reading failed.
    #[error("MCAP file {path}: {message}")]
    Mcap {
        /// File.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// A file could not be created, read or written.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A recorded message does not decode.
    #[error("MCAP file {path}, channel `{topic}`: {source}")]
    Codec {
        /// File.
        path: PathBuf,
        /// Channel topic.
        topic: String,
        /// Cause.
        source: CodecError,
    },
    /// The recording lacks something the command needs.
    #[error("MCAP file {path}: {message}")]
    Content {
        /// File.
        path: PathBuf,
        /// What is missing or wrong.
        message: String,
    },
    /// A recorder thread died.
    #[error("recorder thread: {0}")]
    Thread(String),
}

fn mcap_err(path: &Path) -> impl Fn(mcap::McapError) -> RecordError + '_ {
    move |e| {
        // The cause too (the I/O error under "I/O error from writing": a full disk).
        let mut message = e.to_string();
        let mut source = std::error::Error::source(&e);
        while let Some(s) = source {
            message.push_str(&format!(": {s}"));
            source = s.source();
        }
        RecordError::Mcap {
            path: path.to_path_buf(),
            message,
        }
    }
}

/// One recorded service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Message kind.
    pub kind: MessageKind,
    /// iceoryx2 service name (also the MCAP topic).
    pub service: String,
    /// Publishing role (diagnostics: the role whose diagnostics these are).
    pub role: Role,
}

/// The channels of a deployment under `names`, in recording order: joint state, force sensor,
/// motor command, adaptation signals, parameter estimate, diagnostics of plant, controller,
/// estimator (docs/bus.md).
pub fn channels(names: &ServiceNames) -> Vec<ChannelSpec> {
    let c = |kind, service: String, role| ChannelSpec {
        kind,
        service,
        role,
    };
    let mut v = vec![
        c(MessageKind::JointState, names.joint_state(), Role::Plant),
        c(MessageKind::ForceSensor, names.force_sensor(), Role::Plant),
        c(
            MessageKind::MotorCommand,
            names.motor_command(),
            Role::Controller,
        ),
        c(
            MessageKind::AdaptationSignals,
            names.adaptation_signals(),
            Role::Controller,
        ),
        c(
            MessageKind::ParameterEstimate,
            names.parameter_estimate(),
            Role::Estimator,
        ),
    ];
    for role in Role::ALL {
        v.push(c(
            MessageKind::NodeDiagnostics,
            names.diagnostics(role),
            role,
        ));
    }
    v
}

/// Sequence accounting of one channel (see the module doc).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ChannelStats {
    /// MCAP topic (= iceoryx2 service name).
    pub topic: String,
    /// Schema name (= message type name).
    pub type_name: String,
    /// Subscriber queue depth the recorder got.
    pub buffer: usize,
    /// Messages received (and written).
    pub received: u64,
    /// Sequence number of the first message, if any.
    pub first_seq: Option<u64>,
    /// Sequence number of the last message (0 = none).
    pub last_seq: u64,
    /// Messages published before the first one the recorder got (first_seq − 1).
    pub missed_before_first: u64,
    /// Messages lost between the first and the last received (sum of the gaps).
    pub missing: u64,
    /// Number of separate gaps.
    pub gaps: u64,
    /// Messages whose seq was not above the previous one (restart, repeated history).
    pub out_of_order: u64,
}

impl ChannelStats {
    fn new(spec: &ChannelSpec, buffer: usize) -> ChannelStats {
        ChannelStats {
            topic: spec.service.clone(),
            type_name: spec.kind.type_name().to_string(),
            buffer,
            ..Default::default()
        }
    }

    /// Account for a message with sequence number `seq`.
    pub fn observe(&mut self, seq: u64) {
        self.received += 1;
        match self.first_seq {
            None => {
                self.first_seq = Some(seq);
                self.missed_before_first = seq.saturating_sub(1);
            }
            Some(_) if seq > self.last_seq + 1 => {
                self.missing += seq - self.last_seq - 1;
                self.gaps += 1;
            }
            Some(_) if seq <= self.last_seq => self.out_of_order += 1,
            Some(_) => {}
        }
        self.last_seq = seq;
    }
}

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordReport {
    /// The MCAP file.
    pub path: PathBuf,
    /// Per channel counts and gaps.
    pub channels: Vec<ChannelStats>,
    /// Messages written.
    pub messages: u64,
    /// Messages lost between received ones, all channels.
    pub missing: u64,
    /// File size (bytes).
    pub file_bytes: u64,
    /// Receive time of the first and the last message (CLOCK_MONOTONIC ns; 0 if none).
    pub first_log_time_ns: u64,
    /// See `first_log_time_ns`.
    pub last_log_time_ns: u64,
}

impl RecordReport {
    /// A text table: one line per channel.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{:<40} {:>9} {:>9} {:>9} {:>8} {:>6} {:>6}\n",
            "channel", "received", "first", "last", "missing", "gaps", "late"
        );
        for c in &self.channels {
            s.push_str(&format!(
                "{:<40} {:>9} {:>9} {:>9} {:>8} {:>6} {:>6}\n",
                c.topic,
                c.received,
                c.first_seq.map(|v| v.to_string()).unwrap_or("-".into()),
                c.last_seq,
                c.missing,
                c.gaps,
                c.missed_before_first,
            ));
        }
        s.push_str(&format!(
            "{} messages, {} missing, {:.1} MB -> {}\n",
            self.messages,
            self.missing,
            self.file_bytes as f64 / 1e6,
            self.path.display()
        ));
        s
    }
}

/// Options of a recording.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    /// `runtime.service_root`.
    pub root: String,
    /// `runtime.iceoryx2_prefix`.
    pub prefix: Option<String>,
    /// Drain period (default 1 ms).
    pub poll_interval: Duration,
    /// Extra metadata records written at the start (name → key/value map).
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
}

impl RecorderOptions {
    /// Options for a root and prefix, default drain period, no extra metadata.
    pub fn new(root: &str, prefix: Option<&str>) -> RecorderOptions {
        RecorderOptions {
            root: root.to_string(),
            prefix: prefix.map(str::to_string),
            poll_interval: Duration::from_millis(1),
            metadata: Vec::new(),
        }
    }
}

/// A received message (big payloads boxed, so a batch entry stays small).
enum Payload {
    Js(JointState),
    Fs(ForceSensor),
    Mc(MotorCommand),
    Sig(Box<AdaptationSignals>),
    Pe(Box<ParameterEstimate>),
    Diag(NodeDiagnostics),
}

impl Payload {
    fn header(&self) -> &hfpc_bus::Header {
        match self {
            Payload::Js(m) => &m.header,
            Payload::Fs(m) => &m.header,
            Payload::Mc(m) => &m.header,
            Payload::Sig(m) => &m.header,
            Payload::Pe(m) => &m.header,
            Payload::Diag(m) => &m.header,
        }
    }
    fn as_ref(&self) -> BusRef<'_> {
        match self {
            Payload::Js(m) => BusRef::JointState(m),
            Payload::Fs(m) => BusRef::ForceSensor(m),
            Payload::Mc(m) => BusRef::MotorCommand(m),
            Payload::Sig(m) => BusRef::AdaptationSignals(m),
            Payload::Pe(m) => BusRef::ParameterEstimate(m),
            Payload::Diag(m) => BusRef::NodeDiagnostics(m),
        }
    }
    fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Payload::Js(m) => m.encode_json(out),
            Payload::Fs(m) => m.encode_json(out),
            Payload::Mc(m) => m.encode_json(out),
            Payload::Sig(m) => m.encode_json(out),
            Payload::Pe(m) => m.encode_json(out),
            Payload::Diag(m) => m.encode_json(out),
        }
    }
}

struct Entry {
    channel: usize,
    recv_ns: u64,
    payload: Payload,
}

enum ToWriter {
    Batch(Vec<Entry>),
    Done(Vec<ChannelStats>),
}

trait Drain {
    fn drain(
        &self,
        channel: usize,
        out: &mut Vec<Entry>,
        stats: &mut ChannelStats,
    ) -> Result<(), BusError>;
}

struct Tap<T: BusMessage> {
    _service: PubSub<T>,
    sub: Sub<T>,
    wrap: fn(T) -> Payload,
}

impl<T: BusMessage> Drain for Tap<T> {
    fn drain(
        &self,
        channel: usize,
        out: &mut Vec<Entry>,
        stats: &mut ChannelStats,
    ) -> Result<(), BusError> {
        loop {
            match self.sub.receive() {
                Ok(Some(sample)) => {
                    let m = *sample.payload();
                    stats.observe(m.header().seq);
                    out.push(Entry {
                        channel,
                        recv_ns: monotonic_ns(),
                        payload: (self.wrap)(m),
                    });
                }
                Ok(None) => return Ok(()),
                Err(e) => {
                    return Err(BusError::Iceoryx {
                        op: "receive",
                        service: stats.topic.clone(),
                        message: format!("{e:?}"),
                    })
                }
            }
        }
    }
}

fn tap<T: BusMessage>(
    service: PubSub<T>,
    spec: &ChannelSpec,
    wrap: fn(T) -> Payload,
) -> Result<(Box<dyn Drain>, ChannelStats), BusError> {
    let max = service.static_config().subscriber_max_buffer_size();
    let depth = RECORDER_BUFFER_DEPTH.min(max);
    if depth < RECORDER_BUFFER_DEPTH {
        tracing::warn!(
            service = %spec.service,
            depth,
            "the service was created with subscriber_max_buffer_size {max} < {RECORDER_BUFFER_DEPTH}: the recorder may lose messages"
        );
    }
    let sub = create_subscriber_with_buffer(&service, depth)?;
    Ok((
        Box::new(Tap {
            _service: service,
            sub,
            wrap,
        }),
        ChannelStats::new(spec, depth),
    ))
}

/// The drains of every channel, with their accounting.
type Taps = (Vec<Box<dyn Drain>>, Vec<ChannelStats>);

fn open_taps(node: &IoxNode, specs: &[ChannelSpec]) -> Result<Taps, BusError> {
    let mut taps = Vec::new();
    let mut stats = Vec::new();
    for s in specs {
        let (t, st) = match s.kind {
            MessageKind::JointState => tap(open_latest(node, &s.service)?, s, Payload::Js)?,
            MessageKind::ForceSensor => tap(open_latest(node, &s.service)?, s, Payload::Fs)?,
            MessageKind::MotorCommand => tap(open_latest(node, &s.service)?, s, Payload::Mc)?,
            MessageKind::AdaptationSignals => {
                tap(open_queue(node, &s.service, SIGNALS_QUEUE_DEPTH)?, s, |m| {
                    Payload::Sig(Box::new(m))
                })?
            }
            MessageKind::ParameterEstimate => tap(open_latest(node, &s.service)?, s, |m| {
                Payload::Pe(Box::new(m))
            })?,
            MessageKind::NodeDiagnostics => tap(open_latest(node, &s.service)?, s, Payload::Diag)?,
        };
        taps.push(t);
        stats.push(st);
    }
    Ok((taps, stats))
}

/// A running recording; [`Recorder::stop`] finishes the file.
pub struct Recorder {
    stop: Arc<AtomicBool>,
    receiver: Option<JoinHandle<Result<(), RecordError>>>,
    writer: Option<JoinHandle<Result<RecordReport, RecordError>>>,
}

impl Recorder {
    /// Open every service of the deployment, subscribe, create `out` and start recording.
    /// Returns once the subscribers exist, so a caller may start the publishers afterwards
    /// and lose nothing.
    pub fn start(opts: RecorderOptions, out: &Path) -> Result<Recorder, RecordError> {
        Recorder::start_with(opts, out, None)
    }

    /// [`Recorder::start`], with the channels of a [`Derived`] source written into the same
    /// file (e.g. the Foxglove well-known channels of `hfpc-view`).
    pub fn start_with(
        opts: RecorderOptions,
        out: &Path,
        mut derived: Option<Box<dyn Derived>>,
    ) -> Result<Recorder, RecordError> {
        let names = ServiceNames::new(&opts.root);
        let specs = channels(&names);
        let file = std::fs::File::create(out).map_err(|source| RecordError::Io {
            path: out.to_path_buf(),
            source,
        })?;
        let mut writer = WriteOptions::new()
            .profile(MCAP_PROFILE)
            .library(format!("hfpc {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(Compression::Zstd))
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(mcap_err(out))?;
        let mut channel_ids = Vec::new();
        for s in &specs {
            let schema = serde_json::to_vec(&s.kind.json_schema()).unwrap_or_default();
            let schema_id = writer
                .add_schema(s.kind.type_name(), "jsonschema", &schema)
                .map_err(mcap_err(out))?;
            let mut meta = BTreeMap::new();
            meta.insert("iceoryx2_service".to_string(), s.service.clone());
            meta.insert("publisher".to_string(), s.role.executable().to_string());
            let id = writer
                .add_channel(schema_id, &s.service, "json", &meta)
                .map_err(mcap_err(out))?;
            channel_ids.push(id);
        }
        let mut derived_ids = Vec::new();
        if let Some(d) = derived.as_mut() {
            for c in d.channels() {
                let schema_id = writer
                    .add_schema(&c.schema_name, &c.schema_encoding, &c.schema)
                    .map_err(mcap_err(out))?;
                let id = writer
                    .add_channel(schema_id, &c.topic, &c.message_encoding, &BTreeMap::new())
                    .map_err(mcap_err(out))?;
                derived_ids.push(id);
            }
        }
        let mut rec = BTreeMap::new();
        rec.insert("service_root".to_string(), names.root().to_string());
        rec.insert(
            "iceoryx2_prefix".to_string(),
            opts.prefix.clone().unwrap_or_default(),
        );
        rec.insert(
            "log_time".to_string(),
            "receive time, CLOCK_MONOTONIC ns".to_string(),
        );
        rec.insert(
            "publish_time".to_string(),
            "header.stamp_ns of the message".to_string(),
        );
        rec.insert(
            "realtime_minus_monotonic_ns".to_string(),
            realtime_offset_ns().to_string(),
        );
        rec.insert(
            "hfpc_version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        );
        writer
            .write_metadata(&Metadata {
                name: META_RECORDING.to_string(),
                metadata: rec,
            })
            .map_err(mcap_err(out))?;
        for (name, metadata) in &opts.metadata {
            writer
                .write_metadata(&Metadata {
                    name: name.clone(),
                    metadata: metadata.clone(),
                })
                .map_err(mcap_err(out))?;
        }

        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel::<ToWriter>();
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), RecordError>>();
        let receiver = {
            let stop = stop.clone();
            let specs = specs.clone();
            let opts = opts.clone();
            std::thread::Builder::new()
                .name("hfpc-record-rx".into())
                .spawn(move || receive_loop(&opts, &specs, &stop, &tx, &ready_tx))
                .map_err(|e| RecordError::Thread(e.to_string()))?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = receiver.join();
                return Err(e);
            }
            Err(_) => {
                let r = receiver.join();
                return Err(RecordError::Thread(format!(
                    "the receiver ended before it was ready: {:?}",
                    r.map(|r| r.err().map(|e| e.to_string()))
                )));
            }
        }
        let path = out.to_path_buf();
        let writer = std::thread::Builder::new()
            .name("hfpc-record-wr".into())
            .spawn(move || {
                let derived = derived.map(|d| (d, derived_ids));
                write_loop(writer, &channel_ids, derived, rx, path)
            })
            .map_err(|e| RecordError::Thread(e.to_string()))?;
        Ok(Recorder {
            stop,
            receiver: Some(receiver),
            writer: Some(writer),
        })
    }

    /// Drain once more, write the summary metadata, finish the file and report.
    pub fn stop(mut self) -> Result<RecordReport, RecordError> {
        self.stop.store(true, Ordering::SeqCst);
        let rx = self.receiver.take().map(|h| h.join());
        let wr = self.writer.take().map(|h| h.join());
        // The writer's own failure (a full disk) is the cause of the receiver's "ended early".
        if let Some(Ok(Err(e))) = wr {
            return Err(e);
        }
        match rx {
            Some(Ok(Ok(()))) | None => {}
            Some(Ok(Err(e))) => return Err(e),
            Some(Err(_)) => return Err(RecordError::Thread("the receiver panicked".into())),
        }
        match wr {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(RecordError::Thread("the writer panicked".into())),
            None => Err(RecordError::Thread("already stopped".into())),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // A recorder dropped without `stop` still ends its threads and leaves a valid file.
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.receiver.take() {
            let _ = h.join();
        }
        if let Some(h) = self.writer.take() {
            let _ = h.join();
        }
    }
}

/// CLOCK_REALTIME − CLOCK_MONOTONIC (ns), so a tool can show wall-clock times.
fn realtime_offset_ns() -> i128 {
    let real = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i128)
        .unwrap_or(0);
    real - i128::from(monotonic_ns())
}

fn receive_loop(
    opts: &RecorderOptions,
    specs: &[ChannelSpec],
    stop: &AtomicBool,
    tx: &mpsc::Sender<ToWriter>,
    ready: &mpsc::Sender<Result<(), RecordError>>,
) -> Result<(), RecordError> {
    let opened = create_node(
        &format!("hfpc-record-{}", std::process::id()),
        opts.prefix.as_deref(),
    )
    .and_then(|node| open_taps(&node, specs).map(|t| (node, t)));
    let (_node, (taps, mut stats)) = match opened {
        Ok(v) => v,
        Err(e) => {
            let msg = e.to_string();
            let _ = ready.send(Err(e.into()));
            return Err(RecordError::Thread(msg));
        }
    };
    let _ = ready.send(Ok(()));
    let period_ns = (opts.poll_interval.as_nanos() as u64).max(10_000);
    let mut next = monotonic_ns() + period_ns;
    let mut batch: Vec<Entry> = Vec::with_capacity(256);
    let result = loop {
        let last = stop.load(Ordering::SeqCst);
        let mut err = None;
        for (i, t) in taps.iter().enumerate() {
            if let Err(e) = t.drain(i, &mut batch, &mut stats[i]) {
                err = Some(e);
                break;
            }
        }
        if !batch.is_empty() {
            let full = std::mem::replace(&mut batch, Vec::with_capacity(256));
            if tx.send(ToWriter::Batch(full)).is_err() {
                break Err(RecordError::Thread("the writer ended early".into()));
            }
        }
        if let Some(e) = err {
            break Err(e.into());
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
    let _ = tx.send(ToWriter::Done(stats));
    result
}

/// Longest time a chunk stays open (ns): what a recording whose writer was killed (or whose
/// disk filled) loses at most, besides its summary.
pub const CHUNK_INTERVAL_NS: u64 = 500_000_000;

fn write_loop<W: std::io::Write + std::io::Seek>(
    mut writer: mcap::Writer<W>,
    channel_ids: &[u16],
    mut derived: Option<(Box<dyn Derived>, Vec<u16>)>,
    rx: mpsc::Receiver<ToWriter>,
    path: PathBuf,
) -> Result<RecordReport, RecordError> {
    let mut buf = Vec::with_capacity(4096);
    let mut messages = 0_u64;
    let mut first_log = 0_u64;
    let mut last_log = 0_u64;
    let mut stats = Vec::new();
    let mut chunk_start_ns = monotonic_ns();
    let mut extra: Vec<DerivedMessage> = Vec::new();
    for msg in rx.iter() {
        match msg {
            ToWriter::Batch(mut entries) => {
                // Receive-time order across the channels of one drain.
                entries.sort_by_key(|e| e.recv_ns);
                for e in &entries {
                    buf.clear();
                    e.payload.encode(&mut buf);
                    let h = e.payload.header();
                    writer
                        .write_to_known_channel(
                            &MessageHeader {
                                channel_id: channel_ids[e.channel],
                                sequence: h.seq as u32,
                                log_time: e.recv_ns,
                                publish_time: h.stamp_ns,
                            },
                            &buf,
                        )
                        .map_err(mcap_err(&path))?;
                    messages += 1;
                    if first_log == 0 {
                        first_log = e.recv_ns;
                    }
                    last_log = last_log.max(e.recv_ns);
                    if let Some((d, ids)) = derived.as_mut() {
                        extra.clear();
                        d.on_message(e.payload.as_ref(), e.recv_ns, &mut extra);
                        for m in &extra {
                            let Some(&channel_id) = ids.get(m.channel) else {
                                continue;
                            };
                            writer
                                .write_to_known_channel(
                                    &MessageHeader {
                                        channel_id,
                                        sequence: 0,
                                        log_time: m.log_time_ns,
                                        publish_time: m.publish_time_ns,
                                    },
                                    &m.data,
                                )
                                .map_err(mcap_err(&path))?;
                        }
                    }
                }
                // Close the chunk and hand it to the kernel at a bounded interval: a writer
                // killed now loses at most the messages of the open chunk.
                let now = monotonic_ns();
                if now.saturating_sub(chunk_start_ns) >= CHUNK_INTERVAL_NS {
                    writer.flush().map_err(mcap_err(&path))?;
                    chunk_start_ns = now;
                }
            }
            ToWriter::Done(s) => {
                stats = s;
                break;
            }
        }
    }
    let missing: u64 = stats.iter().map(|c| c.missing).sum();
    let mut meta = BTreeMap::new();
    for c in &stats {
        meta.insert(
            c.topic.clone(),
            serde_json::to_string(c).unwrap_or_default(),
        );
    }
    meta.insert("messages".into(), messages.to_string());
    meta.insert("missing".into(), missing.to_string());
    writer
        .write_metadata(&Metadata {
            name: META_SUMMARY.to_string(),
            metadata: meta,
        })
        .map_err(mcap_err(&path))?;
    writer.finish().map_err(mcap_err(&path))?;
    drop(writer);
    let file_bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    Ok(RecordReport {
        path,
        channels: stats,
        messages,
        missing,
        file_bytes,
        first_log_time_ns: first_log,
        last_log_time_ns: last_log,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequence_accounting_counts_gaps_late_start_and_restarts() {
        let spec = ChannelSpec {
            kind: MessageKind::JointState,
            service: "x/joint_state".into(),
            role: Role::Plant,
        };
        let mut s = ChannelStats::new(&spec, 1024);
        for seq in [3, 4, 5, 9, 10, 12, 12, 1, 2] {
            s.observe(seq);
        }
        assert_eq!(s.received, 9);
        assert_eq!(s.first_seq, Some(3));
        assert_eq!(s.missed_before_first, 2);
        assert_eq!(s.missing, 3 + 1);
        assert_eq!(s.gaps, 2);
        assert_eq!(s.out_of_order, 2);
        assert_eq!(s.last_seq, 2);
    }

    #[test]
    fn a_deployment_has_eight_channels_under_its_root() {
        let c = channels(&ServiceNames::new("hfpc/x"));
        assert_eq!(c.len(), 8);
        assert!(c.iter().all(|s| s.service.starts_with("hfpc/x/")));
        assert_eq!(c[7].service, "hfpc/x/diagnostics/estimator");
    }
}
