//! Products with the motion subspace S_i of a joint whose axis is a coordinate axis s e_k of its
//! frame (s = ±1; `Joint::aligned_axis`), as Pinocchio specialises `JointModelRX/RY/RZ` and
//! `PX/PY/PZ`: S_iᵀ f picks one component, I S_i one column, v × S_i u two products.
//!
//! Each kernel gives the values of the general 3-vector expression it replaces bit for bit
//! (up to the sign of an exact zero): the general one only adds products with the axis' zero
//! components, which are ±0 and leave every nonzero sum unchanged, and multiplies by s = ±1,
//! which is exact.
//!
//! The kernels that return or update a motion or force inside the recursions' per-body loops
//! are `#[inline(always)]`: out of line (the compiler's choice when several algorithms call
//! them) each 48-byte result goes through memory before the caller reads it back.

use nalgebra::{Matrix3, Vector3};

use hfpc_model::{Force, Inertia, JointKind, Model, Motion, Se3};

/// The other two indices of `k` in cyclic order (u, v): e_u × e_v = e_k.
#[inline]
pub(crate) fn others(k: usize) -> (usize, usize) {
    match k {
        0 => (1, 2),
        1 => (2, 0),
        _ => (0, 1),
    }
}

/// `v × (w e_k)`, as `Vector3::cross` rounds it.
#[inline]
pub(crate) fn cross_unit(v: &Vector3<f64>, k: usize, w: f64) -> Vector3<f64> {
    let (a, b) = others(k);
    // (v × e_k)_a = v_b, (v × e_k)_b = −v_a.
    let mut out = Vector3::zeros();
    out[a] = v[b] * w;
    out[b] = -(v[a] * w);
    out
}

/// `(w e_k) × v`, as `Vector3::cross` rounds it.
#[inline]
pub(crate) fn unit_cross(k: usize, w: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (a, b) = others(k);
    // (e_k × v)_a = −v_b, (e_k × v)_b = v_a.
    let mut out = Vector3::zeros();
    out[a] = -(w * v[b]);
    out[b] = w * v[a];
    out
}

/// `S_kᵀ f` for joint `k`: the axis against the moment (revolute) or the force (prismatic).
/// Equal to `motion_subspace(model, k).dot(f)` (the other half of the pairing is a sum of
/// zeros).
#[inline]
pub(crate) fn subspace_dot(model: &Model, k: usize, f: &Force) -> f64 {
    let j = &model.joints[k];
    match (j.kind, j.aligned_axis) {
        (JointKind::Revolute, Some((c, s))) => s * f.ang[c],
        (JointKind::Prismatic, Some((c, s))) => s * f.lin[c],
        (JointKind::Revolute, None) => j.axis.dot(&f.ang),
        (JointKind::Prismatic, None) => j.axis.dot(&f.lin),
    }
}

/// `S_kᵀ (X* f)` (`subspace_dot` of `Se3::act_force`) where only that value is needed — the
/// last step of carrying a force to the root body: for a revolute joint about s e_c,
/// s (R f_ang + p × R f_lin)_c needs rows a, b of R f_lin and row c of R f_ang ((a, b, c)
/// cyclic); for a prismatic one s (R f_lin)_c. Each row is rounded as nalgebra's 3×3 product
/// rounds it, (r_0 x_0 + r_1 x_1) + r_2 x_2, and the cross product's component as
/// `Vector3::cross`, so the value is bit for bit that of the full transform.
#[inline]
pub(crate) fn subspace_dot_act_force(model: &Model, k: usize, x: &Se3, f: &Force) -> f64 {
    let j = &model.joints[k];
    match (j.kind, j.aligned_axis) {
        (JointKind::Revolute, Some((0, s))) => s * revolute_pick::<0, 1, 2>(x, f),
        (JointKind::Revolute, Some((1, s))) => s * revolute_pick::<1, 2, 0>(x, f),
        (JointKind::Revolute, Some((2, s))) => s * revolute_pick::<2, 0, 1>(x, f),
        (JointKind::Prismatic, Some((c, s))) => s * rot_row(x, c, &f.lin),
        _ => subspace_dot(model, k, &x.act_force(f)),
    }
}

