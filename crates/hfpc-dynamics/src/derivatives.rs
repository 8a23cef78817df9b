//! Directional derivatives of inverse dynamics and of the tool point's acceleration, by
//! forward (tangent) propagation through the recursions — the first-order terms that
//! Pinocchio's `computeRNEADerivatives` and `getFrameAccelerationDerivatives` assemble into
//! full partial matrices, here contracted with one direction (δq, δu) as the controller needs
//! them (a time derivative along the flow, or a partial along one velocity direction).
//!
//! Body-frame recursions (spatial vectors in the body frame, `X_i` the motion transform from
//! the parent's frame, `S_i` the joint axis): with the joint motion along the direction
//! `v_f,i = S_i δq_i`, the transform moves as `δ(X_i m) = X_i δm − v_f,i × (X_i m)` and a force
//! carried to the parent as `δ(X*_i f) = X*_i (δf + v_f,i ×* f)`. Hence, for velocity argument
//! u, acceleration argument w (held: δw = 0) and `v_J = S_i u_i`:
//!
//! - `v_i = X_i v_p + v_J`, `δv_i = X_i δv_p − v_f,i × (X_i v_p) + S_i δu_i`;
//! - `a_i = X_i a_p + S_i w_i + v_i × v_J`,
//!   `δa_i = X_i δa_p − v_f,i × (X_i a_p) + δv_i × v_J + v_i × S_i δu_i`;
//! - `f_i = I_i a_i + v_i ×* I_i v_i`, `δf_i = I_i δa_i + δv_i ×* I_i v_i + v_i ×* I_i δv_i`;
//! - leaf to root, `τ_i = S_iᵀ f_i`, `δτ_i = S_iᵀ δf_i`, `f_p += X*_i f_i`,
//!   `δf_p += X*_i (δf_i + v_f,i ×* f_i)`.
//!
//! The inertias are arguments: any set of standard parameters (the estimated ones of the
//! controller included, which need not be physically consistent — everything is linear in
//! them).

use nalgebra::{DVector, Vector3};

use super::data::{check_len, Data};
use super::joint_axis::{
    add_subspace, motion_cross_subspace, subspace_cross_force, subspace_cross_motion, subspace_dot,
};
use super::kinematics::update_placements;
use hfpc_model::{FrameId, Inertia, Model, Motion};

/// Inverse dynamics τ = D(q)w + C(q,u)u + g(q) for the body inertias `inertias` (gravity only
/// if `gravity`), into `tau`, and its derivative along (δq, δu) with w held, into `dtau`.
/// Leaves the values in `data.v`, `data.a`, `data.f` and the tangents in `data.dv`, `data.da`,
/// `data.df`.
#[allow(clippy::too_many_arguments)]
pub fn rnea_directional_derivative(
    model: &Model,
    data: &mut Data,
    inertias: &[Inertia],
    gravity: bool,
    q: &DVector<f64>,
    u: &DVector<f64>,
    w: &DVector<f64>,
    dq: &DVector<f64>,
    du: &DVector<f64>,
    tau: &mut DVector<f64>,
    dtau: &mut DVector<f64>,
) {
    let n = model.nv();
    let a0 = tangent_rnea_setup(model, data, inertias, gravity, [q, u, w, dq, du], tau, dtau);
    for i in 0..n {
        let x = data.li_m_i[i];
        let (xv, xa, xdv, xda) = match model.joints[i].parent {
            Some(p) => (
                x.act_inv_motion(&data.v[p]),
                x.act_inv_motion(&data.a[p]),
                x.act_inv_motion(&data.dv[p]),
                x.act_inv_motion(&data.da[p]),
            ),
            None => (
                Motion::ZERO,
                x.act_inv_motion(&a0),
                Motion::ZERO,
                Motion::ZERO,
            ),
        };
        // With v_J = S u_i, v_f = S δq_i: v = X v_p + v_J, δv = (X δv_p − v_f × X v_p) + S δu_i,
        // a = (X a_p + S w_i) + v × v_J, δa = ((X δa_p − v_f × X a_p) + δv × v_J) + v × S δu_i.
        let mut v = xv;
        add_subspace(model, i, u[i], &mut v);
        let mut dv = xdv - subspace_cross_motion(model, i, dq[i], &xv);
        add_subspace(model, i, du[i], &mut dv);
        let mut a = xa;
        add_subspace(model, i, w[i], &mut a);
        let a = a + motion_cross_subspace(model, &v, i, u[i]);
        let da = xda - subspace_cross_motion(model, i, dq[i], &xa)
            + motion_cross_subspace(model, &dv, i, u[i])
            + motion_cross_subspace(model, &v, i, du[i]);
        data.v[i] = v;
        data.dv[i] = dv;
        data.a[i] = a;
        data.da[i] = da;
    }
    force_pass(model, data, inertias, dq, tau, dtau);
}

