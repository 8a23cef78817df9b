//! The experiment's per-period loop (plant, controller and estimator node cores + telemetry)
//! does not allocate (counting allocator), for every controller kind.

use hfpc_config::Config;
use hfpc_experiment::Experiment;
use std::path::Path;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::count_allocations;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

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
