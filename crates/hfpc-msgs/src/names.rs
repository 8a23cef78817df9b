//! Service names under a deployment root, the roles, and the quality-of-service constants
//! every party must agree on (iceoryx2 refuses an open whose QoS differs from the creator's).

contract_consts! {
    /// The quality-of-service settings every party opens the services with.
    pub const QOS;
    /// Maximum subscribers per service (controller, estimator, launcher, `hfpc stats`, tools).
    pub const MAX_SUBSCRIBERS: usize = 16;
    /// Maximum nodes per service.
    pub const MAX_NODES: usize = 32;
    /// Queue depth of the adaptation-signal service (the estimator consumes every message).
    pub const SIGNALS_QUEUE_DEPTH: usize = 8;
    /// `subscriber_max_buffer_size` of every service: the deepest subscriber queue a party may
    /// ask for. The live parties ask for 1 ("latest value", [`create_subscriber`]) or
    /// [`SIGNALS_QUEUE_DEPTH`] (the estimator); a recorder (`hfpc record`) asks for this
    /// depth so that it loses no message while it writes (iceoryx2 fixes the maximum when the
    /// service is created, so every party must agree on it).
    pub const RECORDER_BUFFER_DEPTH: usize = 1024;
    /// Maximum notifiers of the wake-up event of a data service (its publisher and spares).
    pub const MAX_NOTIFIERS: usize = 4;
    /// Maximum notifiers of the `<root>/safety` event (the services, `hfpc estop`, `hfpc enable`,
    /// tools).
    pub const SAFETY_MAX_NOTIFIERS: usize = 16;
}

/// The three services of a deployment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
#[repr(u32)]
pub enum Role {
    /// Plant simulator (clock master in real-time mode).
    Plant = 1,
    /// Hybrid force-position controller.
    Controller = 2,
    /// Parameter estimator.
    Estimator = 3,
}

impl Role {
    /// Lower-case name of a role value; `None` for unknown values.
    pub fn name_of(v: u32) -> Option<&'static str> {
        Role::from_u32(v).map(Role::name)
    }

    /// All roles, in start-up dependency order (estimator, controller, plant).
    pub const ALL: [Role; 3] = [Role::Plant, Role::Controller, Role::Estimator];

    /// Lower-case name (`plant`, `controller`, `estimator`).
    pub fn name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Controller => "controller",
            Role::Estimator => "estimator",
        }
    }
    /// Executable name of the role's daemon.
    pub fn executable(self) -> &'static str {
        match self {
            Role::Plant => "hfpc-plant",
            Role::Controller => "hfpc-controller",
            Role::Estimator => "hfpc-estimator",
        }
    }
    /// Decode.
    pub fn from_u32(v: u32) -> Option<Role> {
        match v {
            1 => Some(Role::Plant),
            2 => Some(Role::Controller),
            3 => Some(Role::Estimator),
            _ => None,
        }
    }
}

/// The directory of the diagnostics services under the root (`<root>/diagnostics/<role>`).
pub const DIAGNOSTICS_DIR: &str = "diagnostics";

/// The service-name methods of [`ServiceNames`] whose name is `<root>/<method name>`, and the
/// table [`ServiceNames::SERVICES`] of them (for the generated mirrors).
macro_rules! root_services {
    ($($(#[doc = $doc:literal])* $name:ident,)*) => {
        impl ServiceNames {
            $(
                $(#[doc = $doc])*
                pub fn $name(&self) -> String {
                    format!("{}/{}", self.root, stringify!($name))
                }
            )*
            /// The services named `<root>/<name>`: name and doc lines.
            pub const SERVICES: &'static [(&'static str, &'static [&'static str])] =
                &[$((stringify!($name), &[$($doc),*])),*];
        }
    };
}

root_services! {
    /// `<root>/joint_state` ([`JointState`](crate::JointState), plant; also the sample-ready event).
    joint_state,
    /// `<root>/force_sensor` ([`ForceSensor`](crate::ForceSensor), plant).
    force_sensor,
    /// `<root>/motor_command` ([`MotorCommand`](crate::MotorCommand), controller; also its event).
    motor_command,
    /// `<root>/adaptation_signals` ([`AdaptationSignals`](crate::AdaptationSignals), controller; also its event).
    adaptation_signals,
    /// `<root>/parameter_estimate` ([`ParameterEstimate`](crate::ParameterEstimate), estimator; also its event).
    parameter_estimate,
    /// `<root>/safety`: event service of the e-stop and re-enable requests
    /// ([`SAFETY_EVENT_ESTOP`](crate::SAFETY_EVENT_ESTOP),
    /// [`SAFETY_EVENT_ENABLE`](crate::SAFETY_EVENT_ENABLE)); any process may notify.
    safety,
    /// `<root>/applied_voltage` ([`MotorCommand`](crate::MotorCommand), plant): the
    /// voltages the drives hold at each sample (after saturation, zero when stopped).
    applied_voltage,
}

/// Service names under a root (`runtime.service_root`, e.g. `hfpc/paper4dof`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    root: String,
}

impl ServiceNames {
    /// Names under `root` (no leading or trailing `/`).
    pub fn new(root: &str) -> Self {
        ServiceNames {
            root: root.trim_matches('/').to_string(),
        }
    }
    /// The root.
    pub fn root(&self) -> &str {
        &self.root
    }
    /// `<root>/diagnostics/<role>` ([`NodeDiagnostics`](crate::NodeDiagnostics)).
    pub fn diagnostics(&self, role: Role) -> String {
        format!("{}/{DIAGNOSTICS_DIR}/{}", self.root, role.name())
    }
}
