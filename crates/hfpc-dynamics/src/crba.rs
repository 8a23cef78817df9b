//! Composite-rigid-body algorithm (Pinocchio `crba`): the joint-space inertia matrix D(q)
//! (paper eq. 1), computed with world-frame composite inertias.

use nalgebra::{DMatrix, DVector};

use super::data::{motion_subspace, Data};
use super::kinematics::forward_kinematics;
use hfpc_model::Model;

/// D(q), full symmetric, stored in `data.m`.
pub fn crba<'a>(model: &Model, data: &'a mut Data, q: &DVector<f64>) -> &'a DMatrix<f64> {
    forward_kinematics(model, data, q);
    let n = model.nv();
    for i in 0..n {
        let o = data.o_m_i[i];
        data.s_w[i] = o.act_motion(&motion_subspace(model, i));
        data.ycrb[i] = o.act_inertia(&model.inertias[i]);
    }
    for i in (0..n).rev() {
        if let Some(p) = model.joints[i].parent {
            let y = data.ycrb[i];
            data.ycrb[p] += y;
        }
    }
    for i in 0..n {
        let f = data.ycrb[i].mul_motion(&data.s_w[i]);
        let mut j = Some(i);
        while let Some(k) = j {
            let mij = data.s_w[k].dot(&f);
            data.m[(k, i)] = mij;
            data.m[(i, k)] = mij;
            j = model.joints[k].parent;
        }
    }
    &data.m
}
