//! Standard inertial-parameter regressor (Pinocchio `computeJointTorqueRegressor`):
//! τ = Y(q, q̇, q̈) φ with φ the ten parameters of every moving body, Pinocchio order
//! `m, mc_x, mc_y, mc_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz` about the body frame origin (paper eq. 2).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::data::Data;
use super::rnea::forward_pass_joint_placements;
use hfpc_model::spatial::skew;
use hfpc_model::{Force, JointKind, Model, Motion, Se3};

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

/// True when joint i's parent is body i − 1 for every i (the root's is the base): the models
/// of `hfpc_model::load_urdf` always are.
#[inline]
pub(crate) fn is_serial_chain(model: &Model) -> bool {
    model
        .joints
        .iter()
        .enumerate()
        .all(|(i, j)| j.parent == i.checked_sub(1))
}

/// Force columns stored component-wise: `c[k][j]` is component k (linear x, y, z, then
/// angular x, y, z) of column j.
pub(crate) struct ForceColumns<'a> {
    pub(crate) c: [&'a mut [f64]; 6],
}

impl<'a> ForceColumns<'a> {
    /// Splits `buf` (6 × `len` entries) into the six component rows.
    #[inline]
    pub(crate) fn new(buf: &'a mut [f64], len: usize) -> Self {
        let (l0, r) = buf.split_at_mut(len);
        let (l1, r) = r.split_at_mut(len);
        let (l2, r) = r.split_at_mut(len);
        let (a0, r) = r.split_at_mut(len);
        let (a1, r) = r.split_at_mut(len);
        let a2 = &mut r[..len];
        Self {
            c: [l0, l1, l2, a0, a1, a2],
        }
    }

    /// Stores `f` as column j.
    #[inline]
    pub(crate) fn set(&mut self, j: usize, f: &Force) {
        let [l0, l1, l2, a0, a1, a2] = &mut self.c;
        (l0[j], l1[j], l2[j]) = (f.lin[0], f.lin[1], f.lin[2]);
        (a0[j], a1[j], a2[j]) = (f.ang[0], f.ang[1], f.ang[2]);
    }

    /// Column j as a force.
    #[inline]
    pub(crate) fn get(&self, j: usize) -> Force {
        Force {
            lin: nalgebra::Vector3::new(self.c[0][j], self.c[1][j], self.c[2][j]),
            ang: nalgebra::Vector3::new(self.c[3][j], self.c[4][j], self.c[5][j]),
        }
    }

