//! Closed loop with the simulated plant (`hfpc_sim::Plant`) (RK4 at 10 kHz, ZOH voltages saturated at the
//! supply) and `Reference`, the generic URDF model with the named base parameters of spec §3 for
//! both the plant and the controllers, controller at 1 kHz, the full 6.2 s reference on the
//! rigid contact (spec §10 targets). Metrics as spec §9.

use hfpc_config::{Config, ContactModel, ControllerKind};
use hfpc_control::{baseline_params, Estimator, Measurement};
use hfpc_dynamics::{Arm, ArmDynamics};
use hfpc_sim::SensorReading;
use hfpc_task::Reference;
use std::path::Path;

fn config(overrides: &[&str]) -> Config {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Config::load(&root.join("config/paper.toml"), &o).unwrap()
}

fn arm(cfg: &Config) -> Box<dyn ArmDynamics + Send> {
    let locks: Vec<_> = cfg
        .robot
        .locked_joints
        .iter()
        .map(|(k, v)| format!("{k}={v}").parse().unwrap())
        .collect();
    let bp = cfg.robot.base_params.as_ref().map(|p| cfg.resolve(p));
    Box::new(
        Arm::from_files(
            &cfg.resolve(&cfg.robot.urdf),
            &locks,
            Some(&cfg.robot.tool_frame),
            bp.as_deref(),
        )
        .unwrap(),
    )
}

#[derive(Debug, Default)]
struct Metrics {
    max_err_mm: f64,
    rms_err_mm: f64,
    max_err_after_mm: f64,
    force_rms_after_n: f64,
    min_force_n: f64,
    out_of_contact_s: f64,
    max_u_v: f64,
    max_i_a: f64,
    controller_errors: usize,
    diverged: bool,
    projection_clamps: u64,
    final_ratio: Vec<f64>,
}

fn run(kind: ControllerKind, contact: ContactModel) -> Metrics {
    run_with(kind, contact, &[])
}

fn run_with(kind: ControllerKind, contact: ContactModel, overrides: &[&str]) -> Metrics {
    let cfg = config(overrides);
    let reference = Reference::from_config(&cfg.task).unwrap();
    let frame = *reference.frame();
    let mut plant = hfpc_config::build::plant_with_contact(arm(&cfg), &cfg, contact).unwrap();
    plant
        .reset_to_start(&cfg.task, &hfpc_config::build::initial_state_options(&cfg))
        .unwrap();
    let mut adaptive = hfpc_config::build::adaptive_controller(&cfg, arm(&cfg)).unwrap();
    let mut hybrid = hfpc_config::build::hybrid_controller(&cfg, arm(&cfg)).unwrap();
    let true_pi = adaptive.true_params().to_vec();
    let params = baseline_params(kind, &true_pi, &cfg.adaptation).unwrap();
    let mut estimator = Estimator::new(&params, &cfg.controller, &cfg.adaptation).unwrap();
    let t = cfg.controller.period_s;
    let steps = (reference.duration_s() / t).round() as usize;
    let corners = reference.corner_times_s().to_vec();
    let f_d = cfg.task.desired_force_n;
    let mut m = Metrics {
        min_force_n: f64::INFINITY,
        ..Default::default()
    };
    let (mut se, mut sf_after, mut n_after) = (0.0, 0.0, 0usize);
    let mut s = SensorReading::zeros(3);
    let zero = [0.0; 3];
    for k in 0..=steps {
        let tk = k as f64 * t;
        plant.read_sensors(&mut s);
        let r = reference.sample(tk);
        let xp = frame.in_plane(&plant.tool_point_m());
        let err = (xp - r.position_m).norm() * 1e3;
        let ferr = s.normal_force_n - f_d;
        m.max_err_mm = m.max_err_mm.max(err);
        se += err * err;
        if !(tk < 0.2 || corners.iter().any(|&c| tk >= c && tk < c + 0.2)) {
            m.max_err_after_mm = m.max_err_after_mm.max(err);
            sf_after += ferr * ferr;
            n_after += 1;
        }
        m.min_force_n = m.min_force_n.min(s.normal_force_n);
        if s.normal_force_n <= 0.0 {
            m.out_of_contact_s += t;
        }
        m.max_i_a = m.max_i_a.max(s.current_a.amax());
        if k == steps {
            break;
        }
        let meas = Measurement::new(
            s.q.as_slice(),
            s.qd.as_slice(),
            s.current_a.as_slice(),
            s.normal_force_n,
        )
        .unwrap();
        let out = match kind {
            ControllerKind::Hybrid => hybrid.step(&meas, &r),
            ControllerKind::Adaptive => adaptive.step(&meas, &r, estimator.params()),
            _ => adaptive.step(&meas, &r, &params),
        };
        match out {
            Ok(o) => {
                m.max_u_v = o.voltages().iter().fold(m.max_u_v, |a, v| a.max(v.abs()));
                if kind == ControllerKind::Adaptive {
                    estimator.try_update(&o.signals).unwrap();
                }
                if plant.advance(o.voltages(), t).is_err() {
                    m.diverged = true;
                    break;
                }
            }
            Err(_) => {
                m.controller_errors += 1;
                if plant.advance(&zero, t).is_err() {
                    m.diverged = true;
                    break;
                }
            }
        }
    }
    m.rms_err_mm = (se / (steps + 1) as f64).sqrt();
    m.force_rms_after_n = (sf_after / n_after as f64).sqrt();
    let fin = if kind == ControllerKind::Adaptive {
        estimator.params().to_vec()
    } else {
        params
    };
    m.projection_clamps = estimator.clamp_count();
    m.final_ratio = fin.iter().zip(&true_pi).map(|(a, b)| a / b).collect();
    println!("{kind:?} on {contact:?} {overrides:?}: {m:?}");
    m
}

