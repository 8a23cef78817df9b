//! Physics of the plant (spec §2, §4, §5, §6) on the paper4dof URDF model.

use hfpc_config::{Config, ContactModel};
use hfpc_dynamics::Arm;
use hfpc_model::JointLock;
use hfpc_sim::{DriveState, InitialStateOptions, Plant, PlantError};
use std::path::Path;

fn config(overrides: &[&str]) -> Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper.toml");
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Config::load(&path, &o).expect("paper config")
}

fn arm(cfg: &Config) -> Arm {
    let locks: Vec<JointLock> = cfg
        .robot
        .locked_joints
        .iter()
        .map(|(j, v)| JointLock {
            joint: j.clone(),
            value: *v,
        })
        .collect();
    Arm::from_files(
        &cfg.resolve(&cfg.robot.urdf),
        &locks,
        Some(&cfg.robot.tool_frame),
        None,
    )
    .expect("paper4dof urdf")
}

fn plant(cfg: &Config, contact: ContactModel) -> Plant {
    hfpc_config::build::plant_with_contact(Box::new(arm(cfg)), cfg, contact).expect("plant")
}

/// Plant at the spec §4 start (vertex A, equilibrium currents, voltages u = R i(0)).
fn plant_at_start(cfg: &Config, contact: ContactModel) -> (Plant, Vec<f64>) {
    let mut p = plant(cfg, contact);
    let s = p
        .reset_to_start(&cfg.task, &hfpc_config::build::initial_state_options(cfg))
        .expect("start");
    (p, s.voltages_v.as_slice().to_vec())
}

#[test]
fn initial_state_reproduces_spec_section_4() {
    let cfg = config(&[]);
    let (mut p, u) = plant_at_start(&cfg, ContactModel::Rigid);
    let i = p.current_a().to_vec();
    let expect = [1.86476, 0.0, -0.917286];
    for j in 0..3 {
        assert!((i[j] - expect[j]).abs() < 5e-6, "i(0) = {i:?}");
        assert!((u[j] - 11.5 * i[j]).abs() < 1e-12);
    }
    assert!(p.contact_state().signed_distance_m.abs() < 1e-13);
    assert!(
        (p.contact_state().force_n - 10.0).abs() < 1e-9,
        "λ = {}",
        p.contact_state().force_n
    );
    let a = p.tool_point_m();
    assert!((a - nalgebra::Vector3::new(-0.30216, -0.15108, -0.24459)).norm() < 1e-5);
    println!(
        "rigid start: q0 = {:?}, i(0) = {i:?}, u = R i(0) = {u:?}",
        p.q()
    );

    let (p, u) = plant_at_start(&cfg, ContactModel::Compliant);
    let q0 = [0.342782, -2.677945, 0.618335];
    for (q, e) in p.q().iter().zip(q0) {
        assert!((q - e).abs() < 1e-6, "q0 = {:?}", p.q());
    }
    assert!((p.contact_state().signed_distance_m + 1e-4).abs() < 1e-13);
    assert!((p.contact_state().force_n - 10.0).abs() < 1e-8);
    println!(
        "compliant start: q0 = {:?}, i(0) = {:?}, u = {u:?}",
        p.q(),
        p.current_a()
    );

    // The default seed (midpoint of the URDF limits) lands in the same branch.
    let mut a = arm(&cfg);
    let limits = InitialStateOptions::default().with_limits_of(a.model());
    let motors = p.motors().to_vec();
    let s = hfpc_sim::initial_state(&mut a, &motors, p.contact(), &cfg.task, &limits).unwrap();
    for (q, e) in s.q.iter().zip(q0) {
        assert!((q - e).abs() < 1e-6, "midpoint seed: {:?}", s.q);
    }
}

#[test]
fn equilibrium_voltages_hold_the_tool_still() {
    let cfg = config(&[]);
    for contact in [ContactModel::Rigid, ContactModel::Compliant] {
        let (mut p, u) = plant_at_start(&cfg, contact);
        let p0 = p.tool_point_m();
        p.advance(&u, 1.0).unwrap();
        let drift = (p.tool_point_m() - p0).norm();
        assert!(drift < 1e-9, "{contact:?}: drift {drift:e} m");
        let f = p.sensors().normal_force_n;
        assert!((f - 10.0).abs() < 1e-6, "{contact:?}: λ = {f}");
        assert!((p.t_s() - 1.0).abs() < 1e-12);
        assert_eq!(p.counters().contact_loss_samples, 0);
        assert_eq!(p.counters().steps, 10_000);
    }
}

/// Voltages around the equilibrium that move the tool along the plane.
fn wiggle(u0: &[f64], t: f64) -> [f64; 3] {
    let w = 2.0 * std::f64::consts::PI;
    [
        u0[0] + 2.0 * (w * t).sin(),
        u0[1] + 6.0 * (1.3 * w * t).sin(),
        u0[2] + 3.0 * (0.7 * w * t).cos() - 3.0,
    ]
}