    /// `X* f` (`Se3::act_force`: lin' = R lin, ang' = R ang + p × lin', rounded as nalgebra's
    /// 3×3 product and cross product round them) for the columns `range`.
    #[inline]
    pub(crate) fn act_force(&mut self, x: &Se3, range: std::ops::Range<usize>) {
        let r = &x.rot;
        let p = &x.trans;
        let (r00, r01, r02) = (r[(0, 0)], r[(0, 1)], r[(0, 2)]);
        let (r10, r11, r12) = (r[(1, 0)], r[(1, 1)], r[(1, 2)]);
        let (r20, r21, r22) = (r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let (p0, p1, p2) = (p[0], p[1], p[2]);
        let [l0, l1, l2, a0, a1, a2] = &mut self.c;
        let l0 = &mut l0[range.clone()];
        let len = l0.len();
        let l1 = &mut l1[range.clone()][..len];
        let l2 = &mut l2[range.clone()][..len];
        let a0 = &mut a0[range.clone()][..len];
        let a1 = &mut a1[range.clone()][..len];
        let a2 = &mut a2[range][..len];
        for j in 0..len {
            let (x0, x1, x2) = (l0[j], l1[j], l2[j]);
            let (y0, y1, y2) = (a0[j], a1[j], a2[j]);
            // nalgebra's gemv: (r_k0 x0 + r_k1 x1) + r_k2 x2.
            let m0 = r00 * x0 + r01 * x1 + r02 * x2;
            let m1 = r10 * x0 + r11 * x1 + r12 * x2;
            let m2 = r20 * x0 + r21 * x1 + r22 * x2;
            let n0 = r00 * y0 + r01 * y1 + r02 * y2;
            let n1 = r10 * y0 + r11 * y1 + r12 * y2;
            let n2 = r20 * y0 + r21 * y1 + r22 * y2;
            l0[j] = m0;
            l1[j] = m1;
            l2[j] = m2;
            a0[j] = n0 + (p1 * m2 - p2 * m1);
            a1[j] = n1 + (p2 * m0 - p0 * m2);
            a2[j] = n2 + (p0 * m1 - p1 * m0);
        }
    }

    /// `S_kᵀ (X* f_j)` for the columns `range` (`joint_axis::subspace_dot_act_force`: the step into
    /// the root body, where only that value is needed), passed to `write(j, value)`, with the
    /// rows of R that the pick needs loaded once. The columns are left untransformed, except
    /// for a joint axis off the coordinate axes (general transform, then the dot).
    #[inline]
    pub(crate) fn act_force_subspace_dots(
        &mut self,
        x: &Se3,
        model: &Model,
        k: usize,
        range: std::ops::Range<usize>,
        mut write: impl FnMut(usize, f64),
    ) {
        let jk = &model.joints[k];
        let r = &x.rot;
        let row = |i: usize| (r[(i, 0)], r[(i, 1)], r[(i, 2)]);
        match (jk.kind, jk.aligned_axis) {
            (JointKind::Revolute, Some((c, s))) => {
                // s (R ang + p × R lin)_c with (a, b, c) cyclic, rounded as `act_force`.
                let (a, b) = super::joint_axis::others(c);
                let (ra, rb, rc) = (row(a), row(b), row(c));
                let (pa, pb) = (x.trans[a], x.trans[b]);
                let [l0, l1, l2, a0, a1, a2] = &self.c;
                for j in range {
                    let (x0, x1, x2) = (l0[j], l1[j], l2[j]);
                    let (y0, y1, y2) = (a0[j], a1[j], a2[j]);
                    let ma = ra.0 * x0 + ra.1 * x1 + ra.2 * x2;
                    let mb = rb.0 * x0 + rb.1 * x1 + rb.2 * x2;
                    let nc = rc.0 * y0 + rc.1 * y1 + rc.2 * y2;
                    write(j, s * (nc + (pa * mb - pb * ma)));
                }
            }
            (JointKind::Prismatic, Some((c, s))) => {
                let rc = row(c);
                let [l0, l1, l2, ..] = &self.c;
                for j in range {
                    write(j, s * (rc.0 * l0[j] + rc.1 * l1[j] + rc.2 * l2[j]));
                }
            }
            _ => {
                self.act_force(x, range.clone());
                self.subspace_dots(model, k, range, write);
            }
        }
    }

    /// `S_kᵀ f_j` for the columns `range`, passed to `write(j, value)`.
    #[inline]
    pub(crate) fn subspace_dots(
        &self,
        model: &Model,
        k: usize,
        range: std::ops::Range<usize>,
        mut write: impl FnMut(usize, f64),
    ) {
        let jk = &model.joints[k];
        match (jk.kind, jk.aligned_axis) {
            (JointKind::Revolute, Some((c, s))) => {
                for (j, x) in self.c[3 + c][range.clone()].iter().enumerate() {
                    write(range.start + j, s * x);
                }
            }
            (JointKind::Prismatic, Some((c, s))) => {
                for (j, x) in self.c[c][range.clone()].iter().enumerate() {
                    write(range.start + j, s * x);
                }
            }
            _ => {
                for j in range {
                    write(j, subspace_dot(model, k, &self.get(j)));
                }
            }
        }
    }
}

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

/// Y(q, q̇, q̈) (n × 10n), stored in `data.regressor`. Updates the joint placements
/// `data.li_m_i` and not the world placements `data.o_m_i` (not needed).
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
    forward_pass_joint_placements(model, data, q, qd, qdd, true);
    let mut y = std::mem::take(&mut data.regressor);
    super::data::zero(&mut y);
    if is_serial_chain(model) {
        regressor_serial(model, data, &mut y);
    } else {
        regressor_tree(model, data, &mut y);
    }
    data.regressor = y;
    &data.regressor
}

