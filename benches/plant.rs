//! Plant benchmark: one 100 µs RK4 step of the paper plant (paper4dof with joint4 locked, DC
//! motors, contact), next to anchors measured in the same run: `cargo bench --bench plant`.
//!
//! Anchors:
//! - MuJoCo (pip `mujoco`, 3.3.7 in CI) stepping the same chain with RK4 at the same 100 µs:
//!   the MuJoCo driver's model (drivers/mujoco/mujoco_plant.py: the same URDF, joint4 removed,
//!   rotor inertia as armature, current-controlled motors; "rigid" holds the tool on the plane
//!   with a connect equality), stepped in C by `mujoco.rollout` (benches/anchors/mujoco/);
//! - hfpc's own ABA call on the same model at states of the plant's trajectory: an RK4 step
//!   evaluates the dynamics four times, so its floor is about 4 ABA calls (hfpc's plant solves
//!   CRBA + RNEA + Cholesky per stage instead, plus motors and contact).
//!
//! Protocol: every batch is 20 000 steps (or calls) from the same start state on both sides;
//! 5 rounds × 4 slots, each slot runs every variant once in an order rotated by the slot, and
//! the ratios are taken within a slot (adjacent in time), then the median over the 20 slots.
//! Each round builds new plants and a new ABA workspace (after a block whose size depends on
//! the round) and starts a new MuJoCo process: a call's time depends on where its data fall
//! against pages and cache sets, which one allocation or one process fixes for a whole run, so
//! the medians are over several layouts (docs/performance.md "Rounds on new layouts").
//! If MuJoCo is missing, the bench prints hfpc's figures, says why and exits with status 1.

mod anchors;

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use anchors::{machine_state, mujoco_anchor, LineServer};
use hfpc_config::{Config, ContactModel};
use hfpc_dynamics::{aba, Arm, Data};
use hfpc_model::{load_urdf, JointLock, Model};
use hfpc_sim::{Plant, SensorReading};
use nalgebra::DVector;

const STEPS: usize = 20_000;
const ROUNDS: usize = 5;
const SLOTS: usize = 4;
/// Step of the block allocated before each round's plants and ABA workspace: 1 kB plus a cache
/// line, so that the rounds' data start at different offsets within a page.
const SHIFT_BYTES: usize = 1024 + 64;
/// Goal of the plant step, in ABA calls (RK4's floor is 4).
const GOAL_ABA_CALLS: f64 = 5.0;

fn locks(cfg: &Config) -> Vec<JointLock> {
    cfg.robot
        .locked_joints
        .iter()
        .map(|(j, v)| JointLock {
            joint: j.clone(),
            value: *v,
        })
        .collect()
}

