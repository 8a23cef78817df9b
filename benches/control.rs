//! Control-step benchmark: the cost of one period of the law, and its scaling with the number of
//! joints. `cargo bench --bench control`.
//!
//! 1. The adaptive controller step (`AdaptiveController::step`, spec §7) and the estimator
//!    step (`Estimator::try_update`, spec §7.5) on the inputs of a recorded closed-loop run of
//!    the paper experiment (adaptive, rigid contact, 6.2 s = 6201 periods, replayed cyclically):
//!    p50/p99 over 10⁵ individually timed calls, against the goal p99 ≤ 20 µs (2 % of the
//!    1 ms period) and against anchors measured in the same run: one RNEA call, one 100 µs
//!    RK4 plant step of the same robot, and a bare probe of the step's median (as many RNEA
//!    calls) timed alternately with it, whose p99 is the tail the host adds to fixed work of
//!    that length. The step's own spread over the run (per input the fastest of 10 calls)
//!    separates the cost of the inputs from the host's; the step after evicting L1 and L2, or
//!    every cache, is what a cycle of the controller service starts from.
//! 2. Scaling with the number of joints (3 = paper4dof with joint4 locked, 6 = UR5-like
//!    config/robots/arm6dof.urdf, 7 = Panda-like config/robots/arm7dof.urdf): one plant step
//!    (RK4, no contact) and the model calls a control step makes — the Lagrangian terms
//!    D̂, Ĉ, ĝ with the tool's kinematics (p, J_v, J̇_v q̇, J̇_v), the tangent pass (ĥ and the
//!    tool acceleration with their derivatives along the flow) and the base regressor — each
//!    the median of individually timed calls, at alternating
//!    configurations so that no call reuses cached joint placements.

mod common;

use common::{time_each, time_each_interleaved, time_per_call, Percentiles};
use hfpc_config::{Config, ContactModel, ControllerKind};
use hfpc_control::{AdaptationSignals, ControlOutput, Estimator, Measurement, CONTROLLED_JOINTS};
use hfpc_dynamics::{rnea, Arm, ArmDynamics, ToolKinematicsOut};
use hfpc_nodes::nodes::{load_arm, ControllerNode, EstimatorNode, PlantNode};
use hfpc_sim::SensorReading;
use hfpc_task::ReferenceSample;
use nalgebra::{DMatrix, DVector, Vector3};
use std::hint::black_box;
use std::path::Path;

const CALLS: usize = 100_000;
const GOAL_P99_US: f64 = 20.0;
/// The law's own budget: a step within 4 µs at p99 leaves the 1 ms period to the bus, the
/// telemetry and the scheduler's wake-up latency (tens of µs on this host, docs/runtime.md).
const LAW_GOAL_P99_US: f64 = 4.0;

/// One period of the recorded run: what the controller saw.
struct Period {
    measurement: Measurement,
    reference: ReferenceSample,
    params: Vec<f64>,
}

