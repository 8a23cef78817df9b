//! Forward kinematics (Pinocchio `forwardKinematics`, `updateFramePlacement`).

use nalgebra::DVector;

use super::data::{check_len, motion_subspace, Data};
use hfpc_model::{FrameId, Model, Motion, Se3};

pub(crate) use super::joint_axis::joint_placement;

/// Updates `li_m_i` and `o_m_i` for configuration `q`.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &DVector<f64>) {
    check_len(model, q, "q");
    update_placements(model, data, q);
}

/// `li_m_i` and `o_m_i` for `q`, computed only when `q` differs (bit for bit) from the q they
/// were last computed for: the joint placements (one sin/cos per revolute joint and a
/// composition per body) are the same for every algorithm called at the same q — the adaptive
/// controller evaluates the model 16 times per period at the measured q. The cached values
/// are exactly those a recomputation would give, so results are unchanged.
#[inline]
pub(crate) fn update_placements(model: &Model, data: &mut Data, q: &DVector<f64>) {
    if data.placements_are_for(q) {
        if !data.world_placements_valid() {
            compose_world_placements(model, data);
        }
        return;
    }
    for i in 0..model.nv() {
        let li = joint_placement(model, i, q[i]);
        data.li_m_i[i] = li;
        data.o_m_i[i] = match model.joints[i].parent {
            Some(p) => data.o_m_i[p].compose(&li),
            None => li,
        };
    }
    data.set_placements_for(q, true);
}

/// `o_m_i` from `li_m_i` when `li_m_i` is for the q asked (left by
/// [`update_joint_placements`]).
#[cold]
#[inline(never)]
fn compose_world_placements(model: &Model, data: &mut Data) {
    for i in 0..model.nv() {
        data.o_m_i[i] = match model.joints[i].parent {
            Some(p) => data.o_m_i[p].compose(&data.li_m_i[i]),
            None => data.li_m_i[i],
        };
    }
    data.set_world_placements_valid();
}

/// `li_m_i` only (the recursions in body frames — CRBA, the regressor — need no world
/// placement, as Pinocchio's LOCAL `crba`): `o_m_i` is left stale and recomposed from
/// `li_m_i` by the next [`update_placements`] at the same q, to the same values.
#[inline]
pub(crate) fn update_joint_placements(model: &Model, data: &mut Data, q: &DVector<f64>) {
    if data.placements_are_for(q) {
        return;
    }
    for i in 0..model.nv() {
        data.li_m_i[i] = joint_placement(model, i, q[i]);
    }
    data.set_placements_for(q, false);
}

/// Forward kinematics plus body velocities `v` (body frame) and their world versions `v_w`,
/// world joint axes `s_w` and their rates `sdot_w = v_w × s_w`.
pub fn forward_kinematics_velocity(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
) {
    check_len(model, qd, "qd");
    forward_kinematics(model, data, q);
    for i in 0..model.nv() {
        let s = motion_subspace(model, i);
        let vj = s.scale(qd[i]);
        let v = match model.joints[i].parent {
            Some(p) => data.li_m_i[i].act_inv_motion(&data.v[p]) + vj,
            None => vj,
        };
        data.v[i] = v;
        let omi = data.o_m_i[i];
        let vw = omi.act_motion(&v);
        let sw = omi.act_motion(&s);
        data.v_w[i] = vw;
        data.s_w[i] = sw;
        data.sdot_w[i] = vw.cross_motion(&sw);
    }
}

/// The world quantities of [`forward_kinematics_velocity`] (`v_w`, `s_w`, `sdot_w`) for
/// `bodies` only, from body velocities already in `data.v` and placements already in
/// `data.o_m_i` — e.g. those RNEA's forward pass left at the same (q, q̇): its
/// `v_i = X_i v_parent + S_i q̇_i` is the velocity recursion of the kinematics (S_i q̇_i added
/// to the nonzero axis components only, which changes at most the sign of an exact zero).
/// The same operations per body as [`forward_kinematics_velocity`], so the same values.
#[inline]
pub(crate) fn world_motions_from_body_velocities(model: &Model, data: &mut Data, bodies: &[usize]) {
    for &i in bodies {
        let s = motion_subspace(model, i);
        let omi = data.o_m_i[i];
        let vw = omi.act_motion(&data.v[i]);
        let sw = omi.act_motion(&s);
        data.v_w[i] = vw;
        data.s_w[i] = sw;
        data.sdot_w[i] = vw.cross_motion(&sw);
    }
}

