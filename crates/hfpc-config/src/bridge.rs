//! The `[bridge]` section: the bus across hosts over Zenoh (`hfpc bridge`, docs/deploy.md).
//! Plain data here; `hfpc-bridge` checks the endpoints and services and names the key of every
//! refusal before anything starts.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Zenoh session mode of a bridge.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum BridgeMode {
    /// Sessions talk to each other directly.
    #[default]
    Peer,
    /// Through a Zenoh router named in `connect`.
    Client,
}

/// `[bridge]`: what `hfpc bridge export` (robot host) and `hfpc bridge import` (remote host)
/// carry and where.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BridgeConfig {
    /// `peer` (default) or `client`.
    #[serde(default)]
    pub mode: BridgeMode,
    /// Zenoh endpoints to listen on (`tcp/HOST:PORT`).
    #[serde(default)]
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to.
    #[serde(default)]
    pub connect: Vec<String>,
    /// Multicast and gossip scouting; off by default (only the endpoints above are reached).
    #[serde(default)]
    pub scouting: bool,
    /// Services carried from the robot: `joint_state`, `force_sensor`, `motor_command`,
    /// `applied_voltage`, `adaptation_signals`, `parameter_estimate`, `diagnostics` (all
    /// three roles). Default: all but `adaptation_signals`.
    #[serde(default = "default_services")]
    pub services: Vec<String>,
    /// Robot side: forward an enable from a remote host to the local bus (an e-stop always is).
    #[serde(default)]
    pub allow_remote_commands: bool,
    /// Import side: the robot's `runtime.service_root`; the local `runtime.service_root` is
    /// where its services appear on this host.
    #[serde(default)]
    pub remote_root: Option<String>,
    /// A Zenoh configuration file (JSON5) the session starts from: access control, TLS,
    /// timeouts (relative to this config file).
    #[serde(default)]
    pub zenoh_config: Option<PathBuf>,
}

fn default_services() -> Vec<String> {
    [
        "joint_state",
        "force_sensor",
        "motor_command",
        "applied_voltage",
        "parameter_estimate",
        "diagnostics",
    ]
    .map(String::from)
    .to_vec()
}

impl Default for BridgeConfig {
    fn default() -> Self {
        BridgeConfig {
            mode: BridgeMode::Peer,
            listen: Vec::new(),
            connect: Vec::new(),
            scouting: false,
            services: default_services(),
            allow_remote_commands: false,
            remote_root: None,
            zenoh_config: None,
        }
    }
}
