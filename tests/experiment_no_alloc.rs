//! The experiment's per-period loop (plant, controller and estimator node cores + telemetry)
//! does not allocate (counting allocator), for every controller kind.

use hfpc::config::Config;
use hfpc::experiment::runner::Experiment;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;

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

#[test]
fn experiment_period_loop_does_not_allocate() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper.toml");
    for kind in ["adaptive", "known", "fixed", "hybrid"] {
        for contact in ["rigid", "compliant"] {
            let o = vec![
                format!("controller.kind={kind}"),
                format!("contact.model={contact}"),
                "experiment.duration_s=0.8".to_string(),
            ];
            let cfg = Config::load(&path, &o).unwrap();
            let mut exp = Experiment::from_config(&cfg).unwrap();
            // Through the hold and into the first edge (motion, adaptation active).
            for _ in 0..450 {
                assert!(exp.step_period());
            }
            let n = count_allocations(|| {
                for _ in 0..200 {
                    assert!(exp.step_period());
                }
            });
            assert_eq!(n, 0, "{kind}/{contact}: {n} allocations in 200 periods");
            assert_eq!(exp.telemetry().len(), 650);
        }
    }
}
