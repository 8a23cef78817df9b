//! Coriolis matrix C(q, q̇) (Pinocchio `computeCoriolisMatrix`), the Christoffel-consistent
//! factorisation: C q̇ = nonlinear effects − gravity and Ḋ − 2C is skew-symmetric (the property
//! the paper's stability proof uses, eq. 44).
//!
//! With world spatial Jacobians J_i, inertias I_i and twists v_i,
//! C = Σ_i J_iᵀ (I_i J̇_i + B_i J_i), B_i = ½[(v_i ×*) I_i − I_i (v_i ×) + (I_i v_i) ×̄]
//! where `(f ×̄) x = x ×* f` (Echeandia & Wensing 2021). `Ḋ − 2C = Σ (J̇ᵀIJ − JᵀIJ̇) −
//! Σ Jᵀ(I v)×̄ J` is skew because `(f ×̄)` is.

use nalgebra::{DMatrix, DVector};

use super::data::Data;
use super::kinematics::forward_kinematics_velocity;
use hfpc_model::Model;

/// C(q, q̇), stored in `data.coriolis`.
pub fn compute_coriolis_matrix<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
) -> &'a DMatrix<f64> {
    forward_kinematics_velocity(model, data, q, qd);
    let n = model.nv();
    data.coriolis.fill(0.0);
    for i in 0..n {
        let iw = data.o_m_i[i].act_inertia(&model.inertias[i]);
        data.i_w[i] = iw;
        let vw = data.v_w[i];
        let ivw = iw.mul_motion(&vw);
        // Columns k of J_i (ancestors of body i, including i).
        let mut k_opt = Some(i);
        while let Some(k) = k_opt {
            let x = data.s_w[k];
            let xd = data.sdot_w[k];
            let b = vw.cross_force(&iw.mul_motion(&x)) - iw.mul_motion(&vw.cross_motion(&x))
                + x.cross_force(&ivw);
            let col = iw.mul_motion(&xd)
                + hfpc_model::Force {
                    lin: b.lin * 0.5,
                    ang: b.ang * 0.5,
                };
            let mut j_opt = Some(i);
            while let Some(j) = j_opt {
                data.coriolis[(j, k)] += data.s_w[j].dot(&col);
                j_opt = model.joints[j].parent;
            }
            k_opt = model.joints[k].parent;
        }
    }
    &data.coriolis
}