#[test]
fn adaptive_with_30_percent_prior_meets_the_targets() {
    let m = run(ControllerKind::Adaptive, ContactModel::Rigid);
    assert_eq!(m.controller_errors, 0);
    assert!(!m.diverged);
    assert!(m.max_err_mm <= 0.6, "{m:?}");
    assert!(m.max_err_after_mm <= 0.2, "{m:?}");
    assert!(m.force_rms_after_n <= 0.5, "{m:?}");
    assert_eq!(m.out_of_contact_s, 0.0);
    // The discrete-time projection safeguard never acts in the nominal run.
    assert_eq!(m.projection_clamps, 0);
    // π1, π2 converge (spec §10).
    assert!((m.final_ratio[0] - 1.0).abs() < 0.01 && (m.final_ratio[1] - 1.0).abs() < 0.01);
}

#[test]
fn known_parameters_track_within_a_tenth_of_a_millimetre() {
    let m = run(ControllerKind::Known, ContactModel::Rigid);
    assert_eq!(m.controller_errors, 0);
    assert!(!m.diverged);
    assert!(m.max_err_mm <= 0.1, "{m:?}");
    assert!(m.force_rms_after_n <= 0.1, "{m:?}");
}

#[test]
fn fixed_prior_and_classic_hybrid_are_clearly_worse() {
    let fixed = run(ControllerKind::Fixed, ContactModel::Rigid);
    let hybrid = run(ControllerKind::Hybrid, ContactModel::Rigid);
    for m in [&fixed, &hybrid] {
        assert_eq!(m.controller_errors, 0);
        assert!(!m.diverged);
        assert!(!m.diverged);
        assert!(m.max_err_mm > 2.0 && m.max_err_after_mm > 1.0, "{m:?}");
        assert!(m.force_rms_after_n > 1.0, "{m:?}");
    }
    // The classic hybrid loses contact at the corners (spec §10).
    assert!(hybrid.out_of_contact_s > 0.0, "{hybrid:?}");
}

#[test]
fn adaptive_on_the_compliant_contact_meets_the_targets() {
    let m = run(ControllerKind::Adaptive, ContactModel::Compliant);
    assert_eq!(m.controller_errors, 0);
    assert!(!m.diverged);
    assert!(m.max_err_mm <= 0.6, "{m:?}");
    assert!(m.max_err_after_mm <= 0.2, "{m:?}");
    assert!(m.force_rms_after_n <= 0.5, "{m:?}");
}

/// The ablations of spec §7.5, by hand: `cargo test --test control_closed_loop -- --ignored
/// --nocapture`.
#[test]
#[ignore = "ablation study (spec §7.5), run by hand"]
fn ablations() {
    for o in [
        "adaptation.error_filter=false",
        "adaptation.w3_row=false",
        "adaptation.gamma_force=0.0",
        "adaptation.gamma=0.15",
    ] {
        run_with(ControllerKind::Adaptive, ContactModel::Rigid, &[o]);
    }
}
