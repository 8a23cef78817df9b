//! The controller service's whole per-sample cycle allocates nothing, not only the law: message
//! validation, the control core (law, telemetry row, tool point for the tracking limit), the
//! telemetry stream's queue, the deadline and host-stall monitors and the diagnostics fill. An
//! allocation in a real-time period can take the allocator's lock or fault in a page, both
//! unbounded in time. A counting global allocator counts this thread's allocations; the samples
//! come from the real simulated plant driver closed in a loop with the controller.

use hfpc_bus::*;
use hfpc_driver::{CycleTime, Driver};
use hfpc_rt::DeadlineMonitor;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::count_allocations;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

#[test]
fn the_controller_service_cycle_does_not_allocate() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/paper.toml");
    let mut cfg = hfpc_config::Config::load(path.as_ref(), &[]).unwrap();
    cfg.resolve_mode(true);
    let limits = cfg.bus_limits();
    let mut core = hfpc_services::wiring::controller_core(&cfg).unwrap();
    let mut plant = hfpc_services::wiring::driver_from_config(&cfg).unwrap();
    plant.configure().unwrap();
    plant.activate().unwrap();
    let dir = std::env::temp_dir().join(format!("hfpc-svc-noalloc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("telemetry.csv");
    // Real time: a full queue drops rows rather than waiting.
    core.start_telemetry(&csv, false).unwrap();

    let n = core.n_joints();
    let p = core.n_params();
    let mut pi_hat = [0.0; MAX_BASE_PARAMS];
    core.initial_estimate(&mut pi_hat[..p]);
    let period_ns = 1_000_000_u64;
    let mut mon = DeadlineMonitor::with_ride_through(period_ns, 150_000_000);
    let mut diag = NodeDiagnostics::new(Role::Controller as u32);
    let (mut js, mut fs) = (JointState::zeroed(), ForceSensor::zeroed());
    let (mut cmd, mut sig) = (MotorCommand::zeroed(), AdaptationSignals::zeroed());
    let mut u = [0.0; MAX_JOINTS];
    plant.holding_voltages(&mut u);
    let steps = plant.steps_per_period() as u64;
    let mut k = 0_u64;
    let mut period = |core: &mut Box<dyn hfpc_services::cores::ControllerCore>,
                      mon: &mut DeadlineMonitor,
                      diag: &mut NodeDiagnostics| {
        let t_s = k as f64 * 1e-3;
        let time = CycleTime {
            time_s: t_s,
            period_s: 1e-3,
        };
        plant.read(time, &mut js, &mut fs).unwrap();
        let h = Header {
            seq: k + 1,
            stamp_ns: k * period_ns,
            sim_time_s: t_s,
            sent_ns: k * period_ns + 50_000,
        };
        js.header = h;
        fs.header = h;
        // The service cycle.
        let lateness = mon.stalls.observe(h.sent_ns - h.stamp_ns);
        mon.wakeup(10_000);
        js.validate(&limits).unwrap();
        fs.validate(&limits).unwrap();
        let has_signals = core
            .cycle(&js, &fs, &pi_hat[..p], &mut cmd, &mut sig)
            .unwrap();
        let tracking_ok = core.tracking_error_m() < cfg.safety.max_tracking_error_m;
        cmd.header = h;
        cmd.answers_seq = h.seq;
        cmd.validate(&limits).unwrap();
        if has_signals && !lateness.excused() {
            sig.header = h;
            sig.answers_seq = h.seq;
            sig.validate(&limits).unwrap();
        }
        // After the outputs: the statistics and the telemetry row.
        mon.sample_to_command(120_000);
        mon.met();
        mon.exec(30_000);
        core.record_cycle(&pi_hat[..p]);
        mon.fill(diag);
        assert!(tracking_ok);
        // The plant closes the loop (not part of the counted cycle's claim, but it allocates
        // nothing either: tests/plant_no_alloc.rs).
        u[..n].copy_from_slice(&cmd.voltage_v[..n]);
        for j in 0..steps {
            let sub = CycleTime {
                time_s: t_s + j as f64 * 1e-3 / steps as f64,
                period_s: 1e-3 / steps as f64,
            };
            plant.write(sub, &u).unwrap();
        }
        k += 1;
    };
    // Warm-up (first-use paths, lazily sized buffers), then counted.
    for _ in 0..50 {
        period(&mut core, &mut mon, &mut diag);
    }
    let allocations = count_allocations(|| {
        for _ in 0..2000 {
            period(&mut core, &mut mon, &mut diag);
        }
    });
    assert_eq!(
        allocations, 0,
        "the controller service cycle allocated {allocations} times in 2000 periods"
    );
    let (rows, dropped) = core.finish_telemetry().unwrap().unwrap();
    assert_eq!(rows + dropped, 2050, "every cycle made one row");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(
        text.lines().count() as u64,
        rows + 1,
        "header + the rows written"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