/// The regressor column by column, for any parent structure: each of the 10n force columns
/// is carried from its body to the root on its own.
fn regressor_tree(model: &Model, data: &mut Data, y: &mut DMatrix<f64>) {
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
}

/// Moment columns (pure moments, `lin = 0`) stored component-wise: `c[k][j]` is moment
/// component k of column j.
struct MomentColumns<'a> {
    c: [&'a mut [f64]; 3],
}

impl<'a> MomentColumns<'a> {
    #[inline]
    fn new(buf: &'a mut [f64], len: usize) -> Self {
        let (a0, r) = buf.split_at_mut(len);
        let (a1, r) = r.split_at_mut(len);
        let a2 = &mut r[..len];
        Self { c: [a0, a1, a2] }
    }

    /// `R ang` for the columns `range` (the moment part of `Se3::act_force` on a pure moment,
    /// rounded as nalgebra's 3×3 product: (r_k0 x0 + r_k1 x1) + r_k2 x2).
    #[inline]
    fn rotate(&mut self, r: &Matrix3<f64>, range: std::ops::Range<usize>) {
        let (r00, r01, r02) = (r[(0, 0)], r[(0, 1)], r[(0, 2)]);
        let (r10, r11, r12) = (r[(1, 0)], r[(1, 1)], r[(1, 2)]);
        let (r20, r21, r22) = (r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let [a0, a1, a2] = &mut self.c;
        let it = a0[range.clone()]
            .iter_mut()
            .zip(a1[range.clone()].iter_mut())
            .zip(a2[range].iter_mut());
        for ((a0, a1), a2) in it {
            let (y0, y1, y2) = (*a0, *a1, *a2);
            *a0 = r00 * y0 + r01 * y1 + r02 * y2;
            *a1 = r10 * y0 + r11 * y1 + r12 * y2;
            *a2 = r20 * y0 + r21 * y1 + r22 * y2;
        }
    }

    /// `S_kᵀ (0, ang_j)` for the columns `range`, passed to `write(j, value)`
    /// ([`subspace_dot`] of the pure moment: one component for a revolute joint about a
    /// coordinate axis, s · 0 for a prismatic one).
    #[inline]
    fn subspace_dots(
        &self,
        model: &Model,
        k: usize,
        range: std::ops::Range<usize>,
        mut write: impl FnMut(usize, f64),
    ) {
        let jk = &model.joints[k];
        match (jk.kind, jk.aligned_axis) {
            (JointKind::Revolute, Some((c, s))) => {
                for j in range {
                    write(j, s * self.c[c][j]);
                }
            }
            _ => {
                for j in range {
                    write(j, subspace_dot(model, k, &self.get(j)));
                }
            }
        }
    }

    /// `S_kᵀ (0, R ang_j)` for the columns `range` (the step into the root body, where only
    /// the pick is needed): row c of R against ang for a revolute joint about s e_c, rounded as
    /// [`Self::rotate`]. The columns are left unrotated.
    #[inline]
    fn rotate_subspace_dots(
        &mut self,
        r: &Matrix3<f64>,
        model: &Model,
        k: usize,
        range: std::ops::Range<usize>,
        mut write: impl FnMut(usize, f64),
    ) {
        let jk = &model.joints[k];
        match (jk.kind, jk.aligned_axis) {
            (JointKind::Revolute, Some((c, s))) => {
                let (rc0, rc1, rc2) = (r[(c, 0)], r[(c, 1)], r[(c, 2)]);
                let [a0, a1, a2] = &self.c;
                for j in range {
                    write(j, s * (rc0 * a0[j] + rc1 * a1[j] + rc2 * a2[j]));
                }
            }
            _ => {
                self.rotate(r, range.clone());
                self.subspace_dots(model, k, range, write);
            }
        }
    }

    /// Column j as a force (`lin = 0`).
    #[inline]
    fn get(&self, j: usize) -> Force {
        Force {
            lin: Vector3::zeros(),
            ang: Vector3::new(self.c[0][j], self.c[1][j], self.c[2][j]),
        }
    }
}

/// The regressor on a serial chain: at step i (leaf to root) every column of the bodies
/// j ≥ i is in body i's frame, row i of Y is S_iᵀ of each, and all are carried to body i − 1
/// by the one transform — the four mass and first-moment columns of each body by the full
/// force transform, the six rotational-inertia columns (pure moments, see
/// [`is_moment_column`]) by R alone. Every column undergoes the operations of
/// [`regressor_tree`] in the same order: bit for bit the same Y.
fn regressor_serial(model: &Model, data: &mut Data, y: &mut DMatrix<f64>) {
    let n = model.nv();
    let mut cols = data.reg_cols;
    let mut full_buf = std::mem::take(&mut data.reg_full);
    let mut moment_buf = std::mem::take(&mut data.reg_moment);
    let mut full = ForceColumns::new(&mut full_buf, 4 * n);
    let mut moment = MomentColumns::new(&mut moment_buf, 6 * n);
    let ys = y.as_mut_slice();
    for i in (0..n).rev() {
        body_force_columns(&data.v[i], &data.a[i], &mut cols);
        for (c, col) in cols[..4].iter().enumerate() {
            full.set(4 * i + c, col);
        }
        for (c, col) in cols[4..].iter().enumerate() {
            for (k, row) in moment.c.iter_mut().enumerate() {
                row[6 * i + c] = col.ang[k];
            }
        }
        // Row i: entry (i, 10 b + c) at 10 b + c columns of n rows (column-major); row 0
        // beyond body 0's columns comes from the last carrying step.
        let full_at = |j: usize| (10 * (j / 4) + j % 4) * n;
        let moment_at = |j: usize| (10 * (j / 6) + 4 + j % 6) * n;
        let bodies_end = if i == 0 { 1 } else { n };
        full.subspace_dots(model, i, 4 * i..4 * bodies_end, |j, v| {
            ys[full_at(j) + i] = v;
        });
        moment.subspace_dots(model, i, 6 * i..6 * bodies_end, |j, v| {
            ys[moment_at(j) + i] = v;
        });
        if i > 0 {
            let x = &data.li_m_i[i];
            if i == 1 {
                // Into the root body only S_0ᵀ X* col is needed.
                full.act_force_subspace_dots(x, model, 0, 4..4 * n, |j, v| ys[full_at(j)] = v);
                moment.rotate_subspace_dots(&x.rot, model, 0, 6..6 * n, |j, v| {
                    ys[moment_at(j)] = v;
                });
            } else {
                full.act_force(x, 4 * i..4 * n);
                moment.rotate(&x.rot, 6 * i..6 * n);
            }
        }
    }
    data.reg_cols = cols;
    data.reg_full = full_buf;
    data.reg_moment = moment_buf;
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
    forward_pass_joint_placements(model, data, q, qd, qdd, true);
    super::data::zero(out);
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
    use rand::{Rng, SeedableRng};

    /// The component-wise force transform equals `Se3::act_force` bit for bit, and the fused
    /// transform-and-pick of the root step equals `S_0ᵀ (X* f)` bit for bit.
    #[test]
    fn columnwise_force_transform_equals_act_force() {
        let axis_models = super::super::crba::tests::axis_models();
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mut r = || rng.gen_range(-2.0..2.0);
        for _ in 0..100 {
            let x = Se3::new(
                hfpc_model::spatial::axis_angle(
                    &nalgebra::Vector3::new(r(), r(), r()).normalize(),
                    r(),
                ),
                nalgebra::Vector3::new(r(), r(), r()),
            );
            let cols: Vec<Force> = (0..5)
                .map(|_| Force {
                    lin: nalgebra::Vector3::new(r(), r(), r()),
                    ang: nalgebra::Vector3::new(r(), r(), r()),
                })
                .collect();
            let fill = |buf: &mut Vec<f64>| {
                let mut f = ForceColumns::new(buf, cols.len());
                for (j, c) in cols.iter().enumerate() {
                    f.set(j, c);
                }
            };
            let mut buf = vec![0.0; 6 * cols.len()];
            let mut fused = vec![f64::NAN; cols.len()];
            for model in &axis_models {
                // Fresh columns: the general branch transforms them in place.
                fill(&mut buf);
                let mut f = ForceColumns::new(&mut buf, cols.len());
                f.act_force_subspace_dots(&x, model, 0, 1..cols.len(), |j, v| fused[j] = v);
                for (j, c) in cols.iter().enumerate().skip(1) {
                    let want = subspace_dot(model, 0, &x.act_force(c));
                    assert_eq!(fused[j].to_bits(), want.to_bits());
                }
            }
            fill(&mut buf);
            let mut f = ForceColumns::new(&mut buf, cols.len());
            f.act_force(&x, 1..cols.len());
            for (j, c) in cols.iter().enumerate() {
                let want = if j >= 1 { x.act_force(c) } else { *c };
                let got = f.get(j);
                for k in 0..3 {
                    assert_eq!(got.lin[k].to_bits(), want.lin[k].to_bits());
                    assert_eq!(got.ang[k].to_bits(), want.ang[k].to_bits());
                }
            }
        }
    }

    /// The component-wise rotation of pure moments equals `R ang` bit for bit, and the fused
    /// rotate-and-pick of the root step equals `S_0ᵀ (0, R ang)` bit for bit, for every signed
    /// coordinate axis, both joint kinds and an oblique axis.
    #[test]
    fn moment_column_kernels_equal_the_general_expressions() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        let models = super::super::crba::tests::axis_models();
        for _ in 0..100 {
            let mut r = || rng.gen_range(-2.0..2.0);
            let rot =
                hfpc_model::spatial::axis_angle(&Vector3::new(r(), r(), r()).normalize(), r());
            let angs: Vec<Vector3<f64>> = (0..5).map(|_| Vector3::new(r(), r(), r())).collect();
            let mut init = vec![0.0; 3 * angs.len()];
            for (j, a) in angs.iter().enumerate() {
                for k in 0..3 {
                    init[k * angs.len() + j] = a[k];
                }
            }
            let mut fused = vec![f64::NAN; angs.len()];
            for model in &models {
                // Fresh columns: the general branch rotates them in place.
                let mut buf = init.clone();
                let mut m = MomentColumns::new(&mut buf, angs.len());
                m.rotate_subspace_dots(&rot, model, 0, 1..angs.len(), |j, v| fused[j] = v);
                for (j, a) in angs.iter().enumerate().skip(1) {
                    let f = Force {
                        lin: Vector3::zeros(),
                        ang: rot * a,
                    };
                    assert_eq!(fused[j].to_bits(), subspace_dot(model, 0, &f).to_bits());
                }
            }
            let mut buf = init.clone();
            let mut m = MomentColumns::new(&mut buf, angs.len());
            m.rotate(&rot, 1..angs.len());
            for (j, a) in angs.iter().enumerate() {
                let want = if j >= 1 { rot * a } else { *a };
                for k in 0..3 {
                    assert_eq!(m.c[k][j].to_bits(), want[k].to_bits());
                }
            }
        }
    }

    /// The serial-chain regressor (all columns carried together, component-wise) equals the
    /// column-by-column propagation bit for bit, on the bench robots at random states.
    #[test]
    fn serial_regressor_equals_the_column_recursion() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(13);
        for model in super::super::crba::tests::bench_robots() {
            let n = model.nv();
            let mut a = Data::new(&model);
            let mut b = Data::new(&model);
            for _ in 0..20 {
                let mut r = || DVector::from_fn(n, |_, _| rng.gen_range(-3.0..3.0));
                let (q, qd, qdd) = (r(), r(), r());
                let ya = joint_torque_regressor(&model, &mut a, &q, &qd, &qdd).clone();
                forward_pass_joint_placements(&model, &mut b, &q, &qd, &qdd, true);
                let mut yb = DMatrix::zeros(n, 10 * n);
                regressor_tree(&model, &mut b, &mut yb);
                for (x, y) in ya.iter().zip(yb.iter()) {
                    assert_eq!(x.to_bits(), y.to_bits(), "{}", model.name);
                }
            }
        }
    }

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
