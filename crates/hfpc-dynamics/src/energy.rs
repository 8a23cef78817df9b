//! Kinetic and potential energy (Pinocchio `computeKineticEnergy`, `computePotentialEnergy`).

use nalgebra::DVector;

use super::data::Data;
use super::kinematics::{forward_kinematics, forward_kinematics_velocity};
use hfpc_model::Model;

/// T = ½ Σ v_iᵀ I_i v_i (J).
pub fn kinetic_energy(model: &Model, data: &mut Data, q: &DVector<f64>, qd: &DVector<f64>) -> f64 {
    forward_kinematics_velocity(model, data, q, qd);
    (0..model.nv())
        .map(|i| 0.5 * data.v[i].dot(&model.inertias[i].mul_motion(&data.v[i])))
        .sum()
}

/// U = −Σ m_i gᵀ c_i with c_i the world COM of body i (Pinocchio's convention; J).
pub fn potential_energy(model: &Model, data: &mut Data, q: &DVector<f64>) -> f64 {
    forward_kinematics(model, data, q);
    (0..model.nv())
        .map(|i| {
            let ine = &model.inertias[i];
            -ine.mass * model.gravity.dot(&data.o_m_i[i].act_point(&ine.com()))
        })
        .sum()
}
