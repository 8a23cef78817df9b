//! Steps the paper plant of `benches/plant.rs` (config/paper.toml, joint4 locked, DC motors)
//! with the bench's voltage command and nothing else: a small binary for instruction counts of
//! `Plant::step`, e.g.
//!
//! ```sh
//! cargo build --release -p hfpc-config --example plant_steps
//! valgrind --tool=callgrind --toggle-collect='*Plant::step*' \
//!     target/release/examples/plant_steps rigid 20000
//! ```
//!
//! Arguments: the contact model (`rigid`, `compliant` or `none`; default `rigid`) and the
//! number of steps (default 20 000). Prints the final state. `aba N` instead makes N calls of
//! hfpc's ABA at the bench's 16 states of the rigid run (after the 8 000 steps that reach
//! them): the bench's unit, in instructions.

use std::hint::black_box;
use std::path::Path;

use hfpc_config::{Config, ContactModel};
use hfpc_dynamics::{aba, Arm, Data};
use hfpc_model::{load_urdf, JointLock};
use nalgebra::DVector;

fn main() {
    let mut args = std::env::args().skip(1);
    let mode = args.next();
    let aba_calls = (mode.as_deref() == Some("aba")).then_some(());
    let contact = match mode.as_deref() {
        None | Some("rigid") | Some("aba") => ContactModel::Rigid,
        Some("compliant") => ContactModel::Compliant,
        Some("none") => ContactModel::None,
        Some(other) => panic!("contact model `{other}`: rigid, compliant or none"),
    };
    let count: usize = args.next().map_or(20_000, |s| s.parse().expect("steps"));
    let steps = if aba_calls.is_some() { 8000 } else { count };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/paper.toml");
    let cfg = Config::load(&path, &[]).expect("config/paper.toml");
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
    let mut p =
        hfpc_config::build::plant_with_contact(Box::new(arm), &cfg, contact).expect("plant");
    let s = p
        .reset_to_start(&cfg.task, &hfpc_config::build::initial_state_options(&cfg))
        .expect("start");
    let u0 = s.voltages_v.as_slice().to_vec();
    // The bench's command: voltages around the equilibrium, so the arm moves along the plane.
    let mut u = [0.0; 3];
    let mut states = Vec::new();
    for k in 0..steps {
        let wt = std::f64::consts::TAU * k as f64 * 1e-4;
        u[0] = u0[0] + 2.0 * wt.sin();
        u[1] = u0[1] + 6.0 * (1.3 * wt).sin();
        u[2] = u0[2] + 3.0 * (0.7 * wt).cos() - 3.0;
        p.step(&u).expect("step");
        if k % 500 == 499 {
            let tau: Vec<f64> = p
                .motors()
                .iter()
                .zip(p.current_a())
                .map(|(m, &i)| m.joint_torque(i))
                .collect();
            states.push([
                DVector::from_column_slice(p.q()),
                DVector::from_column_slice(p.qd()),
                DVector::from_vec(tau),
            ]);
        }
    }
    if aba_calls.is_some() {
        let model = load_urdf(cfg.resolve(&cfg.robot.urdf), &locks).expect("model");
        let mut data = Data::new(&model);
        let mut sum = 0.0;
        for k in 0..count {
            let [q, qd, tau] = &states[k % states.len()];
            sum += black_box(aba(&model, &mut data, black_box(q), qd, tau))[0];
        }
        println!("{count} ABA calls: sum of q̈_0 {sum:?}");
        return;
    }
    println!(
        "{contact:?} after {steps} steps: q {:?} qd {:?} i {:?} contact {:?}",
        p.q(),
        p.qd(),
        p.current_a(),
        p.contact_state()
    );
}
