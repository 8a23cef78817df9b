//! What the bridge carries and under which Zenoh keys: `hfpc/<root>/<service>`, where
//! `<root>/<service>` is the iceoryx2 service name (docs/bus.md).

use crate::BridgeError;
use hfpc_msgs::codec::MessageKind;
use hfpc_msgs::{Role, ServiceNames};

/// First chunk of every hfpc key expression on Zenoh.
pub const WIRE_PREFIX: &str = "hfpc";

/// Payload of an e-stop on `hfpc/<root>/safety`.
pub const ESTOP_PAYLOAD: &[u8] = b"estop";
/// Payload of an enable request on `hfpc/<root>/safety`.
pub const ENABLE_PAYLOAD: &[u8] = b"enable";

/// A bus service the bridge may carry from the robot to remote hosts (`bridge.services`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Carried {
    /// `<root>/joint_state`.
    JointState,
    /// `<root>/force_sensor`.
    ForceSensor,
    /// `<root>/motor_command`.
    MotorCommand,
    /// `<root>/applied_voltage`.
    AppliedVoltage,
    /// `<root>/adaptation_signals` (2.7 kB a period: not carried by default).
    AdaptationSignals,
    /// `<root>/parameter_estimate`.
    ParameterEstimate,
    /// `<root>/diagnostics/<role>` of the three roles.
    Diagnostics,
}

impl Carried {
    /// Every service, in the order of a recording.
    pub const ALL: [Carried; 7] = [
        Carried::JointState,
        Carried::ForceSensor,
        Carried::MotorCommand,
        Carried::AppliedVoltage,
        Carried::AdaptationSignals,
        Carried::ParameterEstimate,
        Carried::Diagnostics,
    ];
    /// What `bridge.services` carries when it is not set: all but the adaptation signals.
    pub const DEFAULT: [Carried; 6] = [
        Carried::JointState,
        Carried::ForceSensor,
        Carried::MotorCommand,
        Carried::AppliedVoltage,
        Carried::ParameterEstimate,
        Carried::Diagnostics,
    ];

    /// The name in `bridge.services`.
    pub fn name(self) -> &'static str {
        match self {
            Carried::JointState => "joint_state",
            Carried::ForceSensor => "force_sensor",
            Carried::MotorCommand => "motor_command",
            Carried::AppliedVoltage => "applied_voltage",
            Carried::AdaptationSignals => "adaptation_signals",
            Carried::ParameterEstimate => "parameter_estimate",
            Carried::Diagnostics => "diagnostics",
        }
    }

    /// Parse a name of `bridge.services`.
    pub fn parse(name: &str) -> Option<Carried> {
        Carried::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The channels (service, kind, publishing role) of this service under `names`.
    pub fn channels(self, names: &ServiceNames) -> Vec<Channel> {
        let one = |service: String, kind, role| vec![Channel::new(names, service, kind, role)];
        match self {
            Carried::JointState => one(names.joint_state(), MessageKind::JointState, Role::Plant),
            Carried::ForceSensor => {
                one(names.force_sensor(), MessageKind::ForceSensor, Role::Plant)
            }
            Carried::MotorCommand => one(
                names.motor_command(),
                MessageKind::MotorCommand,
                Role::Controller,
            ),
            Carried::AppliedVoltage => one(
                names.applied_voltage(),
                MessageKind::MotorCommand,
                Role::Plant,
            ),
            Carried::AdaptationSignals => one(
                names.adaptation_signals(),
                MessageKind::AdaptationSignals,
                Role::Controller,
            ),
            Carried::ParameterEstimate => one(
                names.parameter_estimate(),
                MessageKind::ParameterEstimate,
                Role::Estimator,
            ),
            Carried::Diagnostics => Role::ALL
                .into_iter()
                .map(|r| Channel::new(names, names.diagnostics(r), MessageKind::NodeDiagnostics, r))
                .collect(),
        }
    }
}

/// One carried bus service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    /// iceoryx2 service name (`<root>/joint_state`).
    pub service: String,
    /// The service name below the root (`joint_state`, `diagnostics/plant`).
    pub relative: String,
    /// Message kind.
    pub kind: MessageKind,
    /// The role that publishes it on the robot's bus.
    pub role: Role,
}

