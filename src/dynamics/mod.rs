//! Rigid-body dynamics of a serial chain.

mod arm;

pub use arm::ArmDynamics;
