//! Composite-rigid-body algorithm (Featherstone's CRBA, Pinocchio `crba` in its default LOCAL
//! convention): the joint-space inertia matrix D(q) (paper eq. 1) from composite inertias
//! accumulated in the body frames.
//!
//! Leaf to root, for body i with composite inertia I^c_i (body i and everything it carries,
//! about its own origin): F = I^c_i S_i; D_ii = S_iᵀF; F is carried to each ancestor k in turn
//! (`X*` of the joint below k) and D_ki = D_ik = S_kᵀF; then I^c_i is added to its parent's,
//! moved by the joint placement. Only joint placements are needed (no world frames).

use nalgebra::{DMatrix, DVector};

use super::data::Data;
use super::joint_axis::{inertia_times_subspace, subspace_dot};
use super::kinematics::update_placements;
use hfpc_model::Model;

/// D(q), full symmetric, stored in `data.m`.
pub fn crba<'a>(model: &Model, data: &'a mut Data, q: &DVector<f64>) -> &'a DMatrix<f64> {
    super::data::check_len(model, q, "q");
    update_placements(model, data, q);
    let n = model.nv();
    data.ycrb[..n].copy_from_slice(&model.inertias[..n]);
    for i in (0..n).rev() {
        let mut f = inertia_times_subspace(model, i, &data.ycrb[i]);
        data.m[(i, i)] = subspace_dot(model, i, &f);
        let mut k = i;
        while let Some(p) = model.joints[k].parent {
            f = data.li_m_i[k].act_force(&f);
            k = p;
            let mki = subspace_dot(model, k, &f);
            data.m[(k, i)] = mki;
            data.m[(i, k)] = mki;
        }
        if let Some(p) = model.joints[i].parent {
            let y = data.li_m_i[i].act_inertia_compact(&data.ycrb[i]);
            data.ycrb[p] += y;
        }
    }
    &data.m
}
