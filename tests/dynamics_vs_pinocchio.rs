//! Every dynamics quantity against Pinocchio (tests/fixtures/pinocchio_<robot>.json, made by
//! tests/fixtures/pinocchio_reference.py): paper4dof (4 joints, and locked at joint4 = 0),
//! arm6dof (UR5-like) and arm7dof (Panda-like, full inertia tensors), and the public
//! descriptions of the UR5 (ur_description) and the Franka Panda with its hand
//! (franka_description), config/robots/ur5.urdf and panda.urdf.
//! Tolerance: |a − b| ≤ 1e-9 · max(1, |b|).

use hfpc_dynamics::{
    aba, compute_coriolis_matrix, compute_frame_jacobian, compute_generalized_gravity, crba,
    forward_kinematics, frame_classical_acceleration, frame_jacobian_time_variation,
    frame_placement, joint_torque_regressor, kinetic_energy, nonlinear_effects, potential_energy,
    rnea, Data,
};
use hfpc_model::{load_urdf, JointLock, Model};
use nalgebra::{DMatrix, DVector};
use serde_json::Value;

const TOL: f64 = 1e-9;
/// D(q) comes from the same recursion as Pinocchio's default `crba` (composite inertias in the
/// body frames), so it agrees to rounding: measured ≤ 2e-15 relative on these fixtures.
const M_TOL: f64 = 1e-12;

fn fixture(robot: &str) -> Value {
    let path = format!(
        "{}/tests/fixtures/pinocchio_{robot}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).expect("fixture present");
    serde_json::from_str(&text).expect("fixture is JSON")
}

fn vector(v: &Value) -> DVector<f64> {
    DVector::from_iterator(
        v.as_array().unwrap().len(),
        v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()),
    )
}

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<DVector<f64>> = v.as_array().unwrap().iter().map(vector).collect();
    let nc = rows.first().map_or(0, |r| r.len());
    DMatrix::from_fn(rows.len(), nc, |i, j| rows[i][j])
}

fn check(what: &str, case: usize, got: &[f64], expect: &[f64]) {
    check_tol(what, case, got, expect, TOL)
}

fn check_tol(what: &str, case: usize, got: &[f64], expect: &[f64], tol: f64) {
    assert_eq!(got.len(), expect.len(), "{what}: length");
    for (k, (a, b)) in got.iter().zip(expect).enumerate() {
        assert!(
            (a - b).abs() <= tol * b.abs().max(1.0),
            "{what} case {case} entry {k}: hfpc {a:e} vs pinocchio {b:e}"
        );
    }
}

fn check_m(what: &str, case: usize, got: &DMatrix<f64>, expect: &DMatrix<f64>) {
    assert_eq!(got.shape(), expect.shape(), "{what}: shape");
    // Compare row-major so the message's entry index reads naturally.
    let g: Vec<f64> = got.transpose().iter().copied().collect();
    let e: Vec<f64> = expect.transpose().iter().copied().collect();
    check(what, case, &g, &e);
}

fn model_for(fx: &Value, entry: &Value) -> Model {
    let locks: Vec<JointLock> = entry["locks"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| JointLock {
            joint: k.clone(),
            value: v.as_f64().unwrap(),
        })
        .collect();
    let path = format!(
        "{}/{}",
        env!("CARGO_MANIFEST_DIR"),
        fx["urdf"].as_str().unwrap()
    );
    load_urdf(path, &locks).unwrap()
}

