//! Properties of the generic algorithms, the closed-form cross-check (spec §3), base parameters
//! and the typed model errors.

use hfpc_dynamics::closed_form::Paper4dof;
use hfpc_dynamics::{
    aba, compute_coriolis_matrix, compute_frame_jacobian, crba, frame_jacobian_time_variation,
    joint_torque_regressor, kinetic_energy, rnea, standard_parameters, Arm, ArmDynamics,
    BaseParameters, Data, ReductionOptions,
};
use hfpc_model::{load_urdf, load_urdf_str, JointLock, Model, ModelError, NamedBaseParamsSpec};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/robots/paper4dof.urdf");
const PARAMS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/config/robots/paper4dof.base_params.toml"
);

fn lock4() -> Vec<JointLock> {
    vec!["joint4=0".parse().unwrap()]
}

fn models() -> Vec<Model> {
    vec![
        load_urdf(URDF, &[]).unwrap(),
        load_urdf(URDF, &lock4()).unwrap(),
    ]
}

/// Random state: q within limits, q̇, q̈ in [−2, 2].
fn state(model: &Model, rng: &mut ChaCha8Rng) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
    let n = model.nv();
    let q = DVector::from_fn(n, |i, _| {
        let j = &model.joints[i];
        rng.gen_range(j.lower..=j.upper)
    });
    let qd = DVector::from_fn(n, |_, _| rng.gen_range(-2.0..=2.0));
    let qdd = DVector::from_fn(n, |_, _| rng.gen_range(-2.0..=2.0));
    (q, qd, qdd)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

fn assert_vec_close(what: &str, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(close(*x, *y, tol), "{what}[{k}]: {x:e} vs {y:e}");
    }
}

#[test]
fn mass_matrix_symmetric_positive_definite() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for model in models() {
        let mut data = Data::new(&model);
        for _ in 0..100 {
            let (q, _, _) = state(&model, &mut rng);
            let m = crba(&model, &mut data, &q).clone();
            assert!((&m - m.transpose()).amax() < 1e-14);
            let eig = m.symmetric_eigenvalues();
            assert!(eig.min() > 1e-4, "eigenvalues {eig}");
        }
    }
}

#[test]
fn aba_inverts_rnea() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for model in models() {
        let mut data = Data::new(&model);
        for _ in 0..100 {
            let (q, qd, qdd) = state(&model, &mut rng);
            let tau = rnea(&model, &mut data, &q, &qd, &qdd).clone();
            let back = aba(&model, &mut data, &q, &qd, &tau);
            assert_vec_close("aba(rnea)", back.as_slice(), qdd.as_slice(), 1e-11);
        }
    }
}

#[test]
fn mass_matrix_derivative_minus_twice_coriolis_is_skew() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let h = 1e-6;
    for model in models() {
        let mut data = Data::new(&model);
        for _ in 0..50 {
            let (q, qd, _) = state(&model, &mut rng);
            let mp = crba(&model, &mut data, &(&q + &qd * h)).clone();
            let mm = crba(&model, &mut data, &(&q - &qd * h)).clone();
            let ddot = (mp - mm) / (2.0 * h);
            let c = compute_coriolis_matrix(&model, &mut data, &q, &qd).clone();
            let n_mat = &ddot - &c * 2.0;
            let sym = (&n_mat + n_mat.transpose()).amax();
            assert!(sym < 1e-7, "Ḋ − 2C not skew: |N + Nᵀ| = {sym:e}");
            // And C q̇ is the velocity part of the nonlinear effects.
            let zero = DVector::zeros(model.nv());
            let g = rnea(&model, &mut data, &q, &zero, &zero).clone();
            let hq = rnea(&model, &mut data, &q, &qd, &zero).clone();
            assert_vec_close("C q̇", (&c * &qd).as_slice(), (hq - g).as_slice(), 1e-12);
        }
    }
}