#[test]
fn rigid_constraint_does_not_drift() {
    let cfg = config(&[]);
    let (mut p, u0) = plant_at_start(&cfg, ContactModel::Rigid);
    let mut max_phi: f64 = 0.0;
    let mut travel: f64 = 0.0;
    let start = p.tool_point_m();
    for k in 0..50_000 {
        let t = k as f64 * 1e-4;
        p.step(&wiggle(&u0, t)).unwrap();
        max_phi = max_phi.max(p.contact_state().signed_distance_m.abs());
        if k % 100 == 0 {
            travel = travel.max((p.tool_point_m() - start).norm());
        }
    }
    assert!(max_phi < 1e-9, "max |φ| = {max_phi:e} m");
    assert!(
        travel > 5e-3,
        "the tool should move along the plane: {travel}"
    );
    println!("rigid: max |φ| over 5 s = {max_phi:e} m, travel {travel:.4} m");
}

#[test]
fn compliant_contact_force_is_k_times_penetration_at_rest() {
    let cfg = config(&[]);
    // Start on the surface (φ = 0, the rigid start) with the compliant equilibrium currents:
    // the tool sinks in to φ = −f_d/k and comes to rest there.
    let (rigid, _) = plant_at_start(&cfg, ContactModel::Rigid);
    let (mut p, u) = plant_at_start(&cfg, ContactModel::Compliant);
    let i0 = p.current_a().to_vec();
    p.set_state(rigid.q(), &[0.0; 3], &i0).unwrap();
    assert!(p.contact_state().force_n.abs() < 1e-9);
    p.advance(&u, 0.5).unwrap();
    let s = p.sensors();
    assert!(s.in_contact);
    let phid = p.contact_state().distance_rate_mps;
    let (k, c) = (cfg.contact.stiffness_n_per_m, cfg.contact.damping_n_s_per_m);
    // At rest along the normal the damper carries < 1e-4 N: λ = kφ (penetration).
    assert!(c * phid.abs() < 1e-4, "not at rest along n: φ̇ = {phid:e}");
    assert!(
        (s.normal_force_n - k * s.penetration_m).abs() < 1e-4,
        "λ = {} vs kφ = {}",
        s.normal_force_n,
        k * s.penetration_m
    );
    assert!((s.normal_force_n - (k * s.penetration_m - c * phid)).abs() < 1e-9);
    // The sinking excites a slow frictionless slide along the plane, which shifts the force
    // balance slightly.
    assert!(
        (s.normal_force_n - 10.0).abs() < 0.05,
        "λ = {}",
        s.normal_force_n
    );
}

#[test]
fn compliant_contact_releases_when_pulled_away() {
    let cfg = config(&[]);
    let (mut p, u) = plant_at_start(&cfg, ContactModel::Compliant);
    // Drive joint 1 (vertical) up hard: the tool leaves the plane (n has a +z component).
    let mut up = u.clone();
    up[0] += 10.0;
    p.advance(&up, 0.1).unwrap();
    let s = p.sensors();
    assert!(!s.in_contact && s.normal_force_n == 0.0 && s.penetration_m < 0.0);
    assert!(p.counters().contact_loss_samples > 0);
}

/// Composite Simpson over samples f_0..f_{2m} at spacing h.
fn simpson(f: &[f64], h: f64) -> f64 {
    let m = (f.len() - 1) / 2;
    let mut s = f[0] + f[2 * m];
    for (k, v) in f.iter().enumerate().take(2 * m).skip(1) {
        s += if k % 2 == 1 { 4.0 } else { 2.0 } * v;
    }
    s * h / 3.0
}