/// Checks every state of every model of the robot's fixture; returns the number of states.
fn all_quantities_match_pinocchio(robot: &str) -> usize {
    let fx = fixture(robot);
    let mut checked = 0;
    for entry in fx["models"].as_array().unwrap() {
        let model = model_for(&fx, entry);
        let n = model.nv();
        assert_eq!(n as u64, entry["nv"].as_u64().unwrap());
        let mut data = Data::new(&model);
        let tool = model.frame_id("tool_tip").unwrap();
        let mut jac = DMatrix::zeros(6, n);
        let mut jdot = DMatrix::zeros(6, n);
        let cases = entry["cases"].as_array().unwrap();
        assert!(cases.len() >= 50);
        for (ci, c) in cases.iter().enumerate() {
            let (q, qd, qdd) = (vector(&c["q"]), vector(&c["qd"]), vector(&c["qdd"]));
            let m = crba(&model, &mut data, &q).clone();
            let expect_m = matrix(&c["M"]);
            let (g_m, e_m): (Vec<f64>, Vec<f64>) =
                m.iter().copied().zip(expect_m.iter().copied()).unzip();
            check_tol("M", ci, &g_m, &e_m, M_TOL);
            let g = compute_generalized_gravity(&model, &mut data, &q).clone();
            check("g", ci, g.as_slice(), vector(&c["g"]).as_slice());
            let h = nonlinear_effects(&model, &mut data, &q, &qd).clone();
            check("c", ci, (&h - &g).as_slice(), vector(&c["c"]).as_slice());
            let tau = rnea(&model, &mut data, &q, &qd, &qdd);
            check("tau", ci, tau.as_slice(), vector(&c["tau"]).as_slice());
            let cm = compute_coriolis_matrix(&model, &mut data, &q, &qd).clone();
            check_m("C", ci, &cm, &matrix(&c["C"]));
            check(
                "C qd",
                ci,
                (&cm * &qd).as_slice(),
                vector(&c["c"]).as_slice(),
            );
            let ddq = aba(&model, &mut data, &q, &qd, &vector(&c["tau_in"]));
            check("ddq", ci, ddq.as_slice(), vector(&c["ddq"]).as_slice());
            forward_kinematics(&model, &mut data, &q);
            let place = frame_placement(&model, &data, tool);
            check(
                "tool_position",
                ci,
                place.trans.as_slice(),
                vector(&c["tool_position"]).as_slice(),
            );
            let rot = DMatrix::from_fn(3, 3, |i, j| place.rot[(i, j)]);
            check_m("tool_rotation", ci, &rot, &matrix(&c["tool_rotation"]));
            compute_frame_jacobian(&model, &mut data, &q, tool, &mut jac);
            check_m("jacobian", ci, &jac, &matrix(&c["jacobian"]));
            frame_jacobian_time_variation(&model, &mut data, &q, &qd, tool, &mut jdot);
            check_m("jacobian_dot", ci, &jdot, &matrix(&c["jacobian_dot"]));
            let jdqd = &jdot * &qd;
            check(
                "jdot*qd",
                ci,
                jdqd.as_slice(),
                vector(&c["jdot_qd"]).as_slice(),
            );
            let acc = frame_classical_acceleration(&model, &mut data, &q, &qd, tool);
            check(
                "jdot_qd",
                ci,
                acc.as_slice(),
                vector(&c["jdot_qd"]).as_slice(),
            );
            let ke = kinetic_energy(&model, &mut data, &q, &qd);
            check(
                "kinetic_energy",
                ci,
                &[ke],
                &[c["kinetic_energy"].as_f64().unwrap()],
            );
            let pe = potential_energy(&model, &mut data, &q);
            check(
                "potential_energy",
                ci,
                &[pe],
                &[c["potential_energy"].as_f64().unwrap()],
            );
            let y = joint_torque_regressor(&model, &mut data, &q, &qd, &qdd);
            check_m("regressor", ci, y, &matrix(&c["regressor"]));
            checked += 1;
        }
    }
    checked
}

#[test]
fn paper4dof_matches_pinocchio() {
    assert!(all_quantities_match_pinocchio("paper4dof") >= 100);
}

#[test]
fn arm6dof_matches_pinocchio() {
    assert!(all_quantities_match_pinocchio("arm6dof") >= 50);
}

#[test]
fn arm7dof_matches_pinocchio() {
    assert!(all_quantities_match_pinocchio("arm7dof") >= 50);
}

#[test]
fn ur5_matches_pinocchio() {
    assert!(all_quantities_match_pinocchio("ur5") >= 50);
}

#[test]
fn panda_matches_pinocchio() {
    assert!(all_quantities_match_pinocchio("panda") >= 50);
}