#[test]
fn jacobian_derivative_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let h = 1e-6;
    for model in models() {
        let n = model.nv();
        let tool = model.frame_id("tool_tip").unwrap();
        let mut data = Data::new(&model);
        let (mut jp, mut jm, mut jd) = (
            DMatrix::zeros(6, n),
            DMatrix::zeros(6, n),
            DMatrix::zeros(6, n),
        );
        for _ in 0..50 {
            let (q, qd, _) = state(&model, &mut rng);
            compute_frame_jacobian(&model, &mut data, &(&q + &qd * h), tool, &mut jp);
            compute_frame_jacobian(&model, &mut data, &(&q - &qd * h), tool, &mut jm);
            frame_jacobian_time_variation(&model, &mut data, &q, &qd, tool, &mut jd);
            let fd = (&jp - &jm) / (2.0 * h);
            assert!((&fd - &jd).amax() < 1e-7, "J̇ vs FD: {}", (&fd - &jd).amax());
        }
    }
}

#[test]
fn free_motion_conserves_energy() {
    for mut model in models() {
        model.gravity = Vector3::zeros();
        let n = model.nv();
        let mut data = Data::new(&model);
        let zero = DVector::zeros(n);
        let mut q = DVector::from_fn(n, |i, _| 0.3 + 0.2 * i as f64);
        let mut qd = DVector::from_fn(n, |i, _| if i % 2 == 0 { 1.0 } else { -0.8 });
        let e0 = kinetic_energy(&model, &mut data, &q, &qd);
        let dt = 1e-3;
        let mut accel =
            |q: &DVector<f64>, qd: &DVector<f64>| aba(&model, &mut data, q, qd, &zero).clone();
        for _ in 0..2000 {
            let k1q = qd.clone();
            let k1v = accel(&q, &qd);
            let k2q = &qd + &k1v * (dt / 2.0);
            let k2v = accel(&(&q + &k1q * (dt / 2.0)), &k2q);
            let k3q = &qd + &k2v * (dt / 2.0);
            let k3v = accel(&(&q + &k2q * (dt / 2.0)), &k3q);
            let k4q = &qd + &k3v * dt;
            let k4v = accel(&(&q + &k3q * dt), &k4q);
            q += (&k1q + &k2q * 2.0 + &k3q * 2.0 + &k4q) * (dt / 6.0);
            qd += (&k1v + &k2v * 2.0 + &k3v * 2.0 + &k4v) * (dt / 6.0);
        }
        let mut data = Data::new(&model);
        let e1 = kinetic_energy(&model, &mut data, &q, &qd);
        assert!(((e1 - e0) / e0).abs() < 1e-6, "energy drift {e0} → {e1}");
    }
}

fn named_arm() -> Arm {
    Arm::from_files(
        URDF.as_ref(),
        &lock4(),
        Some("tool_tip"),
        Some(PARAMS.as_ref()),
    )
    .unwrap()
}

#[test]
fn spec_pi_values_reproduced() {
    let expect = [16.566, 2.3700284, 0.84770274, 0.55285782, 0.65450782];
    let pi = Paper4dof::SPEC.pi();
    let arm = named_arm();
    assert_eq!(arm.num_base_params(), 5);
    assert_eq!(arm.base_param_names(), ["pi1", "pi2", "pi3", "pi4", "pi5"]);
    for k in 0..5 {
        assert!((pi[k] - expect[k]).abs() < 5e-9, "π{} = {}", k + 1, pi[k]);
        assert!(
            close(arm.base_params()[k], pi[k], 1e-13),
            "named π{}",
            k + 1
        );
    }
}

