//! Coriolis matrix C(q, q̇) (Pinocchio `computeCoriolisMatrix`), the Christoffel-consistent
//! factorisation: C q̇ = nonlinear effects − gravity and Ḋ − 2C is skew-symmetric (the property
//! the paper's stability proof uses, eq. 44).
//!
//! With world spatial Jacobians J_i, inertias I_i and twists v_i,
//! C = Σ_i J_iᵀ (I_i J̇_i + B_i J_i), B_i = ½[(v_i ×*) I_i − I_i (v_i ×) + (I_i v_i) ×̄]
//! where `(f ×̄) x = x ×* f` (Echeandia & Wensing 2021). `Ḋ − 2C = Σ (J̇ᵀIJ − JᵀIJ̇) −
//! Σ Jᵀ(I v)×̄ J` is skew because `(f ×̄)` is.
//!
//! Column k of J_i is the world axis s_k for every k on body i's chain (ancestors and i), and
//! `(v_i ×*) I_i − I_i (v_i ×) = İ_i` is the rate of body i's world inertia
//! ([`Inertia::rate`]), so each entry sums over the bodies that carry both joints:
//! C_jk = s_jᵀ (I^c_m ṡ_k + ½(İ^c_m s_k + s_k ×* H^c_m)), where m is the deeper of j and k
//! (zero unless one is on the other's chain), and the composites over the subtree of m —
//! inertia I^c_m = Σ I_i, its rate İ^c_m = Σ İ_i and momentum H^c_m = Σ I_i v_i — add without
//! a transform in world coordinates. One leaf-to-root pass builds them; each (m, k) pair then
//! costs two inertia products and a cross product (Pinocchio's `computeCoriolisMatrix`
//! accumulates the same composites).

use nalgebra::{DMatrix, DVector, Vector3};

use super::data::Data;
use super::kinematics::forward_kinematics_velocity;
use hfpc_model::{Force, Inertia, Model, Motion};

/// C(q, q̇), stored in `data.coriolis`.
pub fn compute_coriolis_matrix<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
) -> &'a DMatrix<f64> {
    forward_kinematics_velocity(model, data, q, qd);
    composite_world_terms(model, data, &model.inertias);
    assemble_coriolis(model, data);
    &data.coriolis
}

/// The terms of the Lagrangian form τ = D(q)q̈ + C(q, q̇)q̇ + g(q) (paper eq. 1 with
/// B(q, q̇)q̇ = C(q, q̇)q̇) for the body inertias `inertias` (any set of standard parameters,
/// e.g. the controller's estimates: all three are linear in them), in one pass over the world
/// quantities of one forward kinematics: D into `data.m` (full symmetric), C (Christoffel, as
/// [`compute_coriolis_matrix`]) into `data.coriolis`, g into `data.tau`.
///
/// With the composite world inertias I^c_i of the module's C: D_ji = s_jᵀ I^c_i s_i for j an
/// ancestor of i (or i), and, since at rest every body's spatial acceleration in the world
/// frame is the same a_g = (−g⃗, 0), g_i = s_iᵀ I^c_i a_g. Being Christoffel-consistent, C also
/// gives Ḋ = C + Cᵀ and ∂(C(q, q̇)q̇)/∂q̇ = 2C: the derivatives of D along q̇ and of the
/// velocity terms in q̇ come with it.
pub fn mass_coriolis_gravity(
    model: &Model,
    data: &mut Data,
    inertias: &[Inertia],
    q: &DVector<f64>,
    qd: &DVector<f64>,
) {
    let n = model.nv();
    assert_eq!(inertias.len(), n, "one inertia per joint");
    forward_kinematics_velocity(model, data, q, qd);
    composite_world_terms(model, data, inertias);
    assemble_coriolis(model, data);
    let a_g = Motion::new(-model.gravity, Vector3::zeros());
    for i in 0..n {
        let ic = data.ycrb[i];
        let s = data.s_w[i];
        let f = ic.mul_motion(&s);
        data.m[(i, i)] = s.dot(&f);
        data.tau[i] = s.dot(&ic.mul_motion(&a_g));
        let mut k = i;
        while let Some(p) = model.joints[k].parent {
            let dpi = data.s_w[p].dot(&f);
            data.m[(p, i)] = dpi;
            data.m[(i, p)] = dpi;
            k = p;
        }
    }
}

