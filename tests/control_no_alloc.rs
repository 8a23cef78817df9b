//! The control steps and the estimator update allocate nothing: an allocation in a real-time
//! period can take the allocator's lock or fault in a page, both unbounded in time. A counting global allocator wraps the system one in this test binary.

use hfpc_config::Config;
use hfpc_control::{baseline_params, Estimator, Measurement};
use hfpc_dynamics::{Arm, ArmDynamics};
use hfpc_task::Reference;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The counter is process-wide: the tests of this binary take turns so that one's setup is
/// not counted in the other's hot path.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn arm() -> Box<dyn ArmDynamics + Send> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    Box::new(
        Arm::from_files(
            &root.join("config/robots/paper4dof.urdf"),
            &["joint4=0".parse().unwrap()],
            Some("tool_tip"),
            None,
        )
        .unwrap(),
    )
}

#[test]
fn steps_do_not_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut cfg = Config::load(&root.join("config/paper.toml"), &[]).unwrap();
    let mut ctl = hfpc_config::build::adaptive_controller(&cfg, arm()).unwrap();
    // The generic model's numeric base parameters: a neutral prior scale of matching length.
    cfg.adaptation.prior_scale = vec![0.8; ctl.num_params()];
    let mut hybrid = hfpc_config::build::hybrid_controller(&cfg, arm()).unwrap();
    let prior = baseline_params(cfg.controller.kind, ctl.true_params(), &cfg.adaptation).unwrap();
    let mut est = Estimator::new(&prior, &cfg.controller, &cfg.adaptation).unwrap();
    let reference = Reference::from_config(&cfg.task).unwrap();
    let m = Measurement::new(
        &[0.342782, -2.677945, 0.618335],
        &[0.05, -0.4, 0.3],
        &[1.8, 0.1, -0.9],
        9.5,
    )
    .unwrap();
    let r = reference.sample(0.7);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..10 {
        let out = ctl.step(&m, &r, est.params()).unwrap();
        est.try_update(&out.signals).unwrap();
        hybrid.step(&m, &r).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "allocations in the control hot path");
}

/// The same with the online contact-normal estimate on (its 3×3 eigenproblem is on the
/// stack) and the excitation motion in the reference: still no allocation, and the estimate
/// really ran (the measured tool speed is above its gate).
#[test]
fn steps_with_the_normal_estimate_do_not_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = Config::load(
        &root.join("config/paper.toml"),
        &[
            "normal_estimate.enabled=true".into(),
            "task.excitation.amplitude_m=0.002".into(),
        ],
    )
    .unwrap();
    let mut ctl = hfpc_config::build::adaptive_controller(&cfg, arm()).unwrap();
    let mut cfg_h = cfg.clone();
    cfg_h.adaptation.prior_scale = vec![0.8; ctl.num_params()];
    let mut hybrid = hfpc_config::build::hybrid_controller(&cfg_h, arm()).unwrap();
    let prior = baseline_params(cfg.controller.kind, ctl.true_params(), &cfg_h.adaptation).unwrap();
    let reference = Reference::from_config(&cfg.task).unwrap();
    let m = Measurement::new(
        &[0.342782, -2.677945, 0.618335],
        &[0.05, -0.4, 0.3],
        &[1.8, 0.1, -0.9],
        9.5,
    )
    .unwrap();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 0..10 {
        let r = reference.sample(0.7 + 1e-3 * k as f64);
        ctl.step(&m, &r, &prior).unwrap();
        hybrid.step(&m, &r).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "allocations in the control hot path");
    assert_eq!(ctl.normal_estimate().map(|e| e.updates()), Some(10));
}