#[test]
fn generic_matches_closed_form() {
    let cf = Paper4dof::SPEC;
    let pi = cf.pi();
    let mut arm = named_arm();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let model = arm.model().clone();
    let (mut d, mut h, mut g) = (DMatrix::zeros(3, 3), DVector::zeros(3), DVector::zeros(3));
    let (mut p, mut jv, mut jdq) = (Vector3::zeros(), DMatrix::zeros(3, 3), Vector3::zeros());
    let mut y = DMatrix::zeros(3, 5);
    for _ in 0..100 {
        let (q, qd, qdd) = state(&model, &mut rng);
        let (q3, qd3, qdd3) = (
            Vector3::from_column_slice(q.as_slice()),
            Vector3::from_column_slice(qd.as_slice()),
            Vector3::from_column_slice(qdd.as_slice()),
        );
        arm.mass_matrix(&q, &mut d);
        let dc = cf.mass_matrix(&pi, &q3);
        assert!((&d - DMatrix::from_column_slice(3, 3, dc.as_slice())).amax() < 1e-12);
        arm.gravity(&q, &mut g);
        assert_vec_close("g", g.as_slice(), cf.gravity(&pi, &q3).as_slice(), 1e-12);
        arm.nonlinear_effects(&q, &qd, &mut h);
        let hc = cf.coriolis_qd(&pi, &q3, &qd3) + cf.gravity(&pi, &q3);
        assert_vec_close("h", h.as_slice(), hc.as_slice(), 1e-12);
        arm.tool_point(&q, &qd, &mut p, &mut jv, &mut jdq);
        assert!((p - cf.tool_point(&q3)).amax() < 1e-12);
        // J_v and J̇_v q̇ by differentiating the closed-form tool point.
        let e = 1e-6;
        for k in 0..3 {
            let mut qp = q3;
            let mut qm = q3;
            qp[k] += e;
            qm[k] -= e;
            let col = (cf.tool_point(&qp) - cf.tool_point(&qm)) / (2.0 * e);
            assert!((col - jv.column(k)).amax() < 1e-8);
        }
        // Y_named π = τ (spec π from §1 constants), and equals the closed-form regressor.
        arm.base_regressor(&q, &qd, &qdd, &mut y);
        let yc = cf.regressor(&q3, &qd3, &qdd3);
        assert!((&y - DMatrix::from_column_slice(3, 5, yc.as_slice())).amax() < 1e-12);
        let tau = y.clone() * DVector::from_column_slice(&pi);
        let (m, data) = arm.parts_mut();
        let tau_rnea = rnea(m, data, &q, &qd, &qdd);
        assert_vec_close("Y π", tau.as_slice(), tau_rnea.as_slice(), 1e-9);
        let tau_cf = cf.inverse_dynamics(&pi, &q3, &qd3, &qdd3);
        assert_vec_close(
            "closed form τ",
            tau_cf.as_slice(),
            tau_rnea.as_slice(),
            1e-12,
        );
    }
}

