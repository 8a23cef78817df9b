//! Reading an hfpc MCAP recording back into bus messages.
//!
//! Channels are recognised by their schema name (the message type name), so a recording of
//! any service root reads the same. Messages keep their MCAP log time (receive time) and
//! publish time (message stamp).

use super::codec::{BusMessage, MessageKind};
use super::recorder::{RecordError, META_CONFIG};
use hfpc_bus::{
    AdaptationSignals, ForceSensor, JointState, MotorCommand, NodeDiagnostics, ParameterEstimate,
    Role,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A message with its MCAP times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped<T> {
    /// MCAP log time: receive time (CLOCK_MONOTONIC ns).
    pub log_time_ns: u64,
    /// MCAP publish time: the message's `header.stamp_ns`.
    pub publish_time_ns: u64,
    /// The message.
    pub msg: T,
}

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// MCAP channel id.
    pub id: u16,
    /// Topic (iceoryx2 service name).
    pub topic: String,
    /// Schema name (type name), "" without a schema.
    pub schema_name: String,
    /// Schema encoding (`jsonschema`).
    pub schema_encoding: String,
    /// Message encoding (`json`).
    pub message_encoding: String,
    /// Messages read on this channel.
    pub messages: u64,
}

/// A recording, decoded.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The file.
    pub path: PathBuf,
    /// Channels, by id.
    pub channels: Vec<ChannelInfo>,
    /// Joint states in file order.
    pub joint_states: Vec<Stamped<JointState>>,
    /// Force samples.
    pub force: Vec<Stamped<ForceSensor>>,
    /// Motor commands.
    pub commands: Vec<Stamped<MotorCommand>>,
    /// Adaptation signals.
    pub signals: Vec<Stamped<AdaptationSignals>>,
    /// Parameter estimates.
    pub estimates: Vec<Stamped<ParameterEstimate>>,
    /// Diagnostics of every role.
    pub diagnostics: Vec<Stamped<NodeDiagnostics>>,
    /// Messages on channels that are not hfpc bus types (kept count only).
    pub foreign_messages: u64,
    /// Metadata records: name → key/value map.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Set when the file was cut short: what was read and what was lost.
    pub torn: Option<TornTail>,
}

/// Where a recording stops being readable: the writer was killed (or the disk filled) before
/// it finished the file. Everything up to `readable_bytes` (the end of the last complete
/// record) was read; the rest is lost.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TornTail {
    /// Bytes read: the end of the last complete record of the data section.
    pub readable_bytes: u64,
    /// Bytes after it that could not be read (a chunk cut short, never a whole one).
    pub lost_bytes: u64,
    /// Why reading stopped there.
    pub reason: String,
}

impl std::fmt::Display for TornTail {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the recording was cut short ({}): read up to byte {}; the {} bytes after it, the \
             messages its writer had not yet closed into a chunk (at most 0.5 s of them) and the \
             summary are lost",
            self.reason, self.readable_bytes, self.lost_bytes
        )
    }
}

