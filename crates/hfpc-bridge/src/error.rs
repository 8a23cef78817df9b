//! Errors of the bridge; each names the configuration key, the Zenoh operation or the service.

use hfpc_bus::BusError;

/// Why a bridge could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// A bridge option is invalid: the config key and the reason.
    #[error("{key}: {reason}")]
    Option {
        /// Dotted config key (`bridge.connect[0]`).
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// Zenoh refused an operation.
    #[error("zenoh {op} failed: {message}")]
    Zenoh {
        /// What was attempted.
        op: String,
        /// Zenoh's error.
        message: String,
    },
    /// The local bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The local service already has a publisher (a bridge or a service of the same root).
    #[error(
        "`{service}` already has its one publisher: another importer or a deployment uses \
         this root; give the import side its own runtime.service_root"
    )]
    RootInUse {
        /// Service name.
        service: String,
    },
}

impl BridgeError {
    pub(crate) fn option(key: impl Into<String>, reason: impl Into<String>) -> BridgeError {
        BridgeError::Option {
            key: key.into(),
            reason: reason.into(),
        }
    }
    pub(crate) fn zenoh(op: impl Into<String>, e: impl std::fmt::Display) -> BridgeError {
        BridgeError::Zenoh {
            op: op.into(),
            message: e.to_string(),
        }
    }
}