/// paper4dof with general inertias: products of inertia and off-axis COMs everywhere.
fn general_urdf() -> String {
    let text = std::fs::read_to_string(URDF).unwrap();
    let mut out = String::new();
    let mut k = 0;
    for line in text.lines() {
        if line.contains("<inertia ") && !line.contains("ixx=\"0\"") {
            k += 1;
            let d = 0.01 * k as f64;
            out.push_str(&format!(
                "      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>\n",
                0.05 + d,
                0.003 * k as f64,
                -0.002,
                0.06 + d,
                0.001 * k as f64,
                0.07 + d
            ));
        } else if line.contains("<origin xyz=") && out.ends_with("<inertial>\n") {
            out.push_str(&format!(
                "      <origin xyz=\"{} {} {}\" rpy=\"0.1 0.2 0.3\"/>\n",
                0.01 * k as f64 + 0.02,
                -0.03,
                0.04
            ));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

#[test]
fn numeric_base_parameters_rank_and_exactness() {
    let locked = load_urdf(URDF, &lock4()).unwrap();
    let general = load_urdf_str(&general_urdf(), &lock4()).unwrap();
    assert!(general.inertias[2].i_o[(0, 1)].abs() > 1e-4);
    let cases = [
        (&locked, ReductionOptions::for_model(&locked), 5),
        (
            &locked,
            ReductionOptions {
                known_zeros: false,
                ..ReductionOptions::for_model(&locked)
            },
            9,
        ),
        (&general, ReductionOptions::for_model(&general), 9),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for (model, opts, rank) in cases {
        let b = BaseParameters::compute(model, &opts);
        assert_eq!(b.len(), rank, "pivots {:?}", b.pivots);
        // Y φ = Y_b π_b = Y_b (φ_ind + K_d φ_dep) and both equal RNEA.
        let phi = standard_parameters(model);
        assert!((&b.base_map * &phi - &b.values).amax() < 1e-14);
        let mut data = Data::new(model);
        for _ in 0..20 {
            let (q, qd, qdd) = state(model, &mut rng);
            let y = joint_torque_regressor(model, &mut data, &q, &qd, &qdd).clone();
            let yb = y.select_columns(b.independent.iter());
            let tau = rnea(model, &mut data, &q, &qd, &qdd).clone();
            assert_vec_close("Y φ", (&y * &phi).as_slice(), tau.as_slice(), 1e-12);
            assert_vec_close(
                "Y_b π_b",
                (&yb * &b.values).as_slice(),
                tau.as_slice(),
                1e-10,
            );
            for (d, &c) in b.dependent.iter().enumerate() {
                if !b.known_zeros.contains(&c) {
                    let err = (&yb * b.k_d.column(d) - y.column(c)).amax();
                    assert!(err < 1e-9, "column {c}: {err:e}");
                }
            }
        }
    }
    // Deterministic: the same seed gives the same set.
    let a = BaseParameters::compute_default(&general);
    let b = BaseParameters::compute_default(&general);
    assert_eq!(a.independent, b.independent);
    assert_eq!(a.values, b.values);
    // The spec's five named parameters do not span the 9-dimensional space of general inertias.
    let spec = NamedBaseParamsSpec::load(PARAMS, &general).unwrap();
    assert!(matches!(
        Arm::new(general, None, Some(&spec)),
        Err(ModelError::NamedParam { .. } | ModelError::NamedParamsBasis { .. })
    ));
}

fn with_replaced(from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(URDF).unwrap();
    assert!(text.contains(from), "{from}");
    text.replacen(from, to, 1)
}

#[test]
fn errors_are_typed_and_name_the_element() {
    use ModelError as E;
    let err = |text: String| load_urdf_str(&text, &[]).unwrap_err();
    assert!(matches!(
        load_urdf("/nonexistent/robot.urdf", &[]),
        Err(E::FileNotFound { .. })
    ));
    assert!(matches!(
        load_urdf_str("<robot name='x'><link", &[]),
        Err(E::Parse { .. })
    ));
    // Branching: a second revolute child of link3.
    let branch = with_replaced(
        "  <link name=\"tool_tip\"/>",
        "  <link name=\"tool_tip\"/>\n  <joint name=\"extra\" type=\"revolute\"><parent link=\"link3\"/><child link=\"extra_link\"/><axis xyz=\"1 0 0\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>\n  <link name=\"extra_link\"/>",
    );
    match err(branch) {
        E::BranchingTree { first, second, .. } => {
            assert_eq!((first.as_str(), second.as_str()), ("joint4", "extra"))
        }
        other => panic!("{other:?}"),
    }
    // With joint4 locked a single chain of moving joints remains (extra on link3), so it loads.
    let single = load_urdf_str(
        &with_replaced(
            "  <link name=\"tool_tip\"/>",
            "  <link name=\"tool_tip\"/>\n  <joint name=\"extra\" type=\"revolute\"><parent link=\"link3\"/><child link=\"extra_link\"/><axis xyz=\"1 0 0\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>\n  <link name=\"extra_link\"/>",
        ),
        &lock4(),
    )
    .unwrap();
    assert_eq!(single.nv(), 4);
    match err(with_replaced(
        "<child link=\"link2\"/>",
        "<child link=\"link9\"/>",
    )) {
        E::UnknownLink { joint, link } => {
            assert_eq!((joint.as_str(), link.as_str()), ("joint2", "link9"))
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        load_urdf(URDF, &["joint9=0".parse().unwrap()]),
        Err(E::UnknownJoint { name }) if name == "joint9"
    ));
    assert!(matches!(
        load_urdf(URDF, &["tool_joint=0".parse().unwrap()]),
        Err(E::NotLockable { joint, .. }) if joint == "tool_joint"
    ));
    assert!(matches!(
        load_urdf(URDF, &["joint3=5".parse().unwrap()]),
        Err(E::LockOutsideLimits { joint, .. }) if joint == "joint3"
    ));
    assert!(matches!(
        "joint4".parse::<JointLock>(),
        Err(E::InvalidLock { .. })
    ));
    assert!(matches!(
        "joint4=nan".parse::<JointLock>(),
        Err(E::NonFinite { .. })
    ));
    let model = load_urdf(URDF, &lock4()).unwrap();
    assert!(
        matches!(Arm::new(model, Some("nope"), None), Err(E::UnknownFrame { name }) if name == "nope")
    );
    match err(with_replaced("type=\"revolute\"", "type=\"floating\"")) {
        E::UnsupportedJointType { joint, kind } => {
            assert_eq!((joint.as_str(), kind.as_str()), ("joint2", "floating"))
        }
        other => panic!("{other:?}"),
    }
    match err(with_replaced("xyz=\"0 0 0.1731\"", "xyz=\"0 NaN 0.1731\"")) {
        E::NonFinite { element, .. } => assert!(element.contains("joint2"), "{element}"),
        other => panic!("{other:?}"),
    }
    match err(with_replaced(
        "<mass value=\"2.5\"/>",
        "<mass value=\"inf\"/>",
    )) {
        E::NonFinite { element, .. } => assert!(element.contains("link2"), "{element}"),
        other => panic!("{other:?}"),
    }
    match err(with_replaced("ixx=\"0.005\"", "ixx=\"-0.005\"")) {
        E::InertiaNotPositiveDefinite { link, .. } => assert_eq!(link, "link2"),
        other => panic!("{other:?}"),
    }
    match err(with_replaced("ixx=\"0.005\"", "ixx=\"0.001\"")) {
        E::TriangleInequality { link, .. } => assert_eq!(link, "link2"),
        other => panic!("{other:?}"),
    }
    match err(with_replaced(
        "<mass value=\"2.5\"/>",
        "<mass value=\"-2.5\"/>",
    )) {
        E::InvalidMass { link, .. } => assert_eq!(link, "link2"),
        other => panic!("{other:?}"),
    }
    match err(with_replaced(
        "<axis xyz=\"0 0 1\"/>",
        "<axis xyz=\"0 0 0\"/>",
    )) {
        E::ZeroAxis { joint } => assert_eq!(joint, "joint1"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        err(with_replaced(
            "<link name=\"tool_tip\"/>",
            "<link name=\"tool_tip\"/><link name=\"orphan\"/>"
        )),
        E::NotATree { .. }
    ));
    assert!(matches!(
        err(with_replaced(
            "<link name=\"tool_tip\"/>",
            "<link name=\"link2\"/>"
        )),
        E::DuplicateName { kind: "link", .. }
    ));
    // Named parameter files.
    let spec_err =
        |text: &str| NamedBaseParamsSpec::parse(text, &load_urdf(URDF, &lock4()).unwrap());
    assert!(matches!(
        spec_err("[[param]]\nname = \"a\"\n[param.terms]\n\"link7.m\" = 1.0\n"),
        Err(E::NamedParam { param, .. }) if param == "a"
    ));
    assert!(matches!(
        spec_err("[[param]]\nname = \"a\"\n[param.terms]\n\"link3.mass\" = 1.0\n"),
        Err(E::NamedParam { .. })
    ));
    assert!(matches!(
        spec_err("robot = \"other\"\n[[param]]\nname=\"a\"\n[param.terms]\n\"link3.m\"=1.0\n"),
        Err(E::NamedParamsBasis { .. })
    ));
    let model = load_urdf(URDF, &lock4()).unwrap();
    let text = std::fs::read_to_string(PARAMS).unwrap();
    // Not identifiable: link3's mass alone.
    let bad = text.replacen("\"link1.m\" = 1.0\n\"link2.m\" = 1.0\n", "", 1);
    let spec = NamedBaseParamsSpec::parse(&bad, &model).unwrap();
    match Arm::new(model.clone(), None, Some(&spec)) {
        Err(E::NamedParam { param, reason }) => {
            assert_eq!(param, "pi1");
            assert!(reason.contains("not identifiable"));
        }
        other => panic!("{other:?}"),
    }
    // Dependent: pi5 := pi4.
    let i5 = text.find("name = \"pi5\"").unwrap();
    let dep = format!(
        "{}name = \"pi5\"\n[param.terms]\n\"link3.ixx\" = 1.0\n\"link3.iyy\" = -1.0\n\"link4.m\" = 0.03129361\n\"link4.mz\" = 0.3538\n\"link4.ixx\" = 1.0\n\"link4.izz\" = -1.0\n",
        &text[..i5]
    );
    let spec = NamedBaseParamsSpec::parse(&dep, &model).unwrap();
    assert!(matches!(
        Arm::new(model.clone(), None, Some(&spec)),
        Err(E::NamedParamsBasis { .. })
    ));
    // Too few: drop pi5.
    let few =
        NamedBaseParamsSpec::parse(&text[..text.rfind("[[param]]").unwrap()], &model).unwrap();
    assert!(matches!(
        Arm::new(model, None, Some(&few)),
        Err(E::NamedParamsBasis { .. })
    ));
}
