//! Standard inertial-parameter regressor (Pinocchio `computeJointTorqueRegressor`):
//! τ = Y(q, q̇, q̈) φ with φ the ten parameters of every moving body, Pinocchio order
//! `m, mc_x, mc_y, mc_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz` about the body frame origin (paper eq. 2).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::data::{motion_subspace, Data};
use super::rnea::forward_pass;
use crate::model::spatial::skew;
use crate::model::{Force, Model, Motion};

/// `L(x)`: the 3×6 map with `L(x) [Ixx, Ixy, Iyy, Ixz, Iyz, Izz] = I x`.
#[inline]
fn inertia_columns(x: &Vector3<f64>) -> [Vector3<f64>; 6] {
    [
        Vector3::new(x.x, 0.0, 0.0),
        Vector3::new(x.y, x.x, 0.0),
        Vector3::new(0.0, x.y, 0.0),
        Vector3::new(x.z, 0.0, x.x),
        Vector3::new(0.0, x.z, x.y),
        Vector3::new(0.0, 0.0, x.z),
    ]
}

/// The 6×10 body map `f = A(v, a) φ` with `f = I a + v ×* (I v)`, written as ten forces.
#[inline]
pub(crate) fn body_force_columns(v: &Motion, a: &Motion, cols: &mut [Force; 10]) {
    let w = v.ang;
    let z = Vector3::zeros();
    // Mass.
    cols[0] = Force {
        lin: a.lin + w.cross(&v.lin),
        ang: z,
    };
    // First moment h: lin = ([a_ω]× + [ω]×²) h, ang = −[a_v + ω × v]× h.
    let wx = skew(&w);
    let lin_h: Matrix3<f64> = skew(&a.ang) + wx * wx;
    let ang_h: Matrix3<f64> = -skew(&(a.lin + w.cross(&v.lin)));
    for k in 0..3 {
        cols[1 + k] = Force {
            lin: lin_h.column(k).into_owned(),
            ang: ang_h.column(k).into_owned(),
        };
    }
    // Rotational inertia: ang = L(a_ω) + [ω]× L(ω).
    let la = inertia_columns(&a.ang);
    let lw = inertia_columns(&w);
    for k in 0..6 {
        cols[4 + k] = Force {
            lin: z,
            ang: la[k] + w.cross(&lw[k]),
        };
    }
}

/// Y(q, q̇, q̈) (n × 10n), stored in `data.regressor`.
pub fn joint_torque_regressor<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    qdd: &DVector<f64>,
) -> &'a DMatrix<f64> {
    super::data::check_len(model, q, "q");
    super::data::check_len(model, qd, "qd");
    super::data::check_len(model, qdd, "qdd");
    forward_pass(model, data, q, qd, qdd, true);
    data.regressor.fill(0.0);
    let mut cols = data.reg_cols;
    for i in 0..model.nv() {
        body_force_columns(&data.v[i], &data.a[i], &mut cols);
        let mut k = i;
        loop {
            let s = motion_subspace(model, k);
            for (c, col) in cols.iter().enumerate() {
                data.regressor[(k, 10 * i + c)] = s.dot(col);
            }
            match model.joints[k].parent {
                Some(p) => {
                    let x = data.li_m_i[k];
                    for col in cols.iter_mut() {
                        *col = x.act_force(col);
                    }
                    k = p;
                }
                None => break,
            }
        }
    }
    data.reg_cols = cols;
    &data.regressor
}

/// The standard parameter vector φ of a model (10n), matching [`joint_torque_regressor`].
pub fn standard_parameters(model: &Model) -> DVector<f64> {
    let mut phi = DVector::zeros(10 * model.nv());
    for (i, ine) in model.inertias.iter().enumerate() {
        phi.rows_mut(10 * i, 10).copy_from_slice(&ine.to_params());
    }
    phi
}
