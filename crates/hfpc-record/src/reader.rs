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
}

fn push<T: BusMessage>(
    path: &Path,
    topic: &str,
    m: &mcap::Message<'_>,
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

impl Recording {
    /// Read and decode every message and metadata record of `path`.
    pub fn read(path: &Path) -> Result<Recording, RecordError> {
        let buf = std::fs::read(path).map_err(|source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mcap_err = |e: mcap::McapError| RecordError::Mcap {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut rec = Recording {
            path: path.to_path_buf(),
            ..Default::default()
        };
        let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
        for m in mcap::MessageStream::new(&buf).map_err(mcap_err)? {
            let m = m.map_err(mcap_err)?;
            let ch = channels.entry(m.channel.id).or_insert_with(|| ChannelInfo {
                id: m.channel.id,
                topic: m.channel.topic.clone(),
                schema_name: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                schema_encoding: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.encoding.clone())
                    .unwrap_or_default(),
                message_encoding: m.channel.message_encoding.clone(),
                messages: 0,
            });
            ch.messages += 1;
            let topic = ch.topic.clone();
            if ch.message_encoding != "json" {
                rec.foreign_messages += 1;
                continue;
            }
            match MessageKind::from_type_name(&ch.schema_name) {
                Some(MessageKind::JointState) => push(path, &topic, &m, &mut rec.joint_states)?,
                Some(MessageKind::ForceSensor) => push(path, &topic, &m, &mut rec.force)?,
                Some(MessageKind::MotorCommand) => push(path, &topic, &m, &mut rec.commands)?,
                Some(MessageKind::AdaptationSignals) => push(path, &topic, &m, &mut rec.signals)?,
                Some(MessageKind::ParameterEstimate) => push(path, &topic, &m, &mut rec.estimates)?,
                Some(MessageKind::NodeDiagnostics) => push(path, &topic, &m, &mut rec.diagnostics)?,
                None => rec.foreign_messages += 1,
            }
        }
        // Channels without messages are listed in the summary section.
        if let Some(summary) = mcap::Summary::read(&buf).map_err(mcap_err)? {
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
            for idx in &summary.metadata_indexes {
                let m = mcap::read::metadata(&buf, idx).map_err(mcap_err)?;
                rec.metadata.insert(m.name, m.metadata);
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
