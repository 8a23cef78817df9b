//! Frame Jacobians (Pinocchio `computeFrameJacobian`, `getFrameJacobianTimeVariation`,
//! `getFrameClassicalAcceleration`), all in LOCAL_WORLD_ALIGNED: the frame origin's velocity and
//! the angular velocity, world axes, linear rows first (6×n).

use nalgebra::{DMatrix, DVector, Vector3, Vector6};

use super::data::{motion_subspace, Data};
use super::kinematics::{
    forward_kinematics, forward_kinematics_velocity, frame_body_velocity_world, frame_placement,
};
use super::rnea::forward_pass;
use hfpc_model::{FrameId, Model};

fn check_shape(model: &Model, m: &DMatrix<f64>, what: &str) {
    assert!(
        m.nrows() == 6 && m.ncols() == model.nv(),
        "{what} must be 6×{} (got {}×{})",
        model.nv(),
        m.nrows(),
        m.ncols()
    );
}

/// Fills `j` (6×n) from `data.o_m_i` and `data.s_w` (as left by
/// [`forward_kinematics_velocity`] or [`compute_frame_jacobian`]).
pub fn frame_jacobian_from_data(model: &Model, data: &Data, frame: FrameId, j: &mut DMatrix<f64>) {
    check_shape(model, j, "jacobian");
    super::data::zero(j);
    let p = frame_placement(model, data, frame).trans;
    let mut k_opt = model.frames[frame].body;
    while let Some(k) = k_opt {
        let s = data.s_w[k];
        let lin = s.point_velocity(&p);
        for r in 0..3 {
            j[(r, k)] = lin[r];
            j[(r + 3, k)] = s.ang[r];
        }
        k_opt = model.joints[k].parent;
    }
}

/// Frame Jacobian J(q) (6×n, LOCAL_WORLD_ALIGNED, linear rows first).
pub fn compute_frame_jacobian(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    frame: FrameId,
    j: &mut DMatrix<f64>,
) {
    forward_kinematics(model, data, q);
    for i in 0..model.nv() {
        data.s_w[i] = data.o_m_i[i].act_motion(&motion_subspace(model, i));
    }
    frame_jacobian_from_data(model, data, frame, j);
}

/// Fills `jdot` (6×n) from the data of the last [`forward_kinematics_velocity`].
pub fn frame_jacobian_time_variation_from_data(
    model: &Model,
    data: &Data,
    frame: FrameId,
    jdot: &mut DMatrix<f64>,
) {
    check_shape(model, jdot, "jacobian time variation");
    super::data::zero(jdot);
    let p = frame_placement(model, data, frame).trans;
    let pd = frame_body_velocity_world(model, data, frame).point_velocity(&p);
    let mut k_opt = model.frames[frame].body;
    while let Some(k) = k_opt {
        let s = data.s_w[k];
        let sd = data.sdot_w[k];
        // d/dt (s.lin + s.ang × p) with ṡ = v_k × s.
        let lin = sd.lin + sd.ang.cross(&p) + s.ang.cross(&pd);
        for r in 0..3 {
            jdot[(r, k)] = lin[r];
            jdot[(r + 3, k)] = sd.ang[r];
        }
        k_opt = model.joints[k].parent;
    }
}

/// Time derivative J̇(q, q̇) of the LOCAL_WORLD_ALIGNED frame Jacobian (6×n).
pub fn frame_jacobian_time_variation(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    frame: FrameId,
    jdot: &mut DMatrix<f64>,
) {
    forward_kinematics_velocity(model, data, q, qd);
    frame_jacobian_time_variation_from_data(model, data, frame, jdot);
}

/// J̇q̇: classical acceleration of the frame origin and angular acceleration at q̈ = 0
/// (world axes, linear first), computed recursively (independent of [`frame_jacobian_time_variation`]).
pub fn frame_classical_acceleration(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    qd: &DVector<f64>,
    frame: FrameId,
) -> Vector6<f64> {
    let zeros = std::mem::take(&mut data.zeros);
    super::data::check_len(model, q, "q");
    super::data::check_len(model, qd, "qd");
    forward_pass(model, data, q, qd, &zeros, false);
    data.zeros = zeros;
    let f = &model.frames[frame];
    let Some(b) = f.body else {
        return Vector6::zeros();
    };
    let v = f.placement.act_inv_motion(&data.v[b]);
    let a = f.placement.act_inv_motion(&data.a[b]);
    let classical: Vector3<f64> = a.lin + v.ang.cross(&v.lin);
    let rot = data.o_m_i[b].rot * f.placement.rot;
    let lin = rot * classical;
    let ang = rot * a.ang;
    Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
}
