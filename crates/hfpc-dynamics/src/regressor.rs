//! Standard inertial-parameter regressor (Pinocchio `computeJointTorqueRegressor`):
//! τ = Y(q, q̇, q̈) φ with φ the ten parameters of every moving body, Pinocchio order
//! `m, mc_x, mc_y, mc_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz` about the body frame origin (paper eq. 2).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::data::Data;
use super::rnea::forward_pass;
use hfpc_model::spatial::skew;
use hfpc_model::{Force, Model, Motion};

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

pub(crate) use super::joint_axis::subspace_dot;

/// Whether standard column `c` (0–9 within a body) is a rotational-inertia column: its force
/// at the body is a pure moment (`lin = 0`), and a pure moment stays pure under every
/// transform to a parent (`lin' = R·0`, `ang' = R ang + p × 0`), so only its rotation is
/// applied on the way to the root — the same values as the full transform.
#[inline]
fn is_moment_column(c: usize) -> bool {
    c >= 4
}

/// Propagates one standard force column `col` of body `i` to the root, passing `S_kᵀ col_k`
/// to `write(k, value)` for `i` and each of its ancestors `k`.
#[inline]
fn propagate_column(
    model: &Model,
    data: &Data,
    i: usize,
    mut col: Force,
    moment_only: bool,
    mut write: impl FnMut(usize, f64),
) {
    let mut k = i;
    loop {
        write(k, subspace_dot(model, k, &col));
        match model.joints[k].parent {
            Some(p) => {
                let x = &data.li_m_i[k];
                if moment_only {
                    col.ang = x.rot * col.ang;
                } else {
                    col = x.act_force(&col);
                }
                k = p;
            }
            None => break,
        }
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
    let mut y = std::mem::take(&mut data.regressor);
    y.fill(0.0);
    let mut cols = data.reg_cols;
    for i in 0..model.nv() {
        body_force_columns(&data.v[i], &data.a[i], &mut cols);
        for (c, col) in cols.iter().enumerate() {
            let column = 10 * i + c;
            propagate_column(model, data, i, *col, is_moment_column(c), |k, v| {
                y[(k, column)] = v;
            });
        }
    }
    data.reg_cols = cols;
    data.regressor = y;
    &data.regressor
}

/// The columns `columns` (indices into the 10n standard columns) of Y(q, q̇, q̈), into `out`
/// (n × columns.len()). Each standard column is computed by exactly the operations of
/// [`joint_torque_regressor`] (its force column is propagated to the root on its own), so the
/// entries are bit for bit those of the full regressor; only the unselected columns are
/// skipped (a base regressor needs 5 of paper4dof's 30). Used by `Arm::base_regressor`.
pub(crate) fn joint_torque_regressor_columns(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    qdd: &DVector<f64>,
    columns: &[usize],
    out: &mut DMatrix<f64>,
) {
    super::data::check_len(model, q, "q");
    super::data::check_len(model, qd, "qd");
    super::data::check_len(model, qdd, "qdd");
    assert_eq!(
        out.ncols(),
        columns.len(),
        "one output column per selected column"
    );
    forward_pass(model, data, q, qd, qdd, true);
    out.fill(0.0);
    let mut cols = data.reg_cols;
    let mut body_done = usize::MAX;
    for (j, &standard) in columns.iter().enumerate() {
        let i = standard / 10;
        if i != body_done {
            body_force_columns(&data.v[i], &data.a[i], &mut cols);
            body_done = i;
        }
        let c = standard % 10;
        propagate_column(model, data, i, cols[c], is_moment_column(c), |k, v| {
            out[(k, j)] = v;
        });
    }
    data.reg_cols = cols;
}

/// The standard parameter vector φ of a model (10n), matching [`joint_torque_regressor`].
pub fn standard_parameters(model: &Model) -> DVector<f64> {
    let mut phi = DVector::zeros(10 * model.nv());
    for (i, ine) in model.inertias.iter().enumerate() {
        phi.rows_mut(10 * i, 10).copy_from_slice(&ine.to_params());
    }
    phi
}

#[cfg(test)]
mod selected_columns_tests {
    use super::*;
    use hfpc_model::load_urdf;

    /// The selected-column regressor equals the full regressor's columns bit for bit.
    #[test]
    fn selected_columns_are_the_full_regressors_columns() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
        for (urdf, locks) in [
            (
                "config/robots/paper4dof.urdf",
                vec!["joint4=0".parse().unwrap()],
            ),
            ("config/robots/arm7dof.urdf", vec![]),
        ] {
            let model = load_urdf(format!("{root}/{urdf}"), &locks).unwrap();
            let n = model.nv();
            let mut data = Data::new(&model);
            let q = DVector::from_fn(n, |j, _| 0.3 + 0.2 * j as f64);
            let qd = DVector::from_fn(n, |j, _| 0.1 - 0.05 * j as f64);
            let qdd = DVector::from_fn(n, |j, _| 1.0 - 0.3 * j as f64);
            let full = joint_torque_regressor(&model, &mut data, &q, &qd, &qdd).clone();
            let columns: Vec<usize> = (0..10 * n).filter(|c| c % 3 != 1).collect();
            let mut out = DMatrix::zeros(n, columns.len());
            joint_torque_regressor_columns(&model, &mut data, &q, &qd, &qdd, &columns, &mut out);
            for (j, &c) in columns.iter().enumerate() {
                for r in 0..n {
                    assert_eq!(
                        out[(r, j)].to_bits(),
                        full[(r, c)].to_bits(),
                        "{urdf} ({r}, {c})"
                    );
                }
            }
        }
    }
}