/// Row `i` of `R v`, rounded as nalgebra's 3×3 product.
#[inline(always)]
fn rot_row(x: &Se3, i: usize, v: &Vector3<f64>) -> f64 {
    let r = &x.rot;
    r[(i, 0)] * v[0] + r[(i, 1)] * v[1] + r[(i, 2)] * v[2]
}

/// `(R f_ang + p × R f_lin)_C` for the cyclic triple (C, A, B), the indices known at compile
/// time.
#[inline(always)]
fn revolute_pick<const C: usize, const A: usize, const B: usize>(x: &Se3, f: &Force) -> f64 {
    let (ma, mb) = (rot_row(x, A, &f.lin), rot_row(x, B, &f.lin));
    let nc = rot_row(x, C, &f.ang);
    nc + (x.trans[A] * mb - x.trans[B] * ma)
}

/// `I S_i` for joint `i` and an inertia about the body origin: `(a × h, I_O a)` for a rotation
/// about `a`, `(m a, h × a)` for a translation.
#[inline]
pub(crate) fn inertia_times_subspace(model: &Model, i: usize, y: &Inertia) -> Force {
    let j = &model.joints[i];
    match (j.kind, j.aligned_axis) {
        (JointKind::Revolute, Some((k, s))) => Force {
            lin: unit_cross(k, s, &y.h),
            ang: y.i_o.column(k) * s,
        },
        (JointKind::Prismatic, Some((k, s))) => {
            let mut lin = Vector3::zeros();
            lin[k] = s * y.mass;
            Force {
                lin,
                ang: cross_unit(&y.h, k, s),
            }
        }
        (JointKind::Revolute, None) => Force {
            lin: j.axis.cross(&y.h),
            ang: y.i_o * j.axis,
        },
        (JointKind::Prismatic, None) => Force {
            lin: j.axis * y.mass,
            ang: y.h.cross(&j.axis),
        },
    }
}

/// `v × (S_i u)` (`Motion::cross_motion` with the joint motion on the right, rounded the
/// same): the velocity-product acceleration of a body moving at `v`.
#[inline(always)]
pub(crate) fn motion_cross_subspace(model: &Model, v: &Motion, i: usize, u: f64) -> Motion {
    let j = &model.joints[i];
    match (j.kind, j.aligned_axis) {
        (JointKind::Revolute, Some((k, s))) => {
            let w = s * u;
            Motion {
                lin: cross_unit(&v.lin, k, w),
                ang: cross_unit(&v.ang, k, w),
            }
        }
        (JointKind::Prismatic, Some((k, s))) => Motion {
            lin: cross_unit(&v.ang, k, s * u),
            ang: Vector3::zeros(),
        },
        _ => v.cross_motion(&super::data::motion_subspace(model, i).scale(u)),
    }
}

/// `(S_i u) × m` (`Motion::cross_motion` with the joint motion on the left).
#[inline(always)]
pub(crate) fn subspace_cross_motion(model: &Model, i: usize, u: f64, m: &Motion) -> Motion {
    let j = &model.joints[i];
    match (j.kind, j.aligned_axis) {
        (JointKind::Revolute, Some((k, s))) => {
            let w = s * u;
            Motion {
                lin: unit_cross(k, w, &m.lin),
                ang: unit_cross(k, w, &m.ang),
            }
        }
        (JointKind::Prismatic, Some((k, s))) => Motion {
            lin: unit_cross(k, s * u, &m.ang),
            ang: Vector3::zeros(),
        },
        _ => super::data::motion_subspace(model, i)
            .scale(u)
            .cross_motion(m),
    }
}

