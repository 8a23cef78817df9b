//! The experiment of the paper in one process: per-period node cores (shared with the
//! multi-process services), the runner, the spec §9 metrics, telemetry and plots.

pub mod metrics;
pub mod plots;
pub mod telemetry;

pub use metrics::{summarize, RunInfo, Summary};
pub use telemetry::{Telemetry, TelemetryLayout, TelemetrySample};
