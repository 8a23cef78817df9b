//! The experiment of the paper in one process: per-period node cores (shared with the
//! multi-process services), the runner, the spec §9 metrics, telemetry and plots.

pub mod metrics;
pub mod nodes;
pub mod plots;
pub mod runner;
pub mod telemetry;

pub use metrics::{summarize, RunInfo, Summary};
pub use nodes::{ControllerNode, ControllerStep, EstimatorNode, NodeError, PlantNode, PlantTruth};
pub use runner::{Comparison, ComparisonOutput, Experiment, ExperimentError, RunOutput};
pub use telemetry::{Telemetry, TelemetryLayout, TelemetrySample};
