//! Recursive Newton–Euler algorithm (Pinocchio `rnea`, `computeGeneralizedGravity`,
//! `nonLinearEffects`): τ = D(q)q̈ + C(q,q̇)q̇ + g(q) (paper eq. 1).

use nalgebra::DVector;

use super::data::{check_len, Data};
use super::joint_axis::{add_subspace, motion_cross_subspace, subspace_dot};
use super::kinematics::{update_joint_placements, update_placements};
use hfpc_model::{Model, Motion};

/// Forward pass of body velocities/accelerations (body frame). `with_gravity`: the base
/// accelerates at −g (gravity as a fictitious acceleration).
#[inline]
pub(crate) fn forward_pass(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    qdd: &DVector<f64>,
    with_gravity: bool,
) {
    update_placements(model, data, q);
    forward_pass_local(model, data, qd, qdd, with_gravity);
}

/// [`forward_pass`] with the joint placements only (`data.o_m_i` not updated): for the
/// recursions in body frames (the regressor).
#[inline]
pub(crate) fn forward_pass_joint_placements(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    qdd: &DVector<f64>,
    with_gravity: bool,
) {
    update_joint_placements(model, data, q);
    forward_pass_local(model, data, qd, qdd, with_gravity);
}

/// The velocity and acceleration recursion of [`forward_pass`] from `data.li_m_i`.
#[inline]
fn forward_pass_local(
    model: &Model,
    data: &mut Data,
    qd: &DVector<f64>,
    qdd: &DVector<f64>,
    with_gravity: bool,
) {
    let a0 = if with_gravity {
        Motion::new(-model.gravity, nalgebra::Vector3::zeros())
    } else {
        Motion::ZERO
    };
    for i in 0..model.nv() {
        let li = data.li_m_i[i];
        let (vp, ap) = match model.joints[i].parent {
            Some(p) => (data.v[p], data.a[p]),
            None => (Motion::ZERO, a0),
        };
        // v = X v_p + S q̇, a = (X a_p + S q̈) + v × S q̇.
        let mut v = li.act_inv_motion(&vp);
        add_subspace(model, i, qd[i], &mut v);
        data.v[i] = v;
        let mut a = li.act_inv_motion(&ap);
        add_subspace(model, i, qdd[i], &mut a);
        data.a[i] = a + motion_cross_subspace(model, &v, i, qd[i]);
    }
}

/// Inverse dynamics: τ = D q̈ + C q̇ + g, stored in `data.tau`.
pub fn rnea<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    qdd: &DVector<f64>,
) -> &'a DVector<f64> {
    check_len(model, q, "q");
    check_len(model, qd, "qd");
    check_len(model, qdd, "qdd");
    forward_pass(model, data, q, qd, qdd, true);
    let n = model.nv();
    for i in 0..n {
        let ine = &model.inertias[i];
        let v = data.v[i];
        data.f[i] = ine.mul_motion(&data.a[i]) + v.cross_force(&ine.mul_motion(&v));
    }
    for i in (0..n).rev() {
        data.tau[i] = subspace_dot(model, i, &data.f[i]);
        if let Some(p) = model.joints[i].parent {
            let fp = data.li_m_i[i].act_force(&data.f[i]);
            data.f[p] += fp;
        }
    }
    &data.tau
}

/// Gravity torques g(q) (RNEA at q̇ = q̈ = 0), stored in `data.tau`.
pub fn compute_generalized_gravity<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &DVector<f64>,
) -> &'a DVector<f64> {
    let zeros = std::mem::take(&mut data.zeros);
    rnea(model, data, q, &zeros, &zeros);
    data.zeros = zeros;
    &data.tau
}

/// Nonlinear effects h(q, q̇) = C(q,q̇)q̇ + g(q) (RNEA at q̈ = 0), stored in `data.tau`.
pub fn nonlinear_effects<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
) -> &'a DVector<f64> {
    let zeros = std::mem::take(&mut data.zeros);
    rnea(model, data, q, qd, &zeros);
    data.zeros = zeros;
    &data.tau
}