impl Channel {
    fn new(names: &ServiceNames, service: String, kind: MessageKind, role: Role) -> Channel {
        let relative = service
            .strip_prefix(names.root())
            .map(|s| s.trim_start_matches('/').to_string())
            .unwrap_or_else(|| service.clone());
        Channel {
            service,
            relative,
            kind,
            role,
        }
    }
}

/// The Zenoh keys of one deployment root: `hfpc/<root>/...`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeySpace {
    base: String,
}

impl KeySpace {
    /// Keys of `root`; refused (naming `key`) when the root is not a valid Zenoh key
    /// expression of plain chunks (no `*`, `$`, `?`, `#`, empty chunk).
    pub fn new(root: &str, key: &str) -> Result<KeySpace, BridgeError> {
        let root = root.trim_matches('/');
        if root.is_empty() {
            return Err(BridgeError::option(key, "must not be empty"));
        }
        if let Some(bad) = root.chars().find(|c| matches!(c, '*' | '$' | '?' | '#')) {
            return Err(BridgeError::option(
                key,
                format!("`{root}` holds `{bad}`, which a Zenoh key chunk may not"),
            ));
        }
        if root.split('/').any(str::is_empty) {
            return Err(BridgeError::option(
                key,
                format!("`{root}` has an empty path chunk (`//`)"),
            ));
        }
        let base = format!("{WIRE_PREFIX}/{root}");
        zenoh::key_expr::KeyExpr::try_from(base.clone())
            .map_err(|e| BridgeError::option(key, format!("`{base}` is not a Zenoh key: {e}")))?;
        Ok(KeySpace { base })
    }
    /// `hfpc/<root>/<relative>`.
    pub fn key(&self, relative: &str) -> String {
        format!("{}/{relative}", self.base)
    }
    /// `hfpc/<root>/**`: everything of this root.
    pub fn all(&self) -> String {
        format!("{}/**", self.base)
    }
    /// `hfpc/<root>/safety`: the one key the robot's bridge takes from the wire.
    pub fn safety(&self) -> String {
        self.key("safety")
    }
    /// The part of `key` below `hfpc/<root>/`, if it is under this root.
    pub fn relative<'a>(&self, key: &'a str) -> Option<&'a str> {
        key.strip_prefix(self.base.as_str())?.strip_prefix('/')
    }
}

/// The channels of `carried` under `names`, each once.
pub fn channels_of(carried: &[Carried], names: &ServiceNames) -> Vec<Channel> {
    let mut set: Vec<Carried> = carried.to_vec();
    set.sort();
    set.dedup();
    set.into_iter().flat_map(|c| c.channels(names)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_mirror_the_service_names() {
        let names = ServiceNames::new("hfpc/paper4dof");
        let ks = KeySpace::new("hfpc/paper4dof", "runtime.service_root").unwrap();
        let ch = channels_of(&Carried::DEFAULT, &names);
        let keys: Vec<String> = ch.iter().map(|c| ks.key(&c.relative)).collect();
        assert_eq!(
            keys,
            [
                "hfpc/hfpc/paper4dof/joint_state",
                "hfpc/hfpc/paper4dof/force_sensor",
                "hfpc/hfpc/paper4dof/motor_command",
                "hfpc/hfpc/paper4dof/applied_voltage",
                "hfpc/hfpc/paper4dof/parameter_estimate",
                "hfpc/hfpc/paper4dof/diagnostics/plant",
                "hfpc/hfpc/paper4dof/diagnostics/controller",
                "hfpc/hfpc/paper4dof/diagnostics/estimator",
            ]
        );
        assert_eq!(
            ks.relative("hfpc/hfpc/paper4dof/diagnostics/plant"),
            Some("diagnostics/plant")
        );
        assert_eq!(ks.relative("hfpc/hfpc/paper4dofx/joint_state"), None);
    }

    #[test]
    fn a_root_that_is_no_key_is_refused_by_name() {
        for bad in ["a/*/b", "a//b", "", "x$y"] {
            let e = KeySpace::new(bad, "bridge.remote_root").unwrap_err();
            assert!(e.to_string().starts_with("bridge.remote_root: "), "{e}");
        }
    }
}
