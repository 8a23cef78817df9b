//! What a recording is turned into: the telemetry table and metrics of the run it captured, and
//! the timing figure of its diagnostics.

pub mod table;
pub mod timing;