#[test]
fn energy_balance_with_shorted_motors() {
    // Zero voltage (short-circuit braking), no gravity, no contact:
    // E_kin + ½ΣL i² + ∫R i² dt − ∫(K_T − K_e) N i q̇ dt = const (K_T ≠ K_e in Table 1).
    let h = 1e-5;
    let cfg = config(&[&format!("plant.step_s={h}")]);
    let mut p = plant(&cfg, ContactModel::None);
    p.set_gravity(false).unwrap();
    let (q0, _) = plant_at_start(&cfg, ContactModel::Compliant);
    p.set_state(q0.q(), &[0.1, 0.5, -0.3], &[0.5, -0.3, 0.2])
        .unwrap();
    let motors = p.motors().to_vec();
    let power = |p: &Plant| -> (f64, f64) {
        let (i, qd) = (p.current_a(), p.qd());
        let mut joule = 0.0;
        let mut gap = 0.0;
        for (j, m) in motors.iter().enumerate() {
            joule += m.resistance_ohm * i[j] * i[j];
            gap +=
                (m.torque_constant_nm_per_a - m.back_emf_v_per_rad_s) * m.gear_ratio * i[j] * qd[j];
        }
        (joule, gap)
    };
    let e_store = |p: &mut Plant| p.kinetic_energy_j() + p.magnetic_energy_j();
    let e0 = e_store(&mut p);
    let (mut joule, mut gap) = (vec![power(&p).0], vec![power(&p).1]);
    let mut worst: f64 = 0.0;
    for k in 1..=20_000 {
        p.step(&[0.0; 3]).unwrap();
        let (a, b) = power(&p);
        joule.push(a);
        gap.push(b);
        if k % 2 == 0 {
            let e = e_store(&mut p) + simpson(&joule, h) - simpson(&gap, h);
            worst = worst.max((e - e0).abs());
        }
    }
    assert!(worst < 1e-8 * e0, "energy error {worst:e} J of {e0} J");
    // Something actually happened: most of the stored energy was dissipated.
    assert!(e_store(&mut p) < 0.5 * e0);
    println!("energy balance: max error {worst:e} J, E0 = {e0} J");
}

#[test]
fn kinetic_energy_is_conserved_with_drives_disabled() {
    let cfg = config(&[]);
    let mut p = plant(&cfg, ContactModel::None);
    p.set_gravity(false).unwrap();
    for j in 0..3 {
        p.set_drive(j, DriveState::Disabled).unwrap();
    }
    let (q0, _) = plant_at_start(&cfg, ContactModel::Rigid);
    p.set_state(q0.q(), &[0.2, 1.0, -0.7], &[1.0, 1.0, 1.0])
        .unwrap();
    assert_eq!(p.current_a(), &[0.0; 3]);
    let e0 = p.kinetic_energy_j();
    for _ in 0..10_000 {
        p.step(&[5.0, -5.0, 5.0]).unwrap();
    }
    let e1 = p.kinetic_energy_j();
    assert_eq!(p.current_a(), &[0.0; 3]);
    assert!((e1 - e0).abs() < 1e-10 * e0, "{e0} → {e1}");
}

#[test]
fn disabled_drives_fall_freely_under_gravity() {
    let cfg = config(&[]);
    let mut p = plant(&cfg, ContactModel::None);
    for j in 0..3 {
        p.set_drive(j, DriveState::Disabled).unwrap();
    }
    let q0 = [0.4, -2.6, 0.7];
    p.set_state(&q0, &[0.0; 3], &[0.0; 3]).unwrap();
    p.advance(&[0.0; 3], 0.3).unwrap();
    let g = 9.81;
    let expect = q0[0] - 0.5 * g * 0.3 * 0.3;
    assert!(
        (p.q()[0] - expect).abs() < 1e-10,
        "{} vs {expect}",
        p.q()[0]
    );
    assert!((p.qd()[0] + g * 0.3).abs() < 1e-10);
    assert!((p.q()[2] - q0[2]).abs() < 1e-10 && (p.q()[1] - q0[1]).abs() < 1e-12);
}

#[test]
fn constant_voltage_on_free_joint_settles_at_u_over_ke_n() {
    let cfg = config(&[]);
    let mut p = plant(&cfg, ContactModel::None);
    p.set_gravity(false).unwrap();
    // q3 = 0: no centrifugal torque on joint 3, so only joint 2 moves.
    p.set_state(&[0.3, 0.0, 0.0], &[0.0; 3], &[0.0; 3]).unwrap();
    let u = 6.0;
    p.advance(&[0.0, u, 0.0], 1.0).unwrap();
    let expect = u / (2.0 * 10.0);
    assert!(
        (p.qd()[1] - expect).abs() < 1e-8,
        "{} vs {expect}",
        p.qd()[1]
    );
    assert!(p.current_a()[1].abs() < 1e-8);
    assert!(p.qd()[0].abs() < 1e-12 && p.qd()[2].abs() < 1e-12);
}

#[test]
fn blocked_rotor_current_rises_with_l_over_r() {
    // A huge rotor inertia on joint 2 blocks it for the few L/R of the test.
    for (step, tol) in [("1e-4", 2e-4), ("2.5e-6", 1e-10)] {
        let cfg = config(&[
            "motors[1].rotor_inertia_kg_m2=1e6",
            &format!("plant.step_s={step}"),
        ]);
        let mut p = plant(&cfg, ContactModel::None);
        p.set_gravity(false).unwrap();
        p.set_state(&[0.3, 0.0, 0.5], &[0.0; 3], &[0.0; 3]).unwrap();
        let (l, r, u) = (3.16e-3, 11.5, 10.0);
        p.advance(&[0.0, u, 0.0], l / r).unwrap();
        let i = p.current_a()[1];
        let expect = u / r * (1.0 - (-1f64).exp());
        assert!(
            ((i - expect) / expect).abs() < tol,
            "step {step}: i(L/R) = {i} vs {expect}"
        );
        p.advance(&[0.0, u, 0.0], 10.0 * l / r).unwrap();
        assert!((p.current_a()[1] - u / r).abs() < 1e-4 * u / r);
    }
}

