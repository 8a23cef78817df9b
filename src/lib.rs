//! hfpc — adaptive hybrid force-position control of a robot arm driven by DC motors.
//!
//! Layers (each module holds one thing):
//! - [`model`]: the robot description (URDF → kinematic chain with inertias, locked joints).
//! - [`dynamics`]: rigid-body algorithms on that chain (FK, Jacobian, RNEA, CRBA, ABA, regressor,
//!   base parameters) and the [`dynamics::ArmDynamics`] interface the plant and controllers use
//!   ([`dynamics::Arm`] implements it for a URDF model with a tool frame).
//! - [`cli`]: the `hfpc` subcommands (`src/main.rs` only dispatches).
#![forbid(unsafe_op_in_unsafe_fn)]

pub mod bench;
pub mod bus;
pub mod cli;
pub mod config;
pub mod control;
pub mod dynamics;
pub mod experiment;
pub mod model;
pub mod plant;
pub mod record;
pub mod rt;
pub mod task;
