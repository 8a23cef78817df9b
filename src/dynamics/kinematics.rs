//! Forward kinematics (Pinocchio `forwardKinematics`, `updateFramePlacement`).

use nalgebra::{DVector, Matrix3, Vector3};

use super::data::{check_len, motion_subspace, Data};
use crate::model::spatial::axis_angle;
use crate::model::{FrameId, JointKind, Model, Motion, Se3};

/// Placement of body `i` in its parent for joint position `qi`.
#[inline]
pub(crate) fn joint_placement(model: &Model, i: usize, qi: f64) -> Se3 {
    let j = &model.joints[i];
    let motion = match j.kind {
        JointKind::Revolute => Se3::new(axis_angle(&j.axis, qi), Vector3::zeros()),
        JointKind::Prismatic => Se3::new(Matrix3::identity(), j.axis * qi),
    };
    j.placement.compose(&motion)
}

/// Updates `li_m_i` and `o_m_i` for configuration `q`.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &DVector<f64>) {
    check_len(model, q, "q");
    for i in 0..model.nv() {
        let li = joint_placement(model, i, q[i]);
        data.li_m_i[i] = li;
        data.o_m_i[i] = match model.joints[i].parent {
            Some(p) => data.o_m_i[p].compose(&li),
            None => li,
        };
    }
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