/// A message as it is read, before decoding.
struct Raw {
    channel_id: u16,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

/// Schemas and channels seen so far in the data section.
#[derive(Default)]
struct Links {
    schemas: BTreeMap<u16, (String, String)>,
    channels: BTreeMap<u16, ChannelInfo>,
}

impl Links {
    fn record(&mut self, r: &mcap::records::Record<'_>) {
        use mcap::records::Record;
        match r {
            Record::Schema { header, .. } => {
                self.schemas
                    .insert(header.id, (header.name.clone(), header.encoding.clone()));
            }
            Record::Channel(c) => {
                let (schema_name, schema_encoding) =
                    self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                self.channels.entry(c.id).or_insert_with(|| ChannelInfo {
                    id: c.id,
                    topic: c.topic.clone(),
                    schema_name,
                    schema_encoding,
                    message_encoding: c.message_encoding.clone(),
                    messages: 0,
                });
            }
            _ => {}
        }
    }
}

fn push<T: BusMessage>(
    path: &Path,
    topic: &str,
    m: &Raw,
    out: &mut Vec<Stamped<T>>,
) -> Result<(), RecordError> {
    let msg = T::decode_json(&m.data).map_err(|source| RecordError::Codec {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        source,
    })?;
    out.push(Stamped {
        log_time_ns: m.log_time,
        publish_time_ns: m.publish_time,
        msg,
    });
    Ok(())
}

/// One top-level record: opcode, u64 LE length, body (MCAP §records).
const RECORD_PREFIX: usize = 9;

/// The records of one complete chunk, or why they cannot be read.
fn chunk_records(
    header: mcap::records::ChunkHeader,
    data: &[u8],
    links: &mut Links,
    out: &mut Vec<Raw>,
) -> Result<(), mcap::McapError> {
    use mcap::records::Record;
    for r in mcap::read::ChunkReader::new(header, data)? {
        let r = r?;
        links.record(&r);
        if let Record::Message { header, data } = r {
            out.push(Raw {
                channel_id: header.channel_id,
                log_time: header.log_time,
                publish_time: header.publish_time,
                data: data.into_owned(),
            });
        }
    }
    Ok(())
}

impl Recording {
    /// Read and decode every message and metadata record of `path`. A file cut short (its
    /// writer killed, the disk full) is read up to its last complete chunk, as `mcap recover`
    /// does, and [`Recording::torn`] says what was lost.
    pub fn read(path: &Path) -> Result<Recording, RecordError> {
        use mcap::records::{op, Record};
        let buf = std::fs::read(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mcap_err = |message: String| RecordError::Mcap {
            path: path.to_path_buf(),
            message,
        };
        if buf.len() < mcap::MAGIC.len() || &buf[..mcap::MAGIC.len()] != mcap::MAGIC {
            return Err(mcap_err("not an MCAP file (no magic bytes)".into()));
        }
        let mut rec = Recording {
            path: path.to_path_buf(),
            ..Default::default()
        };
        let mut links = Links::default();
        let mut raws: Vec<Raw> = Vec::new();
        let mut at = mcap::MAGIC.len();
        let mut complete = false;
        let mut torn_reason = None;
        while at < buf.len() {
            let Some(prefix) = buf.get(at..at + RECORD_PREFIX) else {
                torn_reason = Some("it ends inside a record header".to_string());
                break;
            };
            let opcode = prefix[0];
            let mut len_bytes = [0_u8; 8];
            len_bytes.copy_from_slice(&prefix[1..]);
            let len = u64::from_le_bytes(len_bytes);
            let body_end = (at + RECORD_PREFIX)
                .checked_add(usize::try_from(len).unwrap_or(usize::MAX))
                .filter(|&e| e <= buf.len());
            let Some(body_end) = body_end else {
                torn_reason = Some(if opcode == op::CHUNK && len == u64::MAX {
                    // The writer streams a chunk under a placeholder length and writes the real
                    // one when it closes the chunk.
                    "it ends inside the chunk being written".to_string()
                } else {
                    format!("it ends inside a record of {len} bytes (opcode {opcode:#04x})")
                });
                break;
            };
            let body = &buf[at + RECORD_PREFIX..body_end];
            if opcode == op::DATA_END || opcode == op::FOOTER {
                // The data section is over: the file was finished.
                complete = true;
                at = body_end;
                break;
            }
            let record = match mcap::read::parse_record(opcode, body) {
                Ok(r) => r,
                Err(e) => {
                    torn_reason = Some(format!("a damaged record (opcode {opcode:#04x}): {e}"));
                    break;
                }
            };
            links.record(&record);
            match record {
                Record::Chunk { header, data } => {
                    let mut chunk = Vec::new();
                    if let Err(e) = chunk_records(header, &data, &mut links, &mut chunk) {
                        torn_reason = Some(format!("a damaged chunk: {e}"));
                        break;
                    }
                    raws.append(&mut chunk);
                }
                Record::Message { header, data } => raws.push(Raw {
                    channel_id: header.channel_id,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                }),
                Record::Metadata(m) => {
                    rec.metadata.insert(m.name, m.metadata);
                }
                _ => {}
            }
            at = body_end;
        }
        if !complete {
            rec.torn = Some(TornTail {
                readable_bytes: at as u64,
                lost_bytes: (buf.len() - at) as u64,
                reason: torn_reason.unwrap_or_else(|| "it has no data end record".into()),
            });
        }
        for m in &raws {
            let Some(ch) = links.channels.get_mut(&m.channel_id) else {
                return Err(mcap_err(format!(
                    "a message on channel {} that no channel record declares",
                    m.channel_id
                )));
            };
            ch.messages += 1;
            let topic = ch.topic.clone();
            if ch.message_encoding != "json" {
                rec.foreign_messages += 1;
                continue;
            }
            match MessageKind::from_type_name(&ch.schema_name) {
                Some(MessageKind::JointState) => push(path, &topic, m, &mut rec.joint_states)?,
                Some(MessageKind::ForceSensor) => push(path, &topic, m, &mut rec.force)?,
                Some(MessageKind::MotorCommand) => push(path, &topic, m, &mut rec.commands)?,
                Some(MessageKind::AdaptationSignals) => push(path, &topic, m, &mut rec.signals)?,
                Some(MessageKind::ParameterEstimate) => push(path, &topic, m, &mut rec.estimates)?,
                Some(MessageKind::NodeDiagnostics) => push(path, &topic, m, &mut rec.diagnostics)?,
                None => rec.foreign_messages += 1,
            }
        }
        let mut channels = links.channels;
        // Channels without messages are listed in the summary section (a finished file only).
        if complete {
            if let Some(summary) = mcap::Summary::read(&buf).map_err(|e| mcap_err(e.to_string()))? {
                for (id, c) in &summary.channels {
                    channels.entry(*id).or_insert_with(|| ChannelInfo {
                        id: *id,
                        topic: c.topic.clone(),
                        schema_name: c
                            .schema
                            .as_ref()
                            .map(|s| s.name.clone())
                            .unwrap_or_default(),
                        schema_encoding: c
                            .schema
                            .as_ref()
                            .map(|s| s.encoding.clone())
                            .unwrap_or_default(),
                        message_encoding: c.message_encoding.clone(),
                        messages: 0,
                    });
                }
            }
        }
        rec.channels = channels.into_values().collect();
        Ok(rec)
    }

    /// The channel of `topic`.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.topic == topic)
    }

