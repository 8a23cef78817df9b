//! The task: the contact plane with its compliance frame, and the reference trajectory.

mod plane;

pub use plane::{ComplianceFrame, Plane};
