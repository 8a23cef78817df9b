//! Proves that no algorithm allocates after construction: a counting global allocator counts
//! the allocations made by this thread while the hot-path calls run.

use hfpc_dynamics::{
    aba, compute_coriolis_matrix, compute_frame_jacobian, compute_generalized_gravity, crba,
    frame_classical_acceleration, frame_jacobian_time_variation, joint_torque_regressor,
    kinetic_energy, nonlinear_effects, potential_energy, rnea, Arm, ArmDynamics, Data,
};
use nalgebra::{DMatrix, DVector, Vector3};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::count_allocations;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

#[test]
fn hot_paths_do_not_allocate() {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/config/robots/paper4dof.urdf");
    let params = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/robots/paper4dof.base_params.toml"
    );
    let locks = ["joint4=0".parse().unwrap()];
    let mut named = Arm::from_files(urdf.as_ref(), &locks, None, Some(params.as_ref())).unwrap();
    let mut numeric = Arm::from_files(urdf.as_ref(), &locks, None, None).unwrap();
    let model = named.model().clone();
    let tool = named.tool_frame();
    let mut data = Data::new(&model);
    let n = model.nv();
    let q = DVector::from_vec(vec![0.3, -2.6, 0.6]);
    let qd = DVector::from_vec(vec![0.1, -0.2, 0.3]);
    let qdd = DVector::from_vec(vec![1.0, 2.0, 3.0]);
    let (mut d, mut h, mut g) = (DMatrix::zeros(n, n), DVector::zeros(n), DVector::zeros(n));
    let (mut p, mut jv, mut jvd, mut jdq) = (
        Vector3::zeros(),
        DMatrix::zeros(3, n),
        DMatrix::zeros(3, n),
        Vector3::zeros(),
    );
    let (mut j6, mut jd6) = (DMatrix::zeros(6, n), DMatrix::zeros(6, n));
    let mut y = DMatrix::zeros(n, 5);
    let mut sink = 0.0;
    let count = count_allocations(|| {
        for _ in 0..10 {
            sink += rnea(&model, &mut data, &q, &qd, &qdd)[0];
            sink += crba(&model, &mut data, &q)[(0, 0)];
            sink += aba(&model, &mut data, &q, &qd, &qdd)[0];
            sink += nonlinear_effects(&model, &mut data, &q, &qd)[0];
            sink += compute_generalized_gravity(&model, &mut data, &q)[0];
            sink += compute_coriolis_matrix(&model, &mut data, &q, &qd)[(0, 0)];
            compute_frame_jacobian(&model, &mut data, &q, tool, &mut j6);
            frame_jacobian_time_variation(&model, &mut data, &q, &qd, tool, &mut jd6);
            sink += frame_classical_acceleration(&model, &mut data, &q, &qd, tool)[0];
            sink += kinetic_energy(&model, &mut data, &q, &qd);
            sink += potential_energy(&model, &mut data, &q);
            sink += joint_torque_regressor(&model, &mut data, &q, &qd, &qdd)[(0, 0)];
            for arm in [&mut named, &mut numeric] {
                arm.mass_matrix(&q, &mut d);
                arm.nonlinear_effects(&q, &qd, &mut h);
                arm.gravity(&q, &mut g);
                arm.tool_point(&q, &qd, &mut p, &mut jv, &mut jdq);
                arm.tool_jacobian_derivative(&q, &qd, &mut jvd);
                arm.base_regressor(&q, &qd, &qdd, &mut y);
            }
        }
    });
    assert!(sink.is_finite());
    assert_eq!(count, 0, "hot paths allocated {count} times");
    // The counter works.
    assert!(count_allocations(|| drop(vec![1u8; 16])) >= 1);
}