/// `(S_i u) ×* f` (`Motion::cross_force` with the joint motion on the left).
#[inline(always)]
pub(crate) fn subspace_cross_force(model: &Model, i: usize, u: f64, f: &Force) -> Force {
    let j = &model.joints[i];
    match (j.kind, j.aligned_axis) {
        (JointKind::Revolute, Some((k, s))) => {
            let w = s * u;
            Force {
                lin: unit_cross(k, w, &f.lin),
                ang: unit_cross(k, w, &f.ang),
            }
        }
        (JointKind::Prismatic, Some((k, s))) => Force {
            lin: Vector3::zeros(),
            ang: unit_cross(k, s * u, &f.lin),
        },
        _ => super::data::motion_subspace(model, i)
            .scale(u)
            .cross_force(f),
    }
}

/// `S_i u` added to the motion `m` (the component along the axis only, when aligned).
#[inline(always)]
pub(crate) fn add_subspace(model: &Model, i: usize, u: f64, m: &mut Motion) {
    let j = &model.joints[i];
    match (j.kind, j.aligned_axis) {
        (JointKind::Revolute, Some((k, s))) => m.ang[k] += s * u,
        (JointKind::Prismatic, Some((k, s))) => m.lin[k] += s * u,
        _ => *m = *m + super::data::motion_subspace(model, i).scale(u),
    }
}

/// `P exp([e_k]× q)` for a rotation about e_k, (A, B) = [`others`]`(k)`: R e_A = c e_A + ss e_B,
/// R e_B = −ss e_A + c e_B, R e_k = e_k, so column A of the product is c P e_A + ss P e_B and
/// column B is −ss P e_A + c P e_B, each entry rounded as the column expressions round it.
#[inline(always)]
fn mix_columns<const A: usize, const B: usize>(p: &Matrix3<f64>, c: f64, ss: f64) -> Matrix3<f64> {
    let mut rot = *p;
    for r in 0..3 {
        let (pa, pb) = (p[(r, A)], p[(r, B)]);
        rot[(r, A)] = pa * c + pb * ss;
        rot[(r, B)] = pa * (-ss) + pb * c;
    }
    rot
}

