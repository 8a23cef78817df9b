//! Composite-rigid-body algorithm (Featherstone's CRBA, Pinocchio `crba` in its default LOCAL
//! convention): the joint-space inertia matrix D(q) (paper eq. 1) from composite inertias
//! accumulated in the body frames.
//!
//! Leaf to root, for body i with composite inertia I^c_i (body i and everything it carries,
//! about its own origin): F = I^c_i S_i; D_ii = S_iᵀF; F is carried to each ancestor k in turn
//! (`X*` of the joint below k) and D_ki = D_ik = S_kᵀF; then I^c_i is added to its parent's,
//! moved by the joint placement. Only joint placements are needed (no world frames). Into the
//! root body only S_0ᵀ X* F is needed, not X* F: that last step computes the one component
//! (`subspace_dot_act_force`, the same value bit for bit).

use nalgebra::{DMatrix, DVector};

use super::data::Data;
use super::joint_axis::{inertia_times_subspace, subspace_dot, subspace_dot_act_force};
use super::kinematics::update_joint_placements;
use hfpc_model::Model;

/// D(q), full symmetric, stored in `data.m`. Updates the joint placements `data.li_m_i`
/// only (`data.o_m_i` is not needed and not updated, as in Pinocchio's LOCAL `crba`).
pub fn crba<'a>(model: &Model, data: &'a mut Data, q: &DVector<f64>) -> &'a DMatrix<f64> {
    super::data::check_len(model, q, "q");
    update_joint_placements(model, data, q);
    let n = model.nv();
    data.ycrb[..n].copy_from_slice(&model.inertias[..n]);
    for i in (0..n).rev() {
        let mut f = inertia_times_subspace(model, i, &data.ycrb[i]);
        data.m[(i, i)] = subspace_dot(model, i, &f);
        let mut k = i;
        while let Some(p) = model.joints[k].parent {
            let x = &data.li_m_i[k];
            let mki = if model.joints[p].parent.is_some() {
                f = x.act_force(&f);
                subspace_dot(model, p, &f)
            } else {
                subspace_dot_act_force(model, p, x, &f)
            };
            k = p;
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use hfpc_model::load_urdf;
    use rand::{Rng, SeedableRng};

    /// The robots of the dynamics bench (config/robots/).
    pub(crate) fn bench_robots() -> Vec<Model> {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/robots");
        [
            ("paper4dof.urdf", vec!["joint4=0".parse().unwrap()]),
            ("paper4dof.urdf", vec![]),
            ("arm6dof.urdf", vec![]),
            ("arm7dof.urdf", vec![]),
            ("ur5.urdf", vec![]),
            ("panda.urdf", vec![]),
        ]
        .into_iter()
        .map(|(u, locks)| load_urdf(format!("{root}/{u}"), &locks).unwrap())
        .collect()
    }

    /// The recursion with the root step fused equals the plain recursion (every step by the
    /// full force transform) bit for bit, on the bench robots at random q.
    #[test]
    fn fused_root_step_equals_the_full_recursion() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        for model in bench_robots() {
            let n = model.nv();
            let mut data = Data::new(&model);
            for _ in 0..20 {
                let q = DVector::from_fn(n, |_, _| rng.gen_range(-3.0..3.0));
                let d = crba(&model, &mut data, &q).clone();
                let mut ycrb = model.inertias.clone();
                let mut want = DMatrix::zeros(n, n);
                for i in (0..n).rev() {
                    let mut f = inertia_times_subspace(&model, i, &ycrb[i]);
                    want[(i, i)] = subspace_dot(&model, i, &f);
                    let mut k = i;
                    while let Some(p) = model.joints[k].parent {
                        f = data.li_m_i[k].act_force(&f);
                        k = p;
                        want[(k, i)] = subspace_dot(&model, k, &f);
                        want[(i, k)] = want[(k, i)];
                    }
                    if let Some(p) = model.joints[i].parent {
                        let y = data.li_m_i[i].act_inertia_compact(&ycrb[i]);
                        ycrb[p] += y;
                    }
                }
                for (x, y) in d.iter().zip(want.iter()) {
                    assert_eq!(x.to_bits(), y.to_bits(), "{}", model.name);
                }
            }
        }
    }

    /// One-joint models for every signed coordinate axis, both joint kinds, and an oblique
    /// axis of each kind.
    pub(crate) fn axis_models() -> Vec<Model> {
        let mut out = Vec::new();
        for kind in ["revolute", "prismatic"] {
            for axis in [
                "1 0 0",
                "0 1 0",
                "0 0 1",
                "-1 0 0",
                "0 -1 0",
                "0 0 -1",
                "0.6 0 0.8",
            ] {
                let urdf = format!(
                    r#"<robot name="r"><link name="base"/><link name="l1">
                    <inertial><mass value="2"/><inertia ixx="0.3" ixy="0" ixz="0" iyy="0.4"
                    iyz="0" izz="0.5"/></inertial></link>
                    <joint name="j1" type="{kind}"><parent link="base"/><child link="l1"/>
                    <axis xyz="{axis}"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
                    </joint></robot>"#
                );
                out.push(hfpc_model::load_urdf_str(&urdf, &[]).unwrap());
            }
        }
        out
    }
}