/// The checks and set-up both tangent RNEA passes start with: the lengths of (q, u, w, δq, δu)
/// and of the outputs, the placements of q, and the root's acceleration (−gravity or zero).
#[inline]
fn tangent_rnea_setup(
    model: &Model,
    data: &mut Data,
    inertias: &[Inertia],
    gravity: bool,
    vectors: [&DVector<f64>; 5],
    tau: &DVector<f64>,
    dtau: &DVector<f64>,
) -> Motion {
    for (v, what) in vectors.into_iter().zip(["q", "u", "w", "dq", "du"]) {
        check_len(model, v, what);
    }
    let n = model.nv();
    assert!(
        inertias.len() == n && tau.len() == n && dtau.len() == n,
        "one inertia, torque and rate per joint"
    );
    update_placements(model, data, vectors[0]);
    if gravity {
        Motion::new(-model.gravity, Vector3::zeros())
    } else {
        Motion::ZERO
    }
}

/// The force half of the tangent RNEA from the body values and tangents in `data.v`,
/// `data.dv`, `data.a`, `data.da`: f_i, δf_i per body, then leaf to root τ_i, δτ_i and the
/// forces carried to the parents (module doc).
#[inline]
fn force_pass(
    model: &Model,
    data: &mut Data,
    inertias: &[Inertia],
    dq: &DVector<f64>,
    tau: &mut DVector<f64>,
    dtau: &mut DVector<f64>,
) {
    let n = model.nv();
    for (i, ine) in inertias.iter().enumerate() {
        let (v, dv, a, da) = (data.v[i], data.dv[i], data.a[i], data.da[i]);
        let iv = ine.mul_motion(&v);
        data.f[i] = ine.mul_motion(&a) + v.cross_force(&iv);
        data.df[i] =
            ine.mul_motion(&da) + dv.cross_force(&iv) + v.cross_force(&ine.mul_motion(&dv));
    }
    for i in (0..n).rev() {
        let f = data.f[i];
        let df = data.df[i];
        tau[i] = subspace_dot(model, i, &f);
        dtau[i] = subspace_dot(model, i, &df);
        if let Some(p) = model.joints[i].parent {
            let x = data.li_m_i[i];
            let fp = x.act_force(&f);
            let dfp = x.act_force(&(df + subspace_cross_force(model, i, dq[i], &f)));
            data.f[p] += fp;
            data.df[p] += dfp;
        }
    }
}

/// Classical acceleration of a frame's origin at w = 0 without gravity (J̇(q,u)u, world axes,
/// the linear part of [`super::frame_classical_acceleration`]), and its derivative along
/// (δq, δu). Returns (acceleration, derivative). Leaves the body values in `data.v`, `data.a`,
/// their tangents in `data.dv`, `data.da` and the body motions along δq in `data.vf`.
pub fn frame_acceleration_directional_derivative(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    u: &DVector<f64>,
    dq: &DVector<f64>,
    du: &DVector<f64>,
    frame: FrameId,
) -> (Vector3<f64>, Vector3<f64>) {
    for (v, what) in [(q, "q"), (u, "u"), (dq, "dq"), (du, "du")] {
        check_len(model, v, what);
    }
    let n = model.nv();
    update_placements(model, data, q);
    for i in 0..n {
        let x = data.li_m_i[i];
        let (xv, xa, xdv, xda, xvf) = match model.joints[i].parent {
            Some(p) => (
                x.act_inv_motion(&data.v[p]),
                x.act_inv_motion(&data.a[p]),
                x.act_inv_motion(&data.dv[p]),
                x.act_inv_motion(&data.da[p]),
                x.act_inv_motion(&data.vf[p]),
            ),
            None => (
                Motion::ZERO,
                Motion::ZERO,
                Motion::ZERO,
                Motion::ZERO,
                Motion::ZERO,
            ),
        };
        let mut v = xv;
        add_subspace(model, i, u[i], &mut v);
        let mut dv = xdv - subspace_cross_motion(model, i, dq[i], &xv);
        add_subspace(model, i, du[i], &mut dv);
        let a = xa + motion_cross_subspace(model, &v, i, u[i]);
        let da = xda - subspace_cross_motion(model, i, dq[i], &xa)
            + motion_cross_subspace(model, &dv, i, u[i])
            + motion_cross_subspace(model, &v, i, du[i]);
        let mut vf = xvf;
        add_subspace(model, i, dq[i], &mut vf);
        data.v[i] = v;
        data.dv[i] = dv;
        data.a[i] = a;
        data.da[i] = da;
        data.vf[i] = vf;
    }
    frame_acceleration_from_body_tangents(model, data, &data.a, &data.da, &data.vf, frame)
}