/// The recorded run: the controller's inputs, and apart from them (2.6 kB each, read by the
/// estimator's replay only, so that replaying the law's inputs does not stream them through
/// the caches inside the timed calls) what it sent the estimator.
struct Run {
    periods: Vec<Period>,
    signals: Vec<AdaptationSignals>,
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Run the paper experiment once (node order of hfpc_nodes::nodes) and record it.
fn record(cfg: &Config) -> Run {
    let arm = load_arm(cfg).expect("robot");
    let pi = arm.base_params().to_vec();
    let mut plant = PlantNode::from_config(cfg).expect("plant");
    let mut ctl = ControllerNode::from_config(cfg).expect("controller");
    let mut est = EstimatorNode::from_config(cfg, &pi).expect("estimator");
    let mut rd = SensorReading::zeros(plant.dof());
    let periods = (ctl.reference().duration_s() / cfg.controller.period_s).round() as usize;
    let mut out = Vec::with_capacity(periods + 1);
    let mut sent = Vec::with_capacity(periods + 1);
    for k in 0..=periods {
        plant.sample_into(&mut rd);
        let params = est.estimate().to_vec();
        let step = ctl.step(&rd, &params);
        assert!(step.fault.is_none(), "controller fault at period {k}");
        let voltages = step.voltages_v.to_vec();
        let signals = *step.signals.expect("adaptive law gives signals");
        let reference = step.reference;
        out.push(Period {
            measurement: Measurement::new(
                rd.q.as_slice(),
                rd.qd.as_slice(),
                rd.current_a.as_slice(),
                rd.normal_force_n,
            )
            .expect("measurement"),
            reference,
            params,
        });
        sent.push(signals);
        est.update(&signals);
        plant.apply(&voltages);
        if k < periods {
            plant.advance_period().expect("plant");
        }
    }
    Run {
        periods: out,
        signals: sent,
    }
}

/// A config for a robot of `n` active joints without locks or named base parameters: the
/// paper's motor (one per joint), no contact.
fn robot_config(base: &Config, urdf: &str, locks: &[(&str, f64)], n: usize) -> Config {
    let mut c = base.clone();
    c.robot.urdf = root().join(urdf);
    c.robot.locked_joints = locks.iter().map(|(j, v)| (j.to_string(), *v)).collect();
    c.robot.base_params = None;
    c.robot.tool_frame = "tool_tip".into();
    let m = base.motors[1].clone();
    c.motors = (0..n)
        .map(|j| {
            let mut mj = m.clone();
            mj.joint = format!("joint{j}");
            mj
        })
        .collect();
    c.contact.model = ContactModel::None;
    c
}

/// A non-singular, moving state of an n-joint arm.
fn state(n: usize) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
    (
        DVector::from_fn(n, |j, _| 0.3 + 0.2 * j as f64),
        DVector::from_fn(n, |j, _| 0.1 - 0.05 * j as f64),
        DVector::from_fn(n, |j, _| 1.0 - 0.3 * j as f64),
    )
}

/// Median time of one 100 µs RK4 step of `arm` (µs) under a small varying voltage.
fn plant_step_us(arm: Arm, cfg: &Config) -> f64 {
    let n = arm.dof();
    let mut p = hfpc_config::build::plant_with_contact(Box::new(arm), cfg, ContactModel::None)
        .expect("plant");
    let (q, qd, _) = state(n);
    p.set_state(q.as_slice(), qd.as_slice(), &vec![0.0; n])
        .expect("state");
    let mut u = vec![0.0; n];
    let t = p50_us(|k| {
        for (j, uj) in u.iter_mut().enumerate() {
            *uj = 2.0 * ((k % 1000) as f64 * 1e-3 + j as f64).sin();
        }
        // A long run drifts far from the start; restart every 2000 steps (0.2 s).
        if k.is_multiple_of(2000) {
            p.set_state(q.as_slice(), qd.as_slice(), &vec![0.0; n])
                .expect("state");
        }
        p.step(black_box(&u)).expect("step");
    });
    black_box(p.q());
    t
}

/// Median of 20 000 individually timed calls (µs): robust to preemption on a shared machine
/// (a preempted call is one outlier, not a whole batch).
fn p50_us(f: impl FnMut(usize)) -> f64 {
    let Percentiles { p50, .. } = time_each(20_000, f);
    p50
}

struct DynamicsCost {
    n: usize,
    p: usize,
    lagrangian: f64,
    tangent: f64,
    regressor: f64,
    plant: f64,
}

