//! The controller service's per-sample cycle allocates nothing, not only the law: the iceoryx2
//! receives of the sample, the force and the estimate, message validation, the control core
//! (law, tool point for the tracking limit), the loaned command and signals filled in shared
//! memory, sent and notified; after the outputs the statistics, the telemetry row and the
//! stream's queue, the safety poll and the diagnostics fill; and the loans of the next cycle's
//! samples, whose process-local handles come from the bus's pooled service type
//! (`hfpc_bus::PooledIpc`) instead of the heap. The plant's and the estimator's sends that feed
//! the cycle allocate nothing either. An allocation in a real-time period can take the
//! allocator's lock or fault in a page, both unbounded in time. A counting global allocator
//! counts this thread's allocations; the samples come from the real simulated plant driver
//! closed in a loop with the controller, through real iceoryx2 services in this process.

mod common;

use hfpc_bus::safety::SafetyEvents;
use hfpc_bus::*;
use hfpc_driver::{CycleTime, Driver};
use hfpc_rt::DeadlineMonitor;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::count_allocations;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

/// Allocations of one period, by part of the cycle.
#[derive(Debug, Default)]
struct Counted {
    /// From the inputs' receives to the outputs' notifications.
    to_outputs: usize,
    /// Statistics, telemetry row, safety poll, diagnostics after the outputs.
    bookkeeping: usize,
    /// Samples loaned for the next cycle, and the allocations those loans made.
    loans: usize,
    loaned: usize,
    /// The plant's and the estimator's sends of the period's inputs.
    peers: usize,
}