/// The frame's classical acceleration and its derivative from the body velocities `data.v`,
/// their tangents `data.dv`, the body motions along δq `vf` and the body accelerations
/// (at w = 0, without gravity) `a` with their tangents `da`.
#[inline]
fn frame_acceleration_from_body_tangents(
    model: &Model,
    data: &Data,
    a: &[Motion],
    da: &[Motion],
    vf: &[Motion],
    frame: FrameId,
) -> (Vector3<f64>, Vector3<f64>) {
    let f = &model.frames[frame];
    let Some(b) = f.body else {
        return (Vector3::zeros(), Vector3::zeros());
    };
    let xf = &f.placement;
    let v = xf.act_inv_motion(&data.v[b]);
    let dv = xf.act_inv_motion(&data.dv[b]);
    let a = xf.act_inv_motion(&a[b]);
    let da = xf.act_inv_motion(&da[b]);
    let wf = xf.act_inv_motion(&vf[b]).ang;
    // Classical acceleration in frame axes and its derivative; the frame turns with ω_f along
    // δq, so δ(R c) = R (ω_f × c + δc).
    let c = a.lin + v.ang.cross(&v.lin);
    let dc = da.lin + dv.ang.cross(&v.lin) + v.ang.cross(&dv.lin);
    let rot = data.o_m_i[b].rot * xf.rot;
    (rot * c, rot * (wf.cross(&c) + dc))
}

/// [`rnea_directional_derivative`] and [`frame_acceleration_directional_derivative`] at the
/// same (q, u, δq, δu) in one pass, bit for bit the values of the two calls: the velocity
/// recursion v, its tangent δv and the velocity-product terms v × S u_i, δv × S u_i,
/// v × S δu_i are the same in both, only the accelerations differ (RNEA's carry −gravity and
/// S w_i; the frame's are at w = 0 without gravity, kept in `data.a0`, `data.da0`). Returns the
/// frame's (acceleration, derivative); the torques and their derivative go to `tau`, `dtau`.
#[allow(clippy::too_many_arguments)]
pub fn rnea_frame_acceleration_directional_derivative(
    model: &Model,
    data: &mut Data,
    inertias: &[Inertia],
    gravity: bool,
    q: &DVector<f64>,
    u: &DVector<f64>,
    w: &DVector<f64>,
    dq: &DVector<f64>,
    du: &DVector<f64>,
    frame: FrameId,
    tau: &mut DVector<f64>,
    dtau: &mut DVector<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let n = model.nv();
    let a0 = tangent_rnea_setup(model, data, inertias, gravity, [q, u, w, dq, du], tau, dtau);
    for i in 0..n {
        let x = data.li_m_i[i];
        let (xv, xa, xdv, xda, xa0, xda0, xvf) = match model.joints[i].parent {
            Some(p) => (
                x.act_inv_motion(&data.v[p]),
                x.act_inv_motion(&data.a[p]),
                x.act_inv_motion(&data.dv[p]),
                x.act_inv_motion(&data.da[p]),
                x.act_inv_motion(&data.a0[p]),
                x.act_inv_motion(&data.da0[p]),
                x.act_inv_motion(&data.vf[p]),
            ),
            None => (
                Motion::ZERO,
                x.act_inv_motion(&a0),
                Motion::ZERO,
                Motion::ZERO,
                Motion::ZERO,
                Motion::ZERO,
                Motion::ZERO,
            ),
        };
        // The operations of the two separate recursions, in their order, sharing the terms
        // that are equal in both.
        let mut v = xv;
        add_subspace(model, i, u[i], &mut v);
        let mut dv = xdv - subspace_cross_motion(model, i, dq[i], &xv);
        add_subspace(model, i, du[i], &mut dv);
        let v_vj = motion_cross_subspace(model, &v, i, u[i]);
        let dv_vj = motion_cross_subspace(model, &dv, i, u[i]);
        let v_sdu = motion_cross_subspace(model, &v, i, du[i]);
        let mut a = xa;
        add_subspace(model, i, w[i], &mut a);
        let a = a + v_vj;
        let da = xda - subspace_cross_motion(model, i, dq[i], &xa) + dv_vj + v_sdu;
        let a_0 = xa0 + v_vj;
        let da_0 = xda0 - subspace_cross_motion(model, i, dq[i], &xa0) + dv_vj + v_sdu;
        let mut vf = xvf;
        add_subspace(model, i, dq[i], &mut vf);
        data.v[i] = v;
        data.dv[i] = dv;
        data.a[i] = a;
        data.da[i] = da;
        data.a0[i] = a_0;
        data.da0[i] = da_0;
        data.vf[i] = vf;
    }
    force_pass(model, data, inertias, dq, tau, dtau);
    frame_acceleration_from_body_tangents(model, data, &data.a0, &data.da0, &data.vf, frame)
}