fn dynamics_cost(name: &str, cfg: &Config) -> DynamicsCost {
    let locks: Vec<hfpc_model::JointLock> = cfg
        .robot
        .locked_joints
        .iter()
        .map(|(j, v)| hfpc_model::JointLock {
            joint: j.clone(),
            value: *v,
        })
        .collect();
    let arm = Arm::from_files(&cfg.robot.urdf, &locks, Some("tool_tip"), None)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let n = arm.dof();
    let p = arm.num_base_params();
    let (q0, qd, qdd) = state(n);
    // Two configurations, alternated per call: every call recomputes the joint placements
    // (the dynamics caches them per q), as in the plant where q changes at every RK4 stage.
    let qs = [q0.clone(), q0.add_scalar(1e-3)];
    let mut a = arm.clone();
    let params = arm.base_params().to_vec();
    let mut d = DMatrix::zeros(n, n);
    let mut c = DMatrix::zeros(n, n);
    let mut g = DVector::zeros(n);
    let mut y = DMatrix::zeros(n, p);
    let mut jv = DMatrix::zeros(3, n);
    let mut jdot = DMatrix::zeros(3, n);
    let mut pt = Vector3::zeros();
    let mut jdq = Vector3::zeros();
    let (w, mut tau, mut dtau) = (DVector::zeros(n), DVector::zeros(n), DVector::zeros(n));
    let (mut acc, mut dacc) = (Vector3::zeros(), Vector3::zeros());
    let flip = std::cell::Cell::new(0usize);
    let next_q = || {
        flip.set(flip.get() ^ 1);
        &qs[flip.get()]
    };
    DynamicsCost {
        n,
        p,
        lagrangian: p50_us(|_| {
            a.base_mass_coriolis_gravity(
                &params,
                black_box(next_q()),
                &qd,
                &mut d,
                &mut c,
                &mut g,
                Some(ToolKinematicsOut {
                    p: &mut pt,
                    jv: &mut jv,
                    jv_dot_qd: &mut jdq,
                    jv_dot: &mut jdot,
                }),
            );
            black_box((&d, &c, &jdot));
        }),
        tangent: p50_us(|_| {
            a.base_torque_tool_acceleration_derivative(
                &params,
                true,
                black_box(next_q()),
                &qd,
                &w,
                &qd,
                &qdd,
                &mut tau,
                &mut dtau,
                &mut acc,
                &mut dacc,
            );
            black_box((&dtau, &dacc));
        }),
        regressor: p50_us(|_| {
            a.base_regressor(black_box(next_q()), &qd, &qdd, &mut y);
            black_box(&y);
        }),
        plant: plant_step_us(arm, cfg),
    }
}

