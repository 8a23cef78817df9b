//! The task: the contact plane with its compliance frame, the triangle and the reference
//! trajectory (spec §4).

pub mod params;
mod plane;
mod reference;
mod triangle;

pub use params::{ExcitationConfig, Profile, TaskConfig};
pub use plane::{ComplianceFrame, Plane};
pub use reference::{Reference, ReferenceSample};
pub use triangle::Triangle;

/// A task definition that cannot be used; names the config key and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// A task parameter is out of range.
    #[error("config key `{key}`: {message}")]
    Invalid {
        /// Dotted config key (e.g. `task.ramp_time_s`).
        key: String,
        /// Why it was refused.
        message: String,
    },
}

impl TaskError {
    pub(crate) fn invalid(key: impl Into<String>, message: impl Into<String>) -> TaskError {
        TaskError::Invalid {
            key: key.into(),
            message: message.into(),
        }
    }
}