/// [`rnea_frame_acceleration_directional_derivative`] along the flow at zero acceleration
/// argument: w = 0 and δq = u, with δu free — the time derivatives of the bias torques
/// h(q, u) = C(q, u)u + g(q) and of the frame's J̇(q, u)u as q moves at u and u at δu (the
/// controller's ĥ̇ and d/dt(J̇_v q̇) along (q̇, q̈)). The same values up to rounding, with three
/// transforms fewer per body, since along the flow
///
/// - the body moves along δq with its own velocity: v_f = v (no separate recursion);
/// - the joint's own term −S δq_i × X v_p = (X v_p) × v_J = v × v_J, the velocity product the
///   accelerations already carry;
/// - the accelerations with gravity are the frame's (at w = 0, no gravity) plus gravity in
///   body axes, a_g = (0, Rᵀ(−g)) with R the body's world rotation, whose tangent is
///   −v_f × a_g = −(0, ω × Rᵀ(−g)): one acceleration recursion instead of two.
///
/// Returns the frame's (acceleration, derivative); the torques and their derivative go to
/// `tau`, `dtau`. Leaves the body values and tangents in `data` as the general pass does
/// (`data.vf` excepted).
#[allow(clippy::too_many_arguments)]
pub fn bias_frame_acceleration_rate(
    model: &Model,
    data: &mut Data,
    inertias: &[Inertia],
    gravity: bool,
    q: &DVector<f64>,
    u: &DVector<f64>,
    du: &DVector<f64>,
    frame: FrameId,
    tau: &mut DVector<f64>,
    dtau: &mut DVector<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let n = model.nv();
    // w = 0 (its check is u's); the root's acceleration is added per body below.
    tangent_rnea_setup(model, data, inertias, false, [q, u, u, u, du], tau, dtau);
    let minus_g = -model.gravity;
    for i in 0..n {
        let x = data.li_m_i[i];
        let (xv, xdv, xa0, xda0) = match model.joints[i].parent {
            Some(p) => (
                x.act_inv_motion(&data.v[p]),
                x.act_inv_motion(&data.dv[p]),
                x.act_inv_motion(&data.a0[p]),
                x.act_inv_motion(&data.da0[p]),
            ),
            None => (Motion::ZERO, Motion::ZERO, Motion::ZERO, Motion::ZERO),
        };
        let mut v = xv;
        add_subspace(model, i, u[i], &mut v);
        let v_vj = motion_cross_subspace(model, &v, i, u[i]);
        let mut dv = xdv + v_vj;
        add_subspace(model, i, du[i], &mut dv);
        let dv_vj = motion_cross_subspace(model, &dv, i, u[i]);
        let v_sdu = motion_cross_subspace(model, &v, i, du[i]);
        let a_0 = xa0 + v_vj;
        let da_0 = xda0 - subspace_cross_motion(model, i, u[i], &xa0) + dv_vj + v_sdu;
        let (a, da) = if gravity {
            let g_body = data.o_m_i[i].rot.tr_mul(&minus_g);
            (
                a_0 + Motion::new(g_body, Vector3::zeros()),
                da_0 - Motion::new(v.ang.cross(&g_body), Vector3::zeros()),
            )
        } else {
            (a_0, da_0)
        };
        data.v[i] = v;
        data.dv[i] = dv;
        data.a[i] = a;
        data.da[i] = da;
        data.a0[i] = a_0;
        data.da0[i] = da_0;
    }
    force_pass(model, data, inertias, u, tau, dtau);
    frame_acceleration_from_body_tangents(model, data, &data.a0, &data.da0, &data.v, frame)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::{frame_classical_acceleration, rnea};
    use super::*;
    use hfpc_model::load_urdf;
    use rand::{Rng, SeedableRng};

    fn models() -> Vec<Model> {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/robots");
        vec![
            load_urdf(
                format!("{root}/paper4dof.urdf"),
                &["joint4=0".parse().unwrap()],
            )
            .unwrap(),
            load_urdf(format!("{root}/arm7dof.urdf"), &[]).unwrap(),
            load_urdf(format!("{root}/panda.urdf"), &[]).unwrap(),
        ]
    }

    fn random(n: usize, rng: &mut impl Rng, a: f64) -> DVector<f64> {
        DVector::from_fn(n, |_, _| rng.gen_range(-a..a))
    }

    /// `n` body inertias of random standard parameters in ±1, not physically consistent in
    /// general (everything the recursions compute is linear in them).
    pub(crate) fn random_inertias(n: usize, rng: &mut impl Rng) -> Vec<Inertia> {
        (0..n)
            .map(|_| {
                let mut p = [0.0; 10];
                for v in &mut p {
                    *v = rng.gen_range(-1.0..1.0);
                }
                Inertia::from_params(&p)
            })
            .collect()
    }

    /// The fused pass gives bit for bit the torques, the frame acceleration and their
    /// derivatives of the two separate recursions, with and without gravity and w, also for
    /// inertias that are not physically consistent.
    #[test]
    fn fused_pass_equals_the_separate_recursions() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        for model in models() {
            let n = model.nv();
            let (mut fused, mut separate) = (Data::new(&model), Data::new(&model));
            let frame = model.frame_id("tool_tip").unwrap();
            for case in 0..20 {
                let inertias = if case % 3 == 0 {
                    random_inertias(n, &mut rng)
                } else {
                    model.inertias.clone()
                };
                let q = random(n, &mut rng, 2.0);
                let u = random(n, &mut rng, 2.0);
                let w = if case % 2 == 0 {
                    DVector::zeros(n)
                } else {
                    random(n, &mut rng, 2.0)
                };
                let (dq, du) = (random(n, &mut rng, 1.0), random(n, &mut rng, 3.0));
                let gravity = case % 4 < 2;
                let (mut tau, mut dtau) = (DVector::zeros(n), DVector::zeros(n));
                let acc = rnea_frame_acceleration_directional_derivative(
                    &model, &mut fused, &inertias, gravity, &q, &u, &w, &dq, &du, frame, &mut tau,
                    &mut dtau,
                );
                let (mut tau0, mut dtau0) = (DVector::zeros(n), DVector::zeros(n));
                rnea_directional_derivative(
                    &model,
                    &mut separate,
                    &inertias,
                    gravity,
                    &q,
                    &u,
                    &w,
                    &dq,
                    &du,
                    &mut tau0,
                    &mut dtau0,
                );
                let acc0 = frame_acceleration_directional_derivative(
                    &model,
                    &mut separate,
                    &q,
                    &u,
                    &dq,
                    &du,
                    frame,
                );
                assert_eq!((&tau, &dtau), (&tau0, &dtau0), "{} case {case}", model.name);
                assert_eq!(acc, acc0, "{} case {case}", model.name);
            }
        }
    }

    /// Along the flow (δq = u, w = 0) the specialised pass gives the general pass's torques,
    /// frame acceleration and derivatives up to rounding, with and without gravity, also for
    /// inertias that are not physically consistent.
    #[test]
    fn flow_pass_equals_the_general_pass_along_the_flow() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
        for model in models() {
            let n = model.nv();
            let (mut flow, mut general) = (Data::new(&model), Data::new(&model));
            let frame = model.frame_id("tool_tip").unwrap();
            let zeros = DVector::zeros(n);
            for case in 0..20 {
                let inertias = if case % 3 == 0 {
                    random_inertias(n, &mut rng)
                } else {
                    model.inertias.clone()
                };
                let (q, u, du) = (
                    random(n, &mut rng, 2.0),
                    random(n, &mut rng, 2.0),
                    random(n, &mut rng, 3.0),
                );
                let gravity = case % 2 == 0;
                let (mut tau, mut dtau) = (DVector::zeros(n), DVector::zeros(n));
                let acc = bias_frame_acceleration_rate(
                    &model, &mut flow, &inertias, gravity, &q, &u, &du, frame, &mut tau, &mut dtau,
                );
                let (mut tau0, mut dtau0) = (DVector::zeros(n), DVector::zeros(n));
                let acc0 = rnea_frame_acceleration_directional_derivative(
                    &model,
                    &mut general,
                    &inertias,
                    gravity,
                    &q,
                    &u,
                    &zeros,
                    &u,
                    &du,
                    frame,
                    &mut tau0,
                    &mut dtau0,
                );
                let close = |a: &[f64], b: &[f64], what: &str| {
                    let scale = b.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
                    for (x, y) in a.iter().zip(b) {
                        assert!(
                            (x - y).abs() <= 1e-12 * scale,
                            "{} case {case}: {what} {x} vs {y}",
                            model.name
                        );
                    }
                };
                close(tau.as_slice(), tau0.as_slice(), "τ");
                close(dtau.as_slice(), dtau0.as_slice(), "δτ");
                close(acc.0.as_slice(), acc0.0.as_slice(), "acceleration");
                close(acc.1.as_slice(), acc0.1.as_slice(), "its derivative");
                // Not the same bits (the point of the specialisation is other operations).
                if case == 0 {
                    assert_ne!(dtau, zeros, "{}: a moving arm's torques change", model.name);
                }
            }
        }
    }

    /// The tangents equal central differences of RNEA and of the classical acceleration
    /// (step 1e-6: truncation ~1e-12, rounding ~1e-10 relative).
    #[test]
    fn directional_derivatives_match_central_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for model in models() {
            let n = model.nv();
            let mut data = Data::new(&model);
            let frame = model.frame_id("tool_tip").unwrap();
            for case in 0..20 {
                let (q, u, w) = (
                    random(n, &mut rng, 2.0),
                    random(n, &mut rng, 2.0),
                    random(n, &mut rng, 2.0),
                );
                let (dq, du) = (random(n, &mut rng, 1.0), random(n, &mut rng, 3.0));
                let gravity = case % 2 == 0;
                let mut tau = DVector::zeros(n);
                let mut dtau = DVector::zeros(n);
                rnea_directional_derivative(
                    &model,
                    &mut data,
                    &model.inertias.clone(),
                    gravity,
                    &q,
                    &u,
                    &w,
                    &dq,
                    &du,
                    &mut tau,
                    &mut dtau,
                );
                let h = 1e-6;
                let mut m2 = model.clone();
                if !gravity {
                    m2.gravity = Vector3::zeros();
                }
                let mut d2 = Data::new(&m2);
                let value = rnea(&m2, &mut d2, &q, &u, &w).clone();
                let plus = rnea(&m2, &mut d2, &(&q + &dq * h), &(&u + &du * h), &w).clone();
                let minus = rnea(&m2, &mut d2, &(&q - &dq * h), &(&u - &du * h), &w).clone();
                let fd = (plus - minus) / (2.0 * h);
                let scale = 1.0 + fd.amax();
                assert!((&tau - &value).amax() <= 1e-12 * (1.0 + value.amax()));
                assert!(
                    (&dtau - &fd).amax() <= 1e-7 * scale,
                    "{} case {case}: {dtau} vs {fd}",
                    model.name
                );

                let (acc, dacc) = frame_acceleration_directional_derivative(
                    &model, &mut data, &q, &u, &dq, &du, frame,
                );
                let lin = |d: &mut Data, q: &DVector<f64>, u: &DVector<f64>| {
                    frame_classical_acceleration(&model, d, q, u, frame)
                        .fixed_rows::<3>(0)
                        .into_owned()
                };
                let mut d3 = Data::new(&model);
                let value = lin(&mut d3, &q, &u);
                let fd = (lin(&mut d3, &(&q + &dq * h), &(&u + &du * h))
                    - lin(&mut d3, &(&q - &dq * h), &(&u - &du * h)))
                    / (2.0 * h);
                assert!((acc - value).amax() <= 1e-12 * (1.0 + value.amax()));
                assert!(
                    (dacc - fd).amax() <= 1e-7 * (1.0 + fd.amax()),
                    "{} case {case}: {dacc} vs {fd}",
                    model.name
                );
            }
        }
    }
}