/// Leaf to root, the composites of each body's subtree in world coordinates (about the world
/// origin): inertia into `data.ycrb`, its rate into `data.ycrb_rate`, momentum into
/// `data.hcrb`, from the world placements and velocities of [`forward_kinematics_velocity`].
#[inline]
fn composite_world_terms(model: &Model, data: &mut Data, inertias: &[Inertia]) {
    for (i, inertia) in inertias.iter().enumerate() {
        let iw = data.o_m_i[i].act_inertia_compact(inertia);
        let vw = data.v_w[i];
        data.ycrb[i] = iw;
        data.ycrb_rate[i] = iw.rate(&vw);
        data.hcrb[i] = iw.mul_motion(&vw);
    }
    for i in (0..model.nv()).rev() {
        if let Some(p) = model.joints[i].parent {
            let (ic, ic_rate, hc) = (data.ycrb[i], data.ycrb_rate[i], data.hcrb[i]);
            data.ycrb[p] += ic;
            data.ycrb_rate[p] += ic_rate;
            data.hcrb[p] += hc;
        }
    }
}

/// C from the composites of [`composite_world_terms`] into `data.coriolis`: for every body m
/// and every joint k on its chain, F_mk = I^c_m ṡ_k + ½(İ^c_m s_k + s_k ×* H^c_m); then
/// C_jm = s_jᵀ F_mm for j on m's chain and C_mk = s_mᵀ F_mk for k strictly above m.
#[inline]
fn assemble_coriolis(model: &Model, data: &mut Data) {
    super::data::zero(&mut data.coriolis);
    for m in 0..model.nv() {
        let (ic, ic_rate, hc) = (data.ycrb[m], data.ycrb_rate[m], data.hcrb[m]);
        let mut k_opt = Some(m);
        while let Some(k) = k_opt {
            let s = data.s_w[k];
            let half = ic_rate.mul_motion(&s) + s.cross_force(&hc);
            let f = ic.mul_motion(&data.sdot_w[k])
                + Force {
                    lin: half.lin * 0.5,
                    ang: half.ang * 0.5,
                };
            if k == m {
                let mut j_opt = Some(m);
                while let Some(j) = j_opt {
                    data.coriolis[(j, m)] = data.s_w[j].dot(&f);
                    j_opt = model.joints[j].parent;
                }
            } else {
                data.coriolis[(m, k)] = data.s_w[m].dot(&f);
            }
            k_opt = model.joints[k].parent;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::crba::tests::bench_robots;
    use super::super::derivatives::tests::random_inertias;
    use super::super::{compute_generalized_gravity, crba, rnea_directional_derivative};
    use super::*;
    use rand::{Rng, SeedableRng};

    fn max_abs<'a>(x: impl IntoIterator<Item = &'a f64>) -> f64 {
        x.into_iter().fold(0.0, |m: f64, v| m.max(v.abs()))
    }

    /// C = Σ_i J_iᵀ(I_i J̇_i + B_i J_i) summed body by body, as written in the module doc (the
    /// reference for the composite form).
    fn coriolis_body_by_body(
        model: &Model,
        data: &mut Data,
        q: &DVector<f64>,
        qd: &DVector<f64>,
    ) -> DMatrix<f64> {
        forward_kinematics_velocity(model, data, q, qd);
        let n = model.nv();
        let mut c = DMatrix::zeros(n, n);
        for i in 0..n {
            let iw = data.o_m_i[i].act_inertia(&model.inertias[i]);
            let vw = data.v_w[i];
            let ivw = iw.mul_motion(&vw);
            let mut k_opt = Some(i);
            while let Some(k) = k_opt {
                let x = data.s_w[k];
                let b = vw.cross_force(&iw.mul_motion(&x)) - iw.mul_motion(&vw.cross_motion(&x))
                    + x.cross_force(&ivw);
                let col = iw.mul_motion(&data.sdot_w[k])
                    + Force {
                        lin: b.lin * 0.5,
                        ang: b.ang * 0.5,
                    };
                let mut j_opt = Some(i);
                while let Some(j) = j_opt {
                    c[(j, k)] += data.s_w[j].dot(&col);
                    j_opt = model.joints[j].parent;
                }
                k_opt = model.joints[k].parent;
            }
        }
        c
    }

    /// The fused pass gives CRBA's D and RNEA's g to rounding and `compute_coriolis_matrix`'s C
    /// bit for bit, and that C equals the body-by-body sum to rounding, on the bench robots
    /// (serial chains and the UR5/Panda descriptions) at random states.
    #[test]
    fn fused_terms_equal_crba_coriolis_and_gravity() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        for model in bench_robots() {
            let n = model.nv();
            let mut data = Data::new(&model);
            let mut reference = Data::new(&model);
            for _ in 0..20 {
                let q = DVector::from_fn(n, |_, _| rng.gen_range(-3.0..3.0));
                let qd = DVector::from_fn(n, |_, _| rng.gen_range(-2.0..2.0));
                mass_coriolis_gravity(&model, &mut data, &model.inertias, &q, &qd);
                let d = crba(&model, &mut reference, &q).clone();
                let scale = max_abs(d.iter());
                let err = max_abs((&data.m - &d).iter());
                assert!(err <= 1e-13 * scale, "{}: D off by {err:e}", model.name);
                assert_eq!(data.m, data.m.transpose(), "{}: D symmetric", model.name);
                let c = compute_coriolis_matrix(&model, &mut reference, &q, &qd).clone();
                assert_eq!(data.coriolis, c, "{}: C", model.name);
                let c_ref = coriolis_body_by_body(&model, &mut reference, &q, &qd);
                let err = max_abs((&c - &c_ref).iter());
                assert!(
                    err <= 1e-12 * max_abs(c_ref.iter()).max(1.0),
                    "{}: composite C off the body-by-body sum by {err:e}",
                    model.name
                );
                let g = compute_generalized_gravity(&model, &mut reference, &q).clone();
                let err = max_abs((&data.tau - &g).iter());
                assert!(
                    err <= 1e-12 * max_abs(g.iter()).max(1.0),
                    "{}: g off by {err:e}",
                    model.name
                );
            }
        }
    }

    /// The Christoffel identities the controller relies on — Ḋ(q)·q̇ = C + Cᵀ and
    /// ∂(C(q, q̇)q̇)/∂q̇ = 2C — against the tangent recursion of RNEA, for the true inertias and
    /// for random standard parameters that are not physically consistent (the controller's
    /// estimates need not be).
    #[test]
    fn christoffel_identities_match_the_tangent_recursion() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        for model in bench_robots() {
            let n = model.nv();
            let mut data = Data::new(&model);
            let mut tangent = Data::new(&model);
            let zeros = DVector::zeros(n);
            let mut tau = DVector::zeros(n);
            let mut dtau = DVector::zeros(n);
            for trial in 0..10 {
                let inertias = if trial % 2 == 0 {
                    model.inertias.clone()
                } else {
                    random_inertias(n, &mut rng)
                };
                let q = DVector::from_fn(n, |_, _| rng.gen_range(-3.0..3.0));
                let qd = DVector::from_fn(n, |_, _| rng.gen_range(-2.0..2.0));
                mass_coriolis_gravity(&model, &mut data, &inertias, &q, &qd);
                let c = data.coriolis.clone();
                let d_dot = &c + c.transpose();
                let scale = max_abs(d_dot.iter()).max(1e-3);
                for j in 0..n {
                    let mut w = DVector::zeros(n);
                    w[j] = 1.0;
                    // Column j of Ḋ: the derivative of D e_j along (δq, δu) = (q̇, 0).
                    rnea_directional_derivative(
                        &model,
                        &mut tangent,
                        &inertias,
                        false,
                        &q,
                        &zeros,
                        &w,
                        &qd,
                        &zeros,
                        &mut tau,
                        &mut dtau,
                    );
                    let err = max_abs((&dtau - d_dot.column(j)).iter());
                    assert!(
                        err <= 1e-11 * scale,
                        "{}: Ḋ col {j} off by {err:e}",
                        model.name
                    );
                    // ∂h/∂q̇ e_j at w = 0, without gravity: 2 C e_j.
                    rnea_directional_derivative(
                        &model,
                        &mut tangent,
                        &inertias,
                        false,
                        &q,
                        &qd,
                        &zeros,
                        &zeros,
                        &w,
                        &mut tau,
                        &mut dtau,
                    );
                    let err = max_abs((&dtau - c.column(j) * 2.0).iter());
                    assert!(
                        err <= 1e-11 * scale,
                        "{}: ∂h/∂q̇ col {j} off by {err:e}",
                        model.name
                    );
                }
            }
        }
    }
}
