//! Closed-loop checks of the controllers (spec §10 targets): the paper4dof closed form on the
//! rigid contact of spec §5 (Baumgarte ω = 200 rad/s), DC motors with ±48 V saturation, RK4 at
//! 10 kHz with zero-order-hold voltages, controller at 1 kHz, the full 6.2 s reference.
//! Metrics as spec §9 (samples at t = kT; "after transients" drops t < 0.2 s and 0.2 s after
//! every corner).

use super::test_support::{paper_config, ClosedFormArm};
use super::{baseline_params, AdaptiveController, Estimator, HybridController, Measurement};
use crate::config::{Config, ControllerKind};
use crate::task::{ComplianceFrame, Reference};
use nalgebra::{Matrix3, Vector3};

struct RigidPlant {
    /// Compliant contact (k, c) instead of the rigid constraint.
    compliant: Option<(f64, f64)>,
    arm: ClosedFormArm,
    frame: ComplianceFrame,
    offset: f64,
    omega: f64,
    torque_per_amp: Vector3<f64>,
    emf: Vector3<f64>,
    r: Vector3<f64>,
    l: Vector3<f64>,
    supply: Vector3<f64>,
    q: Vector3<f64>,
    qd: Vector3<f64>,
    i: Vector3<f64>,
}

type State = (Vector3<f64>, Vector3<f64>, Vector3<f64>);

impl RigidPlant {
    fn new(
        cfg: &Config,
        frame: ComplianceFrame,
        a_world: Vector3<f64>,
        compliant: bool,
    ) -> RigidPlant {
        let arm = ClosedFormArm::new();
        let m = &cfg.motors;
        let v = |f: &dyn Fn(usize) -> f64| Vector3::new(f(0), f(1), f(2));
        let n = frame.normal();
        let offset = -n.dot(&frame.origin);
        // Start at A on the plane (Newton IK), at rest, currents at the true static equilibrium.
        let mut q = Vector3::new(0.342782, -2.677945, 0.618335);
        for _ in 0..50 {
            let err = arm.c.tool_point(&q) - a_world;
            q -= arm.jv(&q).try_inverse().unwrap() * err;
        }
        assert!((arm.c.tool_point(&q) - a_world).norm() < 1e-12);
        let compliant =
            compliant.then_some((cfg.contact.stiffness_n_per_m, cfg.contact.damping_n_s_per_m));
        if let Some((k, _)) = compliant {
            // Pressed in by f_d/k along −n.
            let target = a_world - n * (cfg.task.desired_force_n / k);
            for _ in 0..50 {
                let err = arm.c.tool_point(&q) - target;
                q -= arm.jv(&q).try_inverse().unwrap() * err;
            }
        }
        let torque_per_amp = v(&|j| m[j].gear_ratio * m[j].torque_constant_nm_per_a);
        let tau =
            arm.c.gravity(&arm.pi, &q) - arm.jv(&q).transpose() * n * cfg.task.desired_force_n;
        let i = tau.component_div(&torque_per_amp);
        RigidPlant {
            compliant,
            frame,
            offset,
            omega: cfg.contact.baumgarte_omega_rad_s,
            torque_per_amp,
            emf: v(&|j| m[j].gear_ratio * m[j].back_emf_v_per_rad_s),
            r: v(&|j| m[j].resistance_ohm),
            l: v(&|j| m[j].inductance_h),
            supply: v(&|j| m[j].supply_voltage_v),
            arm,
            q,
            qd: Vector3::zeros(),
            i,
        }
    }

    /// (q̈, di/dt, λ) at a state for voltages u (spec §5 rigid contact).
    fn deriv(&self, s: &State, u: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, f64) {
        let (q, qd, i) = s;
        let d = self.arm.mass(q);
        let h = self.arm.bias(q, qd);
        let tau = self.torque_per_amp.component_mul(i);
        let d_inv: Matrix3<f64> = d.try_inverse().unwrap();
        let qdd_free = d_inv * (tau - h);
        let n = self.frame.normal();
        let jv = self.arm.jv(q);
        let jn = n.transpose() * jv;
        let phi = n.dot(&self.arm.c.tool_point(q)) + self.offset;
        let phid = (jn * qd)[0];
        let jdqd = n.dot(&(self.arm.jv_dot(q, qd) * qd));
        let w = self.omega;
        let lambda = match self.compliant {
            Some((k, c)) => (-k * phi - c * phid).max(0.0),
            None => {
                (-2.0 * w * phid - w * w * phi - jdqd - (jn * qdd_free)[0])
                    / (jn * d_inv * jn.transpose())[0]
            }
        };
        let qdd = qdd_free + d_inv * jn.transpose() * lambda;
        let di = (u - self.r.component_mul(i) - self.emf.component_mul(qd)).component_div(&self.l);
        (qdd, di, lambda)
    }