fn main() {
    let cfg = Config::load(&root().join("config/paper.toml"), &[]).expect("config/paper.toml");
    assert_eq!(cfg.controller.kind, ControllerKind::Adaptive);
    let Run {
        periods: run,
        signals: sent,
    } = record(&cfg);
    let arm = load_arm(&cfg).expect("robot");
    let pi = arm.base_params().to_vec();
    let mut controller =
        hfpc_config::build::adaptive_controller(&cfg, Box::new(arm.clone())).expect("controller");
    assert_eq!(controller.num_params(), pi.len());

    // Anchor in the same run: one RNEA call of paper4dof at two alternating configurations
    // (no call reuses cached joint placements, as in the law where q changes every period).
    let (model, mut data) = {
        let a = load_arm(&cfg).expect("robot");
        let m = a.model().clone();
        let d = hfpc_dynamics::Data::new(&m);
        (m, d)
    };
    let q = DVector::from_column_slice(&run[700].measurement.q[..CONTROLLED_JOINTS]);
    let qs = [q.clone(), q.add_scalar(1e-3)];
    let qd = DVector::from_column_slice(&run[700].measurement.qd[..CONTROLLED_JOINTS]);
    let qdd = DVector::from_vec(vec![1.0, 2.0, 3.0]);
    let mut k_rnea = 0usize;
    let mut rnea_alternating = |data: &mut hfpc_dynamics::Data| {
        k_rnea ^= 1;
        black_box(rnea(&model, data, black_box(&qs[k_rnea]), &qd, &qdd));
    };
    let rnea_us = time_per_call(|| rnea_alternating(&mut data));

    // 1. Controller step over the recorded inputs, interleaved call by call with a bare probe
    //    of the same median: `reps` RNEA calls, fixed work without branches on the data. Its
    //    tail is what this host adds to any computation of that length, so the step's p99 is
    //    read against it, not against an absolute figure.
    // Into a buffer kept across calls, as the controller node and service do.
    let mut out = ControlOutput::default();
    let mut step = |k: usize| {
        let r = &run[k % run.len()];
        controller
            .step_into(black_box(&r.measurement), &r.reference, &r.params, &mut out)
            .expect("step");
        black_box(&out);
    };
    // The probe's length is sized from the two medians and corrected (up to twice) if the
    // host's speed moved between sizing and timing.
    let mut reps = ((time_each(5000, &mut step).p50 / rnea_us).round() as usize).max(1);
    let mut attempt = 0;
    let (ctl, probe) = loop {
        attempt += 1;
        let (ctl, probe) = time_each_interleaved(CALLS, &mut step, |_| {
            for _ in 0..reps {
                rnea_alternating(&mut data);
            }
        });
        let fit = ((reps as f64 * ctl.p50 / probe.p50).round() as usize).max(1);
        if fit == reps || (ctl.p50 / probe.p50 - 1.0).abs() < 0.05 || attempt == 3 {
            break (ctl, probe);
        }
        reps = fit;
    };
    // The step's own spread over the run: at each recorded input the fastest of 10 calls, so
    // that what remains is the cost of that input (its branches, its data), not the host's.
    let floor = {
        let mut best = vec![f64::INFINITY; run.len()];
        for _ in 0..10 {
            for (k, b) in best.iter_mut().enumerate() {
                let t = std::time::Instant::now();
                step(k);
                *b = b.min(t.elapsed().as_secs_f64() * 1e6);
            }
        }
        Percentiles::of(best)
    };
    // The step with cold caches, as in the controller service, where the plant, the estimator
    // and the rest of the host run on the same cores during each 1 ms sleep: before each timed
    // call a sweep through `mb` MB evicts the step's code and data — 4 MB (8× this host's
    // per-core L2) from L1 and L2, 64 MB (2× its shared L3) from every cache.
    let mut cold = |mb: usize, calls: usize| {
        let mut sweep = vec![0u64; mb << 17];
        let mut s = Vec::with_capacity(calls);
        for k in 0..calls {
            for (i, w) in sweep.iter_mut().enumerate().step_by(8) {
                *w = w.wrapping_add(i as u64);
            }
            black_box(&sweep);
            let t = std::time::Instant::now();
            step(k);
            s.push(t.elapsed().as_secs_f64() * 1e6);
        }
        Percentiles::of(s)
    };
    let cold_l2 = cold(4, 5000);
    let cold_all = cold(64, 500);
    // Estimator step: replay the recorded signals, restarting at π̂(0) at each wrap (the
    // reset is outside the timed call only in the sense that it is rare: 1 in 6201).
    let mut estimator =
        Estimator::new(&run[0].params, &cfg.controller, &cfg.adaptation).expect("estimator");
    let est = time_each(CALLS, |k| {
        if k.is_multiple_of(run.len()) {
            estimator.reset();
        }
        black_box(estimator.try_update(black_box(&sent[k % sent.len()])).ok());
    });

    let paper_cost = dynamics_cost(
        "paper4dof",
        &robot_config(
            &cfg,
            "config/robots/paper4dof.urdf",
            &[("joint4", 0.0)],
            CONTROLLED_JOINTS,
        ),
    );

    println!(
        "control-step benchmark: paper experiment replayed ({} periods, adaptive, rigid), {CALLS} calls each",
        run.len()
    );
    println!(
        "anchors (same run): RNEA {rnea_us:.3} µs, plant step (RK4 100 µs, free) {:.3} µs",
        paper_cost.plant
    );
    println!(
        "{:<28} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10} {:>12}",
        "step", "p50 µs", "p99 µs", "max µs", "mean µs", "p50/RNEA", "p50/plant", "p99/goal"
    );
    let probe_name = format!("probe: {reps} × RNEA*");
    for (name, s) in [
        ("AdaptiveController::step", ctl),
        (probe_name.as_str(), probe),
        ("Estimator::try_update", est),
    ] {
        println!(
            "{:<28} {:>9.3} {:>9.3} {:>9.1} {:>9.3} {:>10.1} {:>10.2} {:>12}",
            name,
            s.p50,
            s.p99,
            s.max,
            s.mean,
            s.p50 / rnea_us,
            s.p50 / paper_cost.plant,
            format!("{:.3}", s.p99 / GOAL_P99_US)
        );
    }
    println!(
        "* a bare probe of the step's median, timed alternately with the step (same host, same \
         moments): its p99 is the tail this host adds to {:.1} µs of fixed work",
        probe.p50
    );
    println!(
        "step's own spread (per recorded input the fastest of 10 calls, {} inputs): p50 {:.3} µs, \
         p99 {:.3} µs, max {:.3} µs",
        run.len(),
        floor.p50,
        floor.p99,
        floor.max
    );
    for (what, c, calls) in [
        ("L1 and L2 cold (4 MB swept", cold_l2, 5000),
        ("all caches cold (64 MB swept", cold_all, 500),
    ] {
        println!(
            "step with {what} before each of {calls} calls): p50 {:.3} µs, p99 {:.3} µs \
             ({:.1}× the warm median)",
            c.p50,
            c.p99,
            c.p50 / ctl.p50
        );
    }
    println!(
        "step p99 ÷ probe p99 = {:.2} (medians {:.2}): above 1 the step has a tail of its own",
        ctl.p99 / probe.p99,
        ctl.p50 / probe.p50
    );
    println!(
        "goal: controller p99 ≤ {GOAL_P99_US} µs (2 % of the 1 ms period): {} ({:.1} % of the period)",
        if ctl.p99 <= GOAL_P99_US { "met" } else { "NOT met" },
        ctl.p99 / 10.0
    );
    println!(
        "goal: law step p99 ≤ {LAW_GOAL_P99_US} µs: {} (p99 {:.3} µs; the probe of the same median {:.3} µs)",
        if ctl.p99 <= LAW_GOAL_P99_US { "met" } else { "NOT met" },
        ctl.p99,
        probe.p99
    );

    // 2. Scaling with the number of joints.
    let costs = [
        paper_cost,
        dynamics_cost(
            "arm6dof",
            &robot_config(&cfg, "config/robots/arm6dof.urdf", &[], 6),
        ),
        dynamics_cost(
            "arm7dof",
            &robot_config(&cfg, "config/robots/arm7dof.urdf", &[], 7),
        ),
    ];
    println!();
    println!("scaling with the number of joints (median of 20 000 individually timed calls, µs; ratio to the 3-joint row)");
    println!(
        "{:<10} {:>3} {:>3} {:>14} {:>14} {:>14} {:>15} {:>16}",
        "robot", "n", "p", "D̂ Ĉ ĝ + tool", "tangent pass", "regressor", "sum*", "plant step"
    );
    let sum = |c: &DynamicsCost| c.lagrangian + c.tangent + c.regressor;
    let base = &costs[0];
    for (name, c) in ["paper4dof", "arm6dof", "arm7dof"].iter().zip(&costs) {
        let cell = |v: f64, b: f64| format!("{v:.3} ({:.1}x)", v / b);
        println!(
            "{:<10} {:>3} {:>3} {:>14} {:>14} {:>14} {:>15} {:>16}",
            name,
            c.n,
            c.p,
            cell(c.lagrangian, base.lagrangian),
            cell(c.tangent, base.tangent),
            cell(c.regressor, base.regressor),
            cell(sum(c), sum(base)),
            cell(c.plant, base.plant),
        );
    }
    println!(
        "* the three model calls of one control step of the paper's 3-joint law: D̂, Ĉ, ĝ with the \
         tool's kinematics at the measured state, one tangent pass along the flow, one base \
         regressor (crates/hfpc-control/src/compliance_model.rs)"
    );
}
