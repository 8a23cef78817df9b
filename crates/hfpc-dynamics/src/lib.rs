//! Rigid-body dynamics of a serial chain (one file per algorithm, Pinocchio names), the
//! [`ArmDynamics`] interface and its implementation [`Arm`].
//!
//! Conventions: body frames = joint frames (URDF child link frames); spatial vectors linear
//! part first; frame Jacobians in LOCAL_WORLD_ALIGNED; gravity (0, 0, −9.81).

mod aba;
mod arm;
mod arm_model;
pub mod base_params;
pub mod closed_form;
mod coriolis;
mod crba;
mod data;
mod derivatives;
mod energy;
mod jacobian;
mod joint_axis;
mod kinematics;
mod regressor;
mod rnea;

pub use aba::aba;
pub use arm::{ArmDynamics, ToolKinematicsOut, ToolPointOut};
pub use arm_model::Arm;
pub use base_params::{BaseParameters, NamedBaseParameters, ReductionOptions};
pub use coriolis::{compute_coriolis_matrix, mass_coriolis_gravity};
pub use crba::crba;
pub use data::{motion_subspace, Data};
pub use derivatives::{
    bias_frame_acceleration_rate, frame_acceleration_directional_derivative,
    rnea_directional_derivative, rnea_frame_acceleration_directional_derivative,
};
pub use energy::{kinetic_energy, potential_energy};
pub use jacobian::{
    compute_frame_jacobian, frame_classical_acceleration, frame_jacobian_from_data,
    frame_jacobian_time_variation, frame_jacobian_time_variation_from_data,
};
pub use kinematics::{forward_kinematics, forward_kinematics_velocity, frame_placement};
pub use regressor::{joint_torque_regressor, standard_parameters};
pub use rnea::{compute_generalized_gravity, nonlinear_effects, rnea};