fn plant(cfg: &Config, contact: ContactModel) -> (Plant, Vec<f64>) {
    let arm = Arm::from_files(
        &cfg.resolve(&cfg.robot.urdf),
        &locks(cfg),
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

/// One batch of `STEPS` steps from the start state (reset outside the timing), µs per step.
fn hfpc_batch(p: &mut Plant, cfg: &Config, u0: &[f64]) -> f64 {
    p.reset_to_start(&cfg.task, &hfpc_config::build::initial_state_options(cfg))
        .expect("start");
    let mut u = [0.0; 3];
    let start = Instant::now();
    for k in 0..STEPS {
        command(u0, k, &mut u);
        p.step(black_box(&u)).expect("step");
    }
    let us = start.elapsed().as_secs_f64() / STEPS as f64 * 1e6;
    black_box(p.q());
    us
}

/// ABA on the plant's model at `states` (q, q̇, τ), call k on state k mod K, µs per call.
fn aba_batch(model: &Model, data: &mut Data, states: &[[DVector<f64>; 3]]) -> f64 {
    let start = Instant::now();
    for k in 0..STEPS {
        let [q, qd, tau] = &states[k % states.len()];
        black_box(aba(model, data, black_box(q), qd, tau));
    }
    start.elapsed().as_secs_f64() / STEPS as f64 * 1e6
}

/// 16 states along the rigid-contact run (q, q̇, and the joint torques of a motor current).
fn trajectory_states(cfg: &Config) -> Vec<[DVector<f64>; 3]> {
    let (mut p, u0) = plant(cfg, ContactModel::Rigid);
    let mut u = [0.0; 3];
    let mut out = Vec::new();
    for k in 0..16 * 500 {
        command(&u0, k, &mut u);
        p.step(&u).expect("step");
        if k % 500 == 499 {
            let tau: Vec<f64> = p
                .motors()
                .iter()
                .zip(p.current_a())
                .map(|(m, &i)| m.joint_torque(i))
                .collect();
            out.push([
                DVector::from_column_slice(p.q()),
                DVector::from_column_slice(p.qd()),
                DVector::from_vec(tau),
            ]);
        }
    }
    out
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// What one slot measures.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Item {
    HfpcRigid,
    HfpcCompliant,
    HfpcFree,
    Aba,
    MjRigid,
    MjFree,
    MjEuler,
}

const ITEMS: [Item; 7] = [
    Item::HfpcRigid,
    Item::MjRigid,
    Item::Aba,
    Item::HfpcFree,
    Item::MjFree,
    Item::HfpcCompliant,
    Item::MjEuler,
];

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper.toml");
    let cfg = Config::load(&path, &[]).expect("config/paper.toml");
    println!(
        "plant benchmark: paper4dof, joint4 locked, RK4, step {} s; {STEPS} steps per batch",
        cfg.plant.step_s
    );
    println!("machine at start: {}", machine_state());
    let mut mj: Option<LineServer> = match mujoco_anchor::start(&path) {
        Ok(s) => {
            let version = s
                .greeting
                .split_whitespace()
                .nth(1)
                .unwrap_or("?")
                .to_string();
            println!(
                "anchor: MuJoCo {version} (mujoco.rollout, C stepping loop){}",
                if version == mujoco_anchor::EXPECTED_VERSION {
                    String::new()
                } else {
                    format!(" — not the {} of CI", mujoco_anchor::EXPECTED_VERSION)
                }
            );
            Some(s)
        }
        Err(why) => {
            println!("MuJoCo anchor unavailable: {why}");
            None
        }
    };
    let mut failed: Option<String> = mj.is_none().then(|| "MuJoCo unavailable".to_string());

    let model = load_urdf(cfg.resolve(&cfg.robot.urdf), &locks(&cfg)).expect("model");
    let states = trajectory_states(&cfg);
    let mut samples: Vec<Vec<Option<f64>>> = Vec::new();
    for round in 0..ROUNDS {
        // A new layout on both sides (module doc).
        let shift = black_box(vec![0u8; 1 + SHIFT_BYTES * round]);
        if round > 0 && mj.is_some() {
            drop(mj.take());
            mj = match mujoco_anchor::start(&path) {
                Ok(s) => Some(s),
                Err(why) => {
                    failed = Some(format!("MuJoCo did not restart: {why}"));
                    None
                }
            };
        }
        let (mut rigid, u0) = plant(&cfg, ContactModel::Rigid);
        let (mut compliant, u0c) = plant(&cfg, ContactModel::Compliant);
        let (mut free, u0f) = plant(&cfg, ContactModel::None);
        let mut data = Data::new(&model);
        let mut run = |item: Item, mj: &mut Option<LineServer>| -> Option<f64> {
            match item {
                Item::HfpcRigid => Some(hfpc_batch(&mut rigid, &cfg, &u0)),
                Item::HfpcCompliant => Some(hfpc_batch(&mut compliant, &cfg, &u0c)),
                Item::HfpcFree => Some(hfpc_batch(&mut free, &cfg, &u0f)),
                Item::Aba => Some(aba_batch(&model, &mut data, &states)),
                Item::MjRigid => mj_batch(mj, "rk4_rigid"),
                Item::MjFree => mj_batch(mj, "rk4_free"),
                Item::MjEuler => mj_batch(mj, "euler_free"),
            }
        };
        // Warm-up: one batch of each.
        for item in ITEMS {
            run(item, &mut mj);
        }
        for slot in 0..SLOTS {
            let mut row = vec![None; ITEMS.len()];
            for j in 0..ITEMS.len() {
                let idx = (j + slot + round) % ITEMS.len();
                row[idx] = run(ITEMS[idx], &mut mj);
            }
            samples.push(row);
        }
        drop(shift);
    }
    let col = |item: Item| ITEMS.iter().position(|&i| i == item).unwrap();
    let med = |item: Item| -> Option<f64> {
        let mut v: Vec<f64> = samples.iter().filter_map(|r| r[col(item)]).collect();
        (v.len() == samples.len()).then(|| median(&mut v))
    };
    let ratio = |a: Item, b: Item| -> Option<f64> {
        let mut v: Vec<f64> = samples
            .iter()
            .filter_map(|r| Some(r[col(a)]? / r[col(b)]?))
            .collect();
        (v.len() == samples.len()).then(|| median(&mut v))
    };
    let f = |x: Option<f64>, prec: usize| x.map_or("—".to_string(), |x| format!("{x:.prec$}"));
    if mj.is_some() && med(Item::MjRigid).is_none() {
        failed = Some("MuJoCo probe stopped answering".into());
    }

    let aba_us = med(Item::Aba).expect("ABA");
    println!(
        "\nµs per step (per call for ABA), median of {} batches; ratios within each slot, median",
        samples.len()
    );
    println!(
        "{:<40} {:>9} {:>10} {:>14} {:>12}",
        "variant", "hfpc", "MuJoCo", "hfpc ÷ MuJoCo", "step ÷ ABA"
    );
    println!(
        "{:<40} {:>9} {:>10} {:>14} {:>12}",
        "RK4, rigid contact, motors",
        f(med(Item::HfpcRigid), 3),
        f(med(Item::MjRigid), 3),
        f(ratio(Item::HfpcRigid, Item::MjRigid), 2),
        f(ratio(Item::HfpcRigid, Item::Aba), 2)
    );
    println!(
        "{:<40} {:>9} {:>10} {:>14} {:>12}",
        "RK4, no contact, motors",
        f(med(Item::HfpcFree), 3),
        f(med(Item::MjFree), 3),
        f(ratio(Item::HfpcFree, Item::MjFree), 2),
        f(ratio(Item::HfpcFree, Item::Aba), 2)
    );
    println!(
        "{:<40} {:>9} {:>10} {:>14} {:>12}",
        "RK4, compliant contact, motors",
        f(med(Item::HfpcCompliant), 3),
        "—",
        "—",
        f(ratio(Item::HfpcCompliant, Item::Aba), 2)
    );
    println!(
        "{:<40} {:>9} {:>10} {:>14} {:>12}",
        "MuJoCo semi-implicit Euler, no contact",
        "—",
        f(med(Item::MjEuler), 3),
        "—",
        f(ratio(Item::MjEuler, Item::Aba), 2)
    );
    println!(
        "{:<40} {:>9.3} {:>10} {:>14} {:>12}",
        "hfpc ABA (one call)", aba_us, "—", "—", "1.00"
    );
    println!(
        "MuJoCo RK4 step ÷ hfpc ABA: rigid {}, no contact {}; goal for hfpc's step ≤ {GOAL_ABA_CALLS} ABA calls (RK4's floor: 4)",
        f(ratio(Item::MjRigid, Item::Aba), 2),
        f(ratio(Item::MjFree, Item::Aba), 2)
    );
    println!(
        "MuJoCo's motors take the current as control (the armature ODE is not in its RK4); hfpc integrates q, q̇ and the currents together."
    );

    // The whole experiment: 6 s at 10 kHz, with a sensor read every step (no anchor: the
    // real-time factor of this machine's run).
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
    println!(
        "6 s at 10 kHz (rigid, sensors every step): {wall:.4} s wall = real-time factor {:.0}x ({:.3} µs/step)",
        6.0 / wall,
        wall / steps as f64 * 1e6
    );
    println!("machine at end: {}", machine_state());
    drop(mj);
    if let Some(why) = failed {
        println!("no MuJoCo ratio: {why}");
        std::process::exit(1);
    }
}

/// One MuJoCo batch of `STEPS` steps; `None` (and the reason on stderr) if the probe failed.
fn mj_batch(mj: &mut Option<LineServer>, variant: &str) -> Option<f64> {
    match mj.as_mut()?.batch(variant, STEPS) {
        Ok(us) => Some(us),
        Err(e) => {
            eprintln!("MuJoCo probe: {e}");
            None
        }
    }
}