    /// Diagnostics of one role, in order.
    pub fn diagnostics_of(&self, role: Role) -> impl Iterator<Item = &Stamped<NodeDiagnostics>> {
        self.diagnostics
            .iter()
            .filter(move |d| d.msg.role == role as u32)
    }

    /// The deployment configuration recorded with the run (`hfpc.config`): its TOML text, the
    /// file it was read from and the `--set` overrides.
    pub fn config_source(&self) -> Result<(String, PathBuf, Vec<String>), RecordError> {
        let m = self
            .metadata
            .get(META_CONFIG)
            .ok_or_else(|| RecordError::Content {
                path: self.path.clone(),
                message: format!(
                    "no `{META_CONFIG}` metadata (not recorded by hfpc record / hfpc run --record); pass --config"
                ),
            })?;
        let get = |k: &str| {
            m.get(k).cloned().ok_or_else(|| RecordError::Content {
                path: self.path.clone(),
                message: format!("`{META_CONFIG}` metadata has no `{k}`"),
            })
        };
        let overrides: Vec<String> =
            serde_json::from_str(&get("overrides")?).map_err(|e| RecordError::Content {
                path: self.path.clone(),
                message: format!("`{META_CONFIG}.overrides` is not a JSON list: {e}"),
            })?;
        Ok((get("toml")?, PathBuf::from(get("path")?), overrides))
    }
}
