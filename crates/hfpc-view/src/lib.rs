//! The live 3-D view of a deployment in Foxglove, and the Foxglove well-known channels of its
//! recordings (docs/telemetry.md, "Viewer").
//!
//! - [`wellknown`]: the Foxglove schemas hfpc writes (JSON encoding) and their JSON Schemas.
//! - [`robot`]: the URDF link tree and the URDF with a visual per link.
//! - [`scene`]: link frames, robot description and scene (plane, triangle, paths, force)
//!   from the bus messages.
//! - [`client`]: a minimal Foxglove protocol client (the benchmark's connected viewer).
//! - [`live`]: the Foxglove SDK WebSocket server fed from the bus (`hfpc view`,
//!   `hfpc run --foxglove`).
//! - [`record`]: the same scene as the recorder's derived channels (`--record`).
//!
//! This crate is never a dependency of the plant, the controller or the estimator
//! (tests/architecture.rs): the viewer only subscribes.

pub mod client;
pub mod live;
pub mod record;
pub mod robot;
pub mod scene;
pub mod wellknown;

pub use live::{LogClock, ViewReport, Viewer, ViewerOptions, DEFAULT_ADDR};
pub use record::RecordedScene;
pub use scene::{Emitted, SceneRates, SceneStream, WellKnown};

/// Viewer errors.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The robot model or task of the configuration cannot be drawn.
    #[error("viewer: {message}")]
    Model {
        /// What failed.
        message: String,
    },
    /// The `--foxglove` / `--addr` value is not an address.
    #[error("invalid address `{addr}`: {reason}")]
    Address {
        /// The value given.
        addr: String,
        /// Why.
        reason: String,
    },
    /// The WebSocket server failed.
    #[error("Foxglove server: {message}")]
    Server {
        /// What failed.
        message: String,
    },
    /// Transport failure.
    #[error(transparent)]
    Bus(#[from] hfpc_bus::BusError),
}
