//! The plant's per-step functions and the reference do not allocate (counting allocator).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use hfpc::config::{Config, ContactModel};
use hfpc::dynamics::Arm;
use hfpc::model::JointLock;
use hfpc::plant::{InitialStateOptions, Plant, SensorReading};
use hfpc::task::Reference;

struct Counting;

thread_local! {
    static ACTIVE: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    let _ = ACTIVE.try_with(|a| {
        if a.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
    });
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count_allocations(f: impl FnOnce()) -> usize {
    COUNT.with(|c| c.set(0));
    ACTIVE.with(|a| a.set(true));
    f();
    ACTIVE.with(|a| a.set(false));
    COUNT.with(|c| c.get())
}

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
    let mut p = Plant::from_config_with_contact(Box::new(arm), cfg, contact).unwrap();
    let s = p
        .reset_to_start(&cfg.task, &InitialStateOptions::from_config(cfg))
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
