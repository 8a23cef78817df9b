//! Telemetry of a deployment on the bus: MCAP recordings of every message, figures from a
//! recording, and replay of the recorded plant.
//!
//! - [`codec`]: JSON encoding and JSON Schema of every bus message (Foxglove / PlotJuggler
//!   read `jsonschema` + `json` channels natively), generated from the message declarations
//!   of `hfpc_msgs` (its `codec`, re-exported).
//! - [`derived`]: channels computed from the messages while recording (the Foxglove scene).
//! - [`recorder`]: subscribe to every service under the root, write MCAP, count sequence gaps.
//! - [`reader`]: read a recording back into bus messages.
//! - [`table`]: the experiment's telemetry table (figures 2–7, spec §9 metrics) rebuilt from a
//!   recording.
//! - [`timing`]: the timing figure (wakeup latency and deadline misses per service).
//! - [`replay`]: republish the recorded plant messages at the recorded pace.

pub mod codec;
pub mod derived;
pub mod reader;
pub mod recorder;
pub mod replay;

pub use codec::{BusMessage, CodecError, MessageKind};
pub use derived::{BusRef, Derived, DerivedChannel, DerivedMessage};
pub use reader::{ChannelInfo, Recording, Stamped, TornTail};
pub use recorder::{
    channels, ChannelSpec, ChannelStats, RecordError, RecordReport, Recorder, RecorderOptions,
    META_CONFIG, META_RECORDING, META_SUMMARY,
};

use std::collections::BTreeMap;
use std::path::Path;

/// The `hfpc.config` metadata record of a run: the configuration file's absolute path, its
/// TOML text, the `--set` overrides (JSON list), and what else the caller knows (mode,
/// duration), so `hfpc plot` can rebuild the deployment from the recording alone.
pub fn config_metadata(
    config: &Path,
    overrides: &[String],
    extra: &[(&str, String)],
) -> Result<(String, BTreeMap<String, String>), RecordError> {
    let io = |source| RecordError::Io {
        path: config.to_path_buf(),
        source,
    };
    let path = std::fs::canonicalize(config).map_err(io)?;
    let toml = std::fs::read_to_string(&path).map_err(io)?;
    let mut m = BTreeMap::new();
    m.insert("path".to_string(), path.display().to_string());
    m.insert("toml".to_string(), toml);
    m.insert(
        "overrides".to_string(),
        serde_json::to_string(overrides).unwrap_or_else(|_| "[]".into()),
    );
    for (k, v) in extra {
        m.insert((*k).to_string(), v.clone());
    }
    Ok((META_CONFIG.to_string(), m))
}
