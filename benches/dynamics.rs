//! Time per call of the dynamics algorithms on paper4dof (joint4 locked, 3 dof), next to
//! Pinocchio's figures (anchors measured through Python; about 0.15 µs of each is binding
//! overhead). Hand-written harness (criterion cannot print anchors): per function, batches
//! sized to ≈ 20 ms, 11 batches, the median per-call time is reported.

mod common;

use common::time_per_call;
use std::hint::black_box;

use hfpc_dynamics::{
    aba, compute_coriolis_matrix, compute_frame_jacobian, crba, forward_kinematics,
    frame_placement, joint_torque_regressor, rnea, Arm, ArmDynamics, Data,
};
use hfpc_model::load_urdf;
use nalgebra::{DMatrix, DVector};

/// Pinocchio through Python (µs per call) and the binding overhead included in it.
const PYTHON_OVERHEAD_US: f64 = 0.15;

fn main() {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/config/robots/paper4dof.urdf");
    let params = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/robots/paper4dof.base_params.toml"
    );
    let locks = ["joint4=0".parse().expect("lock")];
    let model = load_urdf(urdf, &locks).expect("paper4dof.urdf");
    let mut arm = Arm::from_files(urdf.as_ref(), &locks, None, Some(params.as_ref())).expect("arm");
    let tool = model.frame_id("tool_tip").expect("tool_tip");
    let mut data = Data::new(&model);
    let n = model.nv();
    let q = DVector::from_vec(vec![0.34, -2.68, 0.62]);
    let qd = DVector::from_vec(vec![0.1, -0.2, 0.3]);
    let qdd = DVector::from_vec(vec![1.0, 2.0, 3.0]);
    let mut jac = DMatrix::zeros(6, n);
    let mut y = DMatrix::zeros(n, arm.num_base_params());

    let rows: Vec<(&str, f64, Option<f64>)> = vec![
        (
            "FK (frame placement)",
            time_per_call(|| {
                forward_kinematics(&model, &mut data, black_box(&q));
                black_box(frame_placement(&model, &data, tool));
            }),
            None,
        ),
        (
            "frame Jacobian",
            time_per_call(|| {
                compute_frame_jacobian(&model, &mut data, black_box(&q), tool, &mut jac);
                black_box(&jac);
            }),
            None,
        ),
        (
            "RNEA",
            time_per_call(|| {
                black_box(rnea(&model, &mut data, black_box(&q), &qd, &qdd));
            }),
            Some(0.74),
        ),
        (
            "CRBA",
            time_per_call(|| {
                black_box(crba(&model, &mut data, black_box(&q)));
            }),
            Some(0.47),
        ),
        (
            "ABA",
            time_per_call(|| {
                black_box(aba(&model, &mut data, black_box(&q), &qd, &qdd));
            }),
            Some(1.31),
        ),
        (
            "regressor (10n standard)",
            time_per_call(|| {
                black_box(joint_torque_regressor(
                    &model,
                    &mut data,
                    black_box(&q),
                    &qd,
                    &qdd,
                ));
            }),
            Some(1.29),
        ),
        (
            "Coriolis matrix",
            time_per_call(|| {
                black_box(compute_coriolis_matrix(
                    &model,
                    &mut data,
                    black_box(&q),
                    &qd,
                ));
            }),
            None,
        ),
        (
            "Arm::base_regressor (named)",
            time_per_call(|| {
                arm.base_regressor(black_box(&q), &qd, &qdd, &mut y);
                black_box(&y);
            }),
            None,
        ),
    ];

    println!("paper4dof, joint4 locked (n = {n}); per call, median of 11 batches");
    println!(
        "{:<30} {:>10} {:>16} {:>8} {:>20} {:>8}",
        "function", "hfpc µs", "pinocchio µs", "ratio", "pin. − 0.15 µs", "ratio"
    );
    for (name, t, anchor) in rows {
        match anchor {
            Some(a) => println!(
                "{:<30} {:>10.3} {:>16.2} {:>8.2} {:>20.2} {:>8.2}",
                name,
                t,
                a,
                t / a,
                a - PYTHON_OVERHEAD_US,
                t / (a - PYTHON_OVERHEAD_US)
            ),
            None => println!(
                "{name:<30} {t:>10.3} {:>16} {:>8} {:>20} {:>8}",
                "—", "—", "—", "—"
            ),
        }
    }
}
