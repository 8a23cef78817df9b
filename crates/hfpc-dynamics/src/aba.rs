//! Articulated-body algorithm (Featherstone; Pinocchio `aba`): forward dynamics
//! q̈ = D(q)⁻¹(τ − C(q,q̇)q̇ − g(q)) in O(n), body-frame 6×6 articulated inertias.

use nalgebra::{DVector, Vector3, Vector6};

use super::data::{check_len, motion_subspace, Data};
use super::kinematics::update_placements;
use hfpc_model::{Force, Model, Motion};

/// Joint accelerations for torques `tau`, stored in `data.ddq`.
pub fn aba<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    tau: &DVector<f64>,
) -> &'a DVector<f64> {
    check_len(model, q, "q");
    check_len(model, qd, "qd");
    check_len(model, tau, "tau");
    let n = model.nv();
    // Pass 1: kinematics, velocity-product terms, rigid-body inertias and bias forces.
    update_placements(model, data, q);
    for i in 0..n {
        let li = data.li_m_i[i];
        let vj = motion_subspace(model, i).scale(qd[i]);
        let v = match model.joints[i].parent {
            Some(p) => li.act_inv_motion(&data.v[p]) + vj,
            None => vj,
        };
        data.v[i] = v;
        data.c[i] = v.cross_motion(&vj);
        let ine = &model.inertias[i];
        data.ia[i] = ine.to_matrix();
        data.pa[i] = v.cross_force(&ine.mul_motion(&v)).to_vector();
    }
    // Pass 2: articulated inertias, leaf to root.
    for i in (0..n).rev() {
        let s = motion_subspace(model, i).to_vector();
        let u = data.ia[i] * s;
        let d = s.dot(&u);
        let uu = tau[i] - s.dot(&data.pa[i]);
        data.u[i] = u;
        data.d[i] = d;
        data.uu[i] = uu;
        if let Some(p) = model.joints[i].parent {
            let ia = data.ia[i] - u * (u.transpose() / d);
            let pa = data.pa[i] + ia * data.c[i].to_vector() + u * (uu / d);
            let x = data.li_m_i[i].force_matrix();
            let contrib = x * ia * x.transpose();
            data.ia[p] += contrib;
            let fp = data.li_m_i[i].act_force(&Force::from_vector(&pa));
            data.pa[p] += fp.to_vector();
        }
    }
    // Pass 3: accelerations, root to leaf.
    let a0 = Motion::new(-model.gravity, Vector3::zeros());
    for i in 0..n {
        let ap = match model.joints[i].parent {
            Some(p) => data.a[p],
            None => a0,
        };
        let a = data.li_m_i[i].act_inv_motion(&ap) + data.c[i];
        let av: Vector6<f64> = a.to_vector();
        let qdd = (data.uu[i] - data.u[i].dot(&av)) / data.d[i];
        data.ddq[i] = qdd;
        data.a[i] = a + motion_subspace(model, i).scale(qdd);
    }
    &data.ddq
}