    fn normal_force(&self) -> f64 {
        self.deriv(&(self.q, self.qd, self.i), &Vector3::zeros()).2
    }

    fn rk4(&mut self, u: &Vector3<f64>, h: f64) {
        let f = |s: &State| {
            let (qdd, di, _) = self.deriv(s, u);
            (s.1, qdd, di)
        };
        let s0 = (self.q, self.qd, self.i);
        let add = |s: &State, k: &State, c: f64| (s.0 + k.0 * c, s.1 + k.1 * c, s.2 + k.2 * c);
        let k1 = f(&s0);
        let k2 = f(&add(&s0, &k1, h / 2.0));
        let k3 = f(&add(&s0, &k2, h / 2.0));
        let k4 = f(&add(&s0, &k3, h));
        self.q += (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (h / 6.0);
        self.qd += (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (h / 6.0);
        self.i += (k1.2 + k2.2 * 2.0 + k3.2 * 2.0 + k4.2) * (h / 6.0);
    }
}

#[derive(Debug, Default)]
struct Metrics {
    max_err_mm: f64,
    rms_err_mm: f64,
    max_err_after_mm: f64,
    force_rms_after_n: f64,
    force_rms_n: f64,
    min_force_n: f64,
    out_of_contact_s: f64,
    max_u_v: f64,
    max_i_a: f64,
    errors: usize,
    diverged_at_s: Option<f64>,
    final_ratio: Vec<f64>,
}

fn run(kind: ControllerKind, compliant: bool) -> Metrics {
    run_with(kind, compliant, &[])
}

fn run_with(kind: ControllerKind, compliant: bool, overrides: &[&str]) -> Metrics {
    let cfg = paper_config(overrides);
    let reference = Reference::from_config(&cfg.task).unwrap();
    let frame = *reference.frame();
    let a_world = frame.to_world(&reference.sample(0.0).position_m);
    let mut plant = RigidPlant::new(&cfg, frame, a_world, compliant);
    let t = cfg.controller.period_s;
    let sub = (t / cfg.plant.step_s).round() as usize;
    let h = t / sub as f64;
    let true_pi = plant.arm.pi.to_vec();
    let params = baseline_params(kind, &true_pi, &cfg.adaptation).unwrap();
    let mut adaptive =
        AdaptiveController::from_config(&cfg, Box::new(ClosedFormArm::new())).unwrap();
    let mut hybrid = HybridController::from_config(&cfg, Box::new(ClosedFormArm::new())).unwrap();
    let mut estimator = Estimator::new(&params, &cfg.controller, &cfg.adaptation).unwrap();
    let steps = (reference.duration_s() / t).round() as usize;
    let corners = reference.corner_times_s().to_vec();
    let mut m = Metrics {
        min_force_n: f64::INFINITY,
        ..Default::default()
    };
    let (mut se, mut n_all, mut sf_after, mut sf, mut n_after) = (0.0, 0usize, 0.0, 0.0, 0usize);
    for k in 0..=steps {
        let tk = k as f64 * t;
        let r = reference.sample(tk);
        let lambda = plant.normal_force();
        let meas = Measurement::new(
            plant.q.as_slice(),
            plant.qd.as_slice(),
            plant.i.as_slice(),
            lambda,
        )
        .unwrap();
        // Metrics of this sample.
        let xp = frame.in_plane(&plant.arm.c.tool_point(&plant.q));
        let err = (xp - r.position_m).norm() * 1e3;
        let ferr = lambda - cfg.task.desired_force_n;
        m.max_err_mm = m.max_err_mm.max(err);
        se += err * err;
        sf += ferr * ferr;
        n_all += 1;
        let transient = tk < 0.2 || corners.iter().any(|&c| tk >= c && tk < c + 0.2);
        if !transient {
            m.max_err_after_mm = m.max_err_after_mm.max(err);
            sf_after += ferr * ferr;
            n_after += 1;
        }
        m.min_force_n = m.min_force_n.min(lambda);
        if lambda <= 0.0 {
            m.out_of_contact_s += t;
        }
        m.max_i_a = m.max_i_a.max(plant.i.amax());
        if k == steps {
            break;
        }
        let out = match kind {
            ControllerKind::Hybrid => hybrid.step(&meas, &r),
            ControllerKind::Adaptive => adaptive.step(&meas, &r, estimator.params()),
            _ => adaptive.step(&meas, &r, &params),
        };
        let u = match out {
            Ok(o) => {
                m.max_u_v = m
                    .max_u_v
                    .max(o.voltages().iter().fold(0.0f64, |a, v| a.max(v.abs())));
                if kind == ControllerKind::Adaptive {
                    estimator.try_update(&o.signals).unwrap();
                }
                Vector3::new(o.voltages()[0], o.voltages()[1], o.voltages()[2])
            }
            Err(_) => {
                m.errors += 1;
                Vector3::zeros()
            }
        };
        let u = u.zip_map(&plant.supply, |v, s| v.clamp(-s, s));
        for _ in 0..sub {
            plant.rk4(&u, h);
        }
        assert!(
            plant.q.iter().all(|v| v.is_finite()),
            "{kind:?} diverged at {tk}"
        );
    }
    m.rms_err_mm = (se / n_all as f64).sqrt();
    m.force_rms_n = (sf / n_all as f64).sqrt();
    m.force_rms_after_n = (sf_after / n_after as f64).sqrt();
    let fin = if kind == ControllerKind::Adaptive {
        estimator.params().to_vec()
    } else {
        params
    };
    m.final_ratio = fin.iter().zip(&true_pi).map(|(a, b)| a / b).collect();
    println!("{kind:?} (compliant: {compliant}, {overrides:?}): {m:?}");
    m
}

#[test]
fn known_parameters_track() {
    let m = run(ControllerKind::Known, false);
    assert_eq!(m.errors, 0);
    assert_eq!(m.diverged_at_s, None);
    assert!(m.max_err_mm <= 0.1, "{m:?}");
    assert!(m.force_rms_after_n <= 0.1, "{m:?}");
    assert_eq!(m.out_of_contact_s, 0.0);
}

#[test]
fn adaptive_with_30_percent_prior_tracks() {
    let m = run(ControllerKind::Adaptive, false);
    assert_eq!(m.errors, 0);
    assert_eq!(m.diverged_at_s, None);
    assert!(m.max_err_mm <= 0.6, "{m:?}");
    assert!(m.max_err_after_mm <= 0.2, "{m:?}");
    assert!(m.force_rms_after_n <= 0.5, "{m:?}");
}

#[test]
fn fixed_prior_and_hybrid_are_clearly_worse() {
    let fixed = run(ControllerKind::Fixed, false);
    let hybrid = run(ControllerKind::Hybrid, false);
    for m in [&fixed, &hybrid] {
        assert!(m.max_err_mm > 2.0, "{m:?}");
        assert!(m.force_rms_after_n > 1.0, "{m:?}");
    }
}

#[test]
fn adaptive_on_compliant_contact_tracks() {
    let m = run(ControllerKind::Adaptive, true);
    assert_eq!(m.errors, 0);
    assert_eq!(m.diverged_at_s, None);
    assert!(m.max_err_mm <= 0.6, "{m:?}");
    assert!(m.max_err_after_mm <= 0.2, "{m:?}");
    assert!(m.force_rms_after_n <= 0.5, "{m:?}");
}

#[test]
#[ignore = "ablation study (spec §7.5), run by hand"]
fn ablations() {
    for o in [
        "adaptation.error_filter=false",
        "adaptation.w3_row=false",
        "adaptation.gamma_force=0.0",
        "adaptation.gamma=0.15",
    ] {
        run_with(ControllerKind::Adaptive, false, &[o]);
    }
}
