//! Plant benchmark: time of one 100 µs RK4 step (rigid and compliant contact) and the
//! real-time factor of simulating the 6 s experiment at 10 kHz, next to the anchor of the
//! reference Python simulation. `cargo bench --bench plant`.

use std::hint::black_box;
use std::time::Instant;

use hfpc_config::{Config, ContactModel};
use hfpc_dynamics::Arm;
use hfpc_model::JointLock;
use hfpc_sim::{Plant, SensorReading};

const ANCHOR_US: f64 = 71.0;
const GOAL_US: f64 = 5.0;

fn plant(cfg: &Config, contact: ContactModel) -> (Plant, Vec<f64>) {
    let locks: Vec<JointLock> = cfg
        .robot
        .locked_joints
        .iter()
        .map(|(j, v)| JointLock {
            joint: j.clone(),
            value: *v,
        })
        .collect();
    let arm = Arm::from_files(
        &cfg.resolve(&cfg.robot.urdf),
        &locks,
        Some(&cfg.robot.tool_frame),
        None,
    )
    .expect("paper4dof URDF");
    let mut p = hfpc_config::build::plant_with_contact(Box::new(arm), cfg, contact).expect("plant");
    let s = p
        .reset_to_start(&cfg.task, &hfpc_config::build::initial_state_options(cfg))
        .expect("start");
    (p, s.voltages_v.as_slice().to_vec())
}

/// Voltages around the equilibrium (so the arm moves along the plane).
fn command(u0: &[f64], k: usize, out: &mut [f64; 3]) {
    let wt = std::f64::consts::TAU * k as f64 * 1e-4;
    out[0] = u0[0] + 2.0 * wt.sin();
    out[1] = u0[1] + 6.0 * (1.3 * wt).sin();
    out[2] = u0[2] + 3.0 * (0.7 * wt).cos() - 3.0;
}

/// Median over `repeats` of the mean time per step of `steps` steps (µs).
fn time_step(cfg: &Config, contact: ContactModel, steps: usize, repeats: usize) -> f64 {
    let mut samples = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let (mut p, u0) = plant(cfg, contact);
        let mut u = [0.0; 3];
        for k in 0..1000 {
            command(&u0, k, &mut u);
            p.step(&u).expect("step");
        }
        let start = Instant::now();
        for k in 0..steps {
            command(&u0, k, &mut u);
            p.step(black_box(&u)).expect("step");
        }
        samples.push(start.elapsed().as_secs_f64() / steps as f64 * 1e6);
        black_box(p.q());
    }
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

fn main() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/paper.toml");
    let cfg = Config::load(path.as_ref(), &[]).expect("config/paper.toml");
    println!(
        "plant benchmark (paper4dof URDF model, RK4, step {} s)",
        cfg.plant.step_s
    );
    println!("anchor: reference Python simulation: {ANCHOR_US} µs per step; goal ≤ {GOAL_US} µs");
    for contact in [ContactModel::Rigid, ContactModel::Compliant] {
        let us = time_step(&cfg, contact, 20_000, 7);
        println!(
            "one 100 µs step, {contact:?}: {us:.3} µs  ({:.1}x faster than the anchor; {:.2} of the goal)",
            ANCHOR_US / us,
            us / GOAL_US
        );
    }

    // The whole experiment: 6 s at 10 kHz, with a sensor read every step.
    let (mut p, u0) = plant(&cfg, ContactModel::Rigid);
    let steps = (6.0 / cfg.plant.step_s).round() as usize;
    let mut reading = SensorReading::zeros(p.dof());
    let mut u = [0.0; 3];
    let start = Instant::now();
    for k in 0..steps {
        command(&u0, k, &mut u);
        p.step(&u).expect("step");
        p.read_sensors(&mut reading);
    }
    let wall = start.elapsed().as_secs_f64();
    black_box(&reading);
    let us = wall / steps as f64 * 1e6;
    println!(
        "6 s at 10 kHz (rigid, sensors every step): {wall:.4} s wall = real-time factor {:.0}x  ({us:.3} µs/step; anchor {ANCHOR_US} µs/step → RTF {:.2}x; ratio {:.1}x)",
        6.0 / wall,
        100.0 / ANCHOR_US,
        ANCHOR_US / us
    );
}
