//! The plant's per-step functions and the reference do not allocate (counting allocator).

use hfpc_config::{Config, ContactModel};
use hfpc_dynamics::Arm;
use hfpc_model::JointLock;
use hfpc_sim::{Plant, SensorReading};
use hfpc_task::Reference;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::count_allocations;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

fn plant(cfg: &Config, contact: ContactModel) -> (Plant, Vec<f64>) {
    let arm = Arm::from_files(
        &cfg.resolve(&cfg.robot.urdf),
        &[JointLock {
            joint: "joint4".into(),
            value: 0.0,
        }],
        Some("tool_tip"),
        None,
    )
    .unwrap();
    let mut p = hfpc_config::build::plant_with_contact(Box::new(arm), cfg, contact).unwrap();
    let s = p
        .reset_to_start(&cfg.task, &hfpc_config::build::initial_state_options(cfg))
        .unwrap();
    (p, s.voltages_v.as_slice().to_vec())
}

#[test]
fn plant_step_sensors_and_reference_do_not_allocate() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/paper.toml");
    // Noise on, so the generator path is exercised too.
    let o = vec![
        "plant.sensors.position_noise_std=1e-6".to_string(),
        "plant.sensors.force_noise_std_n=0.01".to_string(),
        "plant.sensors.current_quantum_a=1e-3".to_string(),
    ];
    let cfg = Config::load(path.as_ref(), &o).unwrap();
    let reference = Reference::from_config(&cfg.task).unwrap();
    for contact in [
        ContactModel::Rigid,
        ContactModel::Compliant,
        ContactModel::None,
    ] {
        let (mut p, u) = plant(&cfg, contact);
        let mut reading = SensorReading::zeros(p.dof());
        let mut cmd = u.clone();
        let n = count_allocations(|| {
            for k in 0..200 {
                cmd[1] = u[1] + (k as f64 * 0.01).sin();
                p.step(&cmd).unwrap();
                p.read_sensors(&mut reading);
            }
            p.advance(&cmd, 0.00123).unwrap();
            let _ = p.step(&[f64::NAN, 0.0, 0.0]);
            let _ = p.step(&[100.0, 0.0, 0.0]);
            let mut acc = 0.0;
            for k in 0..1000 {
                acc += reference.sample(k as f64 * 0.0062).position_m.x;
            }
            assert!(acc.is_finite());
        });
        assert_eq!(n, 0, "{contact:?}: {n} allocations");
    }
}