/// RK4 at 100 µs is converged for the plant (rigid contact, motors, a voltage changing every
/// 100 µs): it agrees with 25 µs to what was measured here (relative differences q 7.9e-14,
/// q̇ 1.7e-9, i 5.1e-8, λ 4.6e-6; the bounds are ten times those), and the differences shrink
/// with the fourth power of the step.
#[test]
fn step_100us_and_25us_agree() {
    let run = |step: f64| {
        let cfg = config(&[&format!("plant.step_s={step}")]);
        let (mut p, u0) = plant_at_start(&cfg, ContactModel::Rigid);
        let n = (1.0 / step).round() as usize;
        let sub = (1e-4 / step).round() as usize;
        for k in 0..n {
            // voltage changes every 100 µs (same ZOH sequence for both steps)
            let t = (k / sub) as f64 * 1e-4;
            p.step(&wiggle(&u0, t)).unwrap();
        }
        (p.state(), p.sensors().normal_force_n)
    };
    let (a, fa) = run(1e-4);
    let (h, fh) = run(5e-5);
    let (b, fb) = run(2.5e-5);
    let rel = |x: &nalgebra::DVector<f64>, y: &nalgebra::DVector<f64>| (x - y).norm() / y.norm();
    let d = [
        rel(&a.q, &b.q),
        rel(&a.qd, &b.qd),
        rel(&a.current_a, &b.current_a),
        ((fa - fb) / fb).abs(),
    ];
    let d_half = [
        rel(&h.q, &b.q),
        rel(&h.qd, &b.qd),
        rel(&h.current_a, &b.current_a),
        ((fh - fb) / fb).abs(),
    ];
    println!("100 µs vs 25 µs: rel q, qd, i, λ {d:?}; 50 µs vs 25 µs {d_half:?}");
    for (what, x, bound) in [
        ("q", d[0], 1e-12),
        ("qd", d[1], 2e-8),
        ("i", d[2], 5e-7),
        ("λ", d[3], 5e-5),
    ] {
        assert!(x < bound, "{what}: {x:e} (bound {bound:e})");
    }
    // Fourth order: with 25 µs as the reference, an error C·hᵖ gives (1 − 4⁻ᵖ)/(2⁻ᵖ − 4⁻ᵖ):
    // 5 for p = 2, 9 for p = 3, 17 for p = 4, 33 for p = 5. Measured 19.7–19.8 for q̇, i and
    // λ (q is at rounding level, 1e-14, and left out).
    for (what, k) in [("qd", 1), ("i", 2), ("λ", 3)] {
        let r = d[k] / d_half[k];
        assert!(
            (12.0..28.0).contains(&r),
            "{what}: error ratio h / (h/2) {r}"
        );
    }
}

#[test]
fn bad_voltages_are_refused_and_oversupply_saturates() {
    let cfg = config(&[]);
    let (mut p, u) = plant_at_start(&cfg, ContactModel::Rigid);
    let before = p.state();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let e = p.step(&[u[0], bad, u[2]]).unwrap_err();
        assert!(
            matches!(e, PlantError::NonFiniteVoltage { joint: 1, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("joint 1"));
    }
    assert!(p.advance(&[f64::NAN, 0.0, 0.0], 0.01).is_err());
    assert!(matches!(
        p.step(&[1.0, 2.0]).unwrap_err(),
        PlantError::VoltageCount {
            expected: 3,
            got: 2
        }
    ));
    assert_eq!(p.state(), before);
    assert_eq!(p.t_s(), 0.0);
    assert_eq!(p.counters().refused_commands, 5);
    assert_eq!(p.counters().steps, 0);

    p.step(&[100.0, -1000.0, u[2]]).unwrap();
    assert_eq!(p.applied_voltages_v(), &[48.0, -48.0, u[2]]);
    assert_eq!(p.counters().saturated_commands, 2);
    assert!(p.advance(&[0.0; 3], -1.0).is_err());
}

#[test]
fn over_current_faults_the_drive() {
    let cfg = config(&["motors[1].current_limit_a=1.0"]);
    let mut p = plant(&cfg, ContactModel::None);
    p.set_gravity(false).unwrap();
    p.set_state(&[0.3, 0.0, 0.5], &[0.0; 3], &[0.0; 3]).unwrap();
    p.advance(&[0.0, 48.0, 0.0], 0.01).unwrap();
    assert_eq!(p.drive(1), Some(DriveState::Disabled));
    assert_eq!(p.current_a()[1], 0.0);
    assert_eq!(p.counters().current_faults, 1);
}
