//! The per-period computations of the deployment's nodes, shared by the single-process
//! experiment (`hfpc simulate`) and the services, so a lockstep run across processes gives the
//! same numbers: the plant, controller and estimator node cores, the telemetry table (one row
//! per control period) and the metrics of spec §9 computed from it.

pub mod identifiability;
pub mod metrics;
pub mod nodes;
pub mod telemetry;

pub use metrics::{summarize, RunInfo, Summary};
pub use nodes::{ControllerNode, ControllerStep, EstimatorNode, NodeError, PlantNode, PlantTruth};
pub use telemetry::{Telemetry, TelemetryLayout, TelemetrySample};