#[test]
fn the_controller_service_cycle_allocates_nothing() {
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

    // Both ends of every service the controller's cycle touches.
    let prefix = common::unique_prefix("sna");
    let node = create_node("hfpc-test-noalloc", Some(prefix.as_str())).unwrap();
    let names = ServiceNames::new(common::ROOT);
    let js_service = open_latest::<JointState>(&node, &names.joint_state()).unwrap();
    let fs_service = open_latest::<ForceSensor>(&node, &names.force_sensor()).unwrap();
    let est_service = open_latest::<ParameterEstimate>(&node, &names.parameter_estimate()).unwrap();
    let cmd_service = open_latest::<MotorCommand>(&node, &names.motor_command()).unwrap();
    let sig_service =
        open_queue::<AdaptationSignals>(&node, &names.adaptation_signals(), SIGNALS_QUEUE_DEPTH)
            .unwrap();
    let cmd_event = open_event(&node, &names.motor_command()).unwrap();
    let sig_event = open_event(&node, &names.adaptation_signals()).unwrap();
    let (js_pub, fs_pub) = (
        create_publisher(&js_service, Role::Plant).unwrap(),
        create_publisher(&fs_service, Role::Plant).unwrap(),
    );
    let est_pub = create_publisher(&est_service, Role::Estimator).unwrap();
    let (js_sub, fs_sub, est_sub) = (
        create_subscriber(&js_service).unwrap(),
        create_subscriber(&fs_service).unwrap(),
        create_subscriber(&est_service).unwrap(),
    );
    let mut cmd_pub = AheadPublisher::new(
        create_publisher(&cmd_service, Role::Controller).unwrap(),
        MotorCommand::zeroed(),
    )
    .unwrap();
    let mut sig_pub = AheadPublisher::new(
        create_publisher(&sig_service, Role::Controller).unwrap(),
        AdaptationSignals::zeroed(),
    )
    .unwrap();
    let cmd_sub = create_subscriber(&cmd_service).unwrap();
    let sig_sub = create_subscriber_with_buffer(&sig_service, SIGNALS_QUEUE_DEPTH).unwrap();
    let (cmd_notifier, sig_notifier) = (
        create_notifier(&cmd_event).unwrap(),
        create_notifier(&sig_event).unwrap(),
    );
    let safety = SafetyEvents::open(&node, &names).unwrap();
    let (mut latest_js, mut latest_fs, mut latest_est, mut latest_cmd) = (None, None, None, None);
    let mut est = ParameterEstimate::zeroed();

    let n = core.n_joints();
    let p = core.n_params();
    let mut pi_hat = [0.0; MAX_BASE_PARAMS];
    core.initial_estimate(&mut pi_hat[..p]);
    let period_ns = 1_000_000_u64;
    let mut mon = DeadlineMonitor::with_ride_through(period_ns, 150_000_000);
    let mut diag = NodeDiagnostics::new(Role::Controller as u32);
    let (mut js, mut fs) = (JointState::zeroed(), ForceSensor::zeroed());
    let mut cmd = MotorCommand::zeroed();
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
        // The plant's and the estimator's sends, each a loan, a copy and a send.
        let peers = count_allocations(|| {
            publish(&fs_pub, fs).unwrap();
            publish(&js_pub, js).unwrap();
            est.header = h;
            est.answers_seq = k;
            est.n_params = p as u32;
            est.flags = ESTIMATE_VALID;
            est.pi_hat[..p].copy_from_slice(&pi_hat[..p]);
            publish_ref(&est_pub, &est).unwrap();
        });
        // The service cycle, from its inputs in shared memory to its outputs' notifications.
        let mut has_signals = false;
        let mut tracking_ok = false;
        let to_outputs = count_allocations(|| {
            assert_eq!(take_latest(&js_sub, &mut latest_js).unwrap(), 1);
            assert_eq!(take_latest(&fs_sub, &mut latest_fs).unwrap(), 1);
            assert_eq!(take_latest(&est_sub, &mut latest_est).unwrap(), 1);
            let (js, fs) = (latest_js.unwrap(), latest_fs.unwrap());
            let lateness = mon.stalls.observe(h.sent_ns - h.stamp_ns);
            js.validate(&limits).unwrap();
            fs.validate(&limits).unwrap();
            let e = latest_est.take().unwrap();
            e.validate(&limits).unwrap();
            pi_hat[..p].copy_from_slice(&e.pi_hat[..p]);
            let body = sig_pub.next_mut().unwrap();
            has_signals = core.cycle(&js, &fs, &pi_hat[..p], &mut cmd, body).unwrap();
            tracking_ok = core.tracking_error_m() < cfg.safety.max_tracking_error_m;
            cmd.header = h;
            cmd.answers_seq = h.seq;
            cmd.validate(&limits).unwrap();
            cmd_pub.publish(&cmd).unwrap();
            notify(&cmd_notifier).unwrap();
            if has_signals && !lateness.excused() {
                sig_pub
                    .publish_with(|body| {
                        body.header = h;
                        body.answers_seq = h.seq;
                        body.validate(&limits).unwrap();
                    })
                    .unwrap();
                notify(&sig_notifier).unwrap();
            }
        });
        // After the outputs: the statistics, the telemetry row, the safety poll, the diagnostics.
        let bookkeeping = count_allocations(|| {
            mon.wakeup(10_000);
            mon.sample_to_command(120_000);
            mon.met();
            mon.exec(30_000);
            core.record_cycle(&pi_hat[..p]);
            assert_eq!(safety.poll().unwrap(), None);
            mon.fill(diag);
        });
        // And the loans of the next cycle's messages.
        let loans = usize::from(!cmd_pub.holds()) + usize::from(!sig_pub.holds());
        let loaned = count_allocations(|| {
            cmd_pub.reloan().unwrap();
            sig_pub.reloan().unwrap();
        });
        // The plant's and the estimator's receives.
        assert_eq!(take_latest(&cmd_sub, &mut latest_cmd).unwrap(), 1);
        while take_next(&sig_sub).unwrap().is_some() {}
        assert!(tracking_ok);
        // The plant closes the loop (not part of the counted cycle's claim, but it allocates
        // nothing either: tests/plant_no_alloc.rs).
        let applied = latest_cmd.unwrap();
        assert_eq!(applied.answers_seq, h.seq);
        u[..n].copy_from_slice(&applied.voltage_v[..n]);
        for j in 0..steps {
            let sub = CycleTime {
                time_s: t_s + j as f64 * 1e-3 / steps as f64,
                period_s: 1e-3 / steps as f64,
            };
            plant.write(sub, &u).unwrap();
        }
        k += 1;
        Counted {
            to_outputs,
            bookkeeping,
            loans,
            loaned,
            peers,
        }
    };
    // Warm-up (first-use paths, lazily sized buffers), then counted.
    for _ in 0..50 {
        period(&mut core, &mut mon, &mut diag);
    }
    let mut total = Counted::default();
    for _ in 0..2000 {
        let c = period(&mut core, &mut mon, &mut diag);
        total.to_outputs += c.to_outputs;
        total.bookkeeping += c.bookkeeping;
        total.loans += c.loans;
        total.loaned += c.loaned;
        total.peers += c.peers;
    }
    println!("2000 periods: {total:?}");
    assert_eq!(
        total.to_outputs, 0,
        "from the inputs to the outputs the cycle allocated {} times in 2000 periods",
        total.to_outputs
    );
    assert_eq!(
        total.bookkeeping, 0,
        "the bookkeeping after the outputs allocated {} times in 2000 periods",
        total.bookkeeping
    );
    // iceoryx2 0.10 creates one process-local handle per loaned sample (the sample's shared
    // state, `ChunkMutSharedState::new` → `ArcThreadSafetyPolicy::new`), freed when the sample
    // is sent; with `PooledIpc` it reuses the block of the sample sent before. Every period
    // loans the command ahead, and the signals when it sent them.
    assert!(total.loans >= 2000, "{total:?}");
    assert_eq!(
        total.loaned, 0,
        "{} loans allocated {} times in 2000 periods",
        total.loans, total.loaned
    );
    assert_eq!(
        total.peers, 0,
        "the plant's and the estimator's sends allocated {} times in 2000 periods",
        total.peers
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
    drop(safety);
    drop((js_pub, fs_pub, est_pub, js_sub, fs_sub, est_sub));
    drop((
        cmd_pub,
        sig_pub,
        cmd_sub,
        sig_sub,
        cmd_notifier,
        sig_notifier,
    ));
    drop((
        js_service,
        fs_service,
        est_service,
        cmd_service,
        sig_service,
    ));
    drop((cmd_event, sig_event, node));
    common::remove_prefix_files(&prefix);
}