/// Placement of body `i` in its parent for joint position `qi`: the joint placement composed
/// with the joint motion `exp(S_i qi)`. For an aligned axis the rotation's entries are those
/// `spatial::axis_angle` (Rodrigues, I + [a]× sin + [a]×²(1 − cos)) rounds them to —
/// 1 − (1 − cos) on the two diagonal entries off the axis, ±sin off the diagonal — and the
/// composition mixes two columns of the placement instead of a 3×3 product.
#[inline(always)]
pub(crate) fn joint_placement(model: &Model, i: usize, qi: f64) -> Se3 {
    let j = &model.joints[i];
    match (j.kind, j.aligned_axis) {
        (JointKind::Revolute, Some((k, s))) => {
            let (sn, cs) = qi.sin_cos();
            let c = 1.0 - (1.0 - cs);
            let ss = s * sn;
            let p = &j.placement.rot;
            // The axis index as a constant: no index arithmetic or bounds check per entry.
            let rot = match k {
                0 => mix_columns::<1, 2>(p, c, ss),
                1 => mix_columns::<2, 0>(p, c, ss),
                _ => mix_columns::<0, 1>(p, c, ss),
            };
            Se3 {
                rot,
                trans: j.placement.trans,
            }
        }
        (JointKind::Prismatic, Some((k, s))) => Se3 {
            rot: j.placement.rot,
            trans: j.placement.rot.column(k) * (s * qi) + j.placement.trans,
        },
        (JointKind::Revolute, None) => j.placement.compose(&Se3::new(
            hfpc_model::spatial::axis_angle(&j.axis, qi),
            Vector3::zeros(),
        )),
        (JointKind::Prismatic, None) => j
            .placement
            .compose(&Se3::new(nalgebra::Matrix3::identity(), j.axis * qi)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hfpc_model::spatial::axis_angle;
    use rand::{Rng, SeedableRng};

    fn same(a: f64, b: f64) -> bool {
        a == b || (a.is_nan() && b.is_nan())
    }

    /// Every aligned kernel equals the general expression it replaces, for the six signed
    /// coordinate axes, both joint kinds and random inputs (values compared with `==`: equal
    /// bits up to the sign of an exact zero).
    #[test]
    fn aligned_kernels_equal_the_general_expressions() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let r3 = |rng: &mut rand::rngs::StdRng| {
            Vector3::new(
                rng.gen_range(-2.0..2.0),
                rng.gen_range(-2.0..2.0),
                rng.gen_range(-2.0..2.0),
            )
        };
        let urdf = |axis: &str, kind: &str| {
            format!(
                r#"<robot name="r"><link name="base"/><link name="l1">
                <inertial><origin xyz="0.1 -0.2 0.3"/><mass value="2"/>
                <inertia ixx="0.3" ixy="0.01" ixz="-0.02" iyy="0.4" iyz="0.03" izz="0.5"/></inertial></link>
                <joint name="j1" type="{kind}"><parent link="base"/><child link="l1"/>
                <origin xyz="0.1 0.2 0.3" rpy="0.4 -0.5 0.6"/><axis xyz="{axis}"/>
                <limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>"#
            )
        };
        for kind in ["revolute", "prismatic"] {
            for axis in ["1 0 0", "0 1 0", "0 0 1", "-1 0 0", "0 -1 0", "0 0 -1"] {
                let model = hfpc_model::load_urdf_str(&urdf(axis, kind), &[]).unwrap();
                let j = &model.joints[0];
                assert!(j.aligned_axis.is_some(), "{axis}");
                let s = super::super::data::motion_subspace(&model, 0);
                for _ in 0..50 {
                    let f = Force {
                        lin: r3(&mut rng),
                        ang: r3(&mut rng),
                    };
                    let v = Motion {
                        lin: r3(&mut rng),
                        ang: r3(&mut rng),
                    };
                    let u: f64 = rng.gen_range(-3.0..3.0);
                    assert!(same(subspace_dot(&model, 0, &f), s.dot(&f)));
                    let x = Se3::new(
                        axis_angle(&r3(&mut rng).normalize(), rng.gen_range(-3.0..3.0)),
                        r3(&mut rng),
                    );
                    assert_eq!(
                        subspace_dot_act_force(&model, 0, &x, &f).to_bits(),
                        subspace_dot(&model, 0, &x.act_force(&f)).to_bits(),
                        "{kind} {axis}"
                    );
                    let y = Inertia {
                        mass: 2.5,
                        h: r3(&mut rng),
                        i_o: nalgebra::Matrix3::from_fn(|_, _| rng.gen_range(-1.0..1.0)),
                    };
                    let gen = match j.kind {
                        JointKind::Revolute => Force {
                            lin: j.axis.cross(&y.h),
                            ang: y.i_o * j.axis,
                        },
                        JointKind::Prismatic => Force {
                            lin: j.axis * y.mass,
                            ang: y.h.cross(&j.axis),
                        },
                    };
                    assert_eq!(inertia_times_subspace(&model, 0, &y), gen, "{kind} {axis}");
                    let vj = s.scale(u);
                    assert_eq!(motion_cross_subspace(&model, &v, 0, u), v.cross_motion(&vj));
                    assert_eq!(subspace_cross_motion(&model, 0, u, &v), vj.cross_motion(&v));
                    assert_eq!(subspace_cross_force(&model, 0, u, &f), vj.cross_force(&f));
                    let mut m = v;
                    add_subspace(&model, 0, u, &mut m);
                    assert_eq!(m, v + vj);
                    let motion = match j.kind {
                        JointKind::Revolute => Se3::new(axis_angle(&j.axis, u), Vector3::zeros()),
                        JointKind::Prismatic => Se3::new(nalgebra::Matrix3::identity(), j.axis * u),
                    };
                    let expect = j.placement.compose(&motion);
                    let got = joint_placement(&model, 0, u);
                    assert_eq!(got.rot, expect.rot, "{kind} {axis} q = {u}");
                    assert_eq!(got.trans, expect.trans, "{kind} {axis} q = {u}");
                }
            }
        }
    }
}