/// World placement of a frame, from the last [`forward_kinematics`].
#[inline]
pub fn frame_placement(model: &Model, data: &Data, frame: FrameId) -> Se3 {
    let f = &model.frames[frame];
    match f.body {
        Some(b) => data.o_m_i[b].compose(&f.placement),
        None => f.placement,
    }
}

/// Spatial velocity of a frame's body at the world origin (zero for base frames), from the last
/// [`forward_kinematics_velocity`].
#[inline]
pub(crate) fn frame_body_velocity_world(model: &Model, data: &Data, frame: FrameId) -> Motion {
    match model.frames[frame].body {
        Some(b) => data.v_w[b],
        None => Motion::ZERO,
    }
}

#[cfg(test)]
mod tests {
    use super::super::{aba, crba, joint_torque_regressor, rnea};
    use super::*;
    use hfpc_model::load_urdf;

    /// The placement cache never serves a stale q: interleaved algorithms at two
    /// configurations give bit for bit what a fresh workspace gives.
    #[test]
    fn cached_placements_equal_fresh_ones() {
        let urdf = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/robots/paper4dof.urdf"
        );
        let model = load_urdf(urdf, &["joint4=0".parse().unwrap()]).unwrap();
        let mut data = Data::new(&model);
        let qa = DVector::from_vec(vec![0.34, -2.68, 0.62]);
        let qb = DVector::from_vec(vec![0.34, -2.68, 0.62 + 1e-15]);
        let qd = DVector::from_vec(vec![0.1, -0.2, 0.3]);
        let qdd = DVector::from_vec(vec![1.0, 2.0, 3.0]);
        for q in [&qa, &qb, &qa, &qa, &qb] {
            let mut fresh = Data::new(&model);
            assert_eq!(crba(&model, &mut data, q), crba(&model, &mut fresh, q));
            let mut fresh = Data::new(&model);
            assert_eq!(
                rnea(&model, &mut data, q, &qd, &qdd),
                rnea(&model, &mut fresh, q, &qd, &qdd)
            );
            let mut fresh = Data::new(&model);
            assert_eq!(
                aba(&model, &mut data, q, &qd, &qdd),
                aba(&model, &mut fresh, q, &qd, &qdd)
            );
            let mut fresh = Data::new(&model);
            assert_eq!(
                joint_torque_regressor(&model, &mut data, q, &qd, &qdd),
                joint_torque_regressor(&model, &mut fresh, q, &qd, &qdd)
            );
        }
        // CRBA and the regressor update the joint placements only; the next forward
        // kinematics at the same q composes the world placements to the fresh values.
        for q in [&qa, &qb, &qb, &qa] {
            crba(&model, &mut data, q);
            forward_kinematics(&model, &mut data, q);
            let mut fresh = Data::new(&model);
            forward_kinematics(&model, &mut fresh, q);
            assert_eq!(data.o_m_i, fresh.o_m_i);
            joint_torque_regressor(&model, &mut data, q, &qd, &qdd);
            forward_kinematics(&model, &mut data, q);
            assert_eq!(data.o_m_i, fresh.o_m_i);
        }
        // Writing a placement by hand and invalidating forces a recomputation.
        forward_kinematics(&model, &mut data, &qa);
        let good = data.o_m_i[2];
        data.o_m_i[2] = Se3::IDENTITY;
        data.invalidate_placements();
        forward_kinematics(&model, &mut data, &qa);
        assert_eq!(data.o_m_i[2], good);
    }
}
