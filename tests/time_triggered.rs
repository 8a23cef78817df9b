//! The real-time controller is time-triggered: it wakes on its own absolute timer at
//! t_k + `runtime.controller_offset_s` (t_k read off the samples' stamps) and takes the newest
//! sample from shared memory; no event wakeup is on the path sample → command. Real
//! processes: a real `hfpc-controller` against a test plant that publishes samples on an
//! absolute 1 ms grid and never notifies the sample event. Behaviour only: which samples are
//! answered and never before the controller's own wakeup instant; no absolute time is
//! asserted (a loaded host only makes answers later).

mod common;

use common::*;
use hfpc_bus::*;
use hfpc_driver::Driver;
use std::time::Duration;

const BOUND: Duration = Duration::from_secs(30);
const OFFSET_NS: u64 = 500_000;

/// A real controller with these `--set` overrides against a test plant that samples on an
/// absolute 1 ms grid, stamps each sample with its scheduled instant t_k and publishes it
/// `publish_after_ns` later (the time a plant takes from its wakeup to publishing), never
/// notifying. Returns the commands seen (the newest per period) and the controller's last
/// diagnostics.
fn against_test_plant(
    tag: &str,
    overrides: &[&'static str],
    publish_after_ns: u64,
    samples: u64,
) -> (Vec<MotorCommand>, NodeDiagnostics) {
    let prefix = unique_prefix(tag);
    let mut w = Watcher::new(&prefix);
    let cfg = hfpc_config::Config::load(std::path::Path::new(CONFIG), &[]).unwrap();
    let mut sim = hfpc_services::wiring::sim_driver(&cfg).unwrap();
    let (mut js, mut fs) = (JointState::zeroed(), ForceSensor::zeroed());
    let t0 = hfpc_driver::CycleTime {
        time_s: 0.0,
        period_s: cfg.controller.period_s,
    };
    sim.read(t0, &mut js, &mut fs).unwrap();
    // The test plant: samples and force, no event service opened at all.
    let node = create_node("hfpc-test-plant", Some(&prefix)).unwrap();
    let names = ServiceNames::new(ROOT);
    let jss = open_latest::<JointState>(&node, &names.joint_state()).unwrap();
    let fss = open_latest::<ForceSensor>(&node, &names.force_sensor()).unwrap();
    let cs = open_latest::<MotorCommand>(&node, &names.motor_command()).unwrap();
    let js_pub = create_publisher(&jss, Role::Plant).unwrap();
    let fs_pub = create_publisher(&fss, Role::Plant).unwrap();
    let cmd_sub = create_subscriber(&cs).unwrap();
    let mut sets: Vec<&str> = NOT_ABOUT_SAFETY.to_vec();
    sets.extend(overrides);
    let mut g = Guard(vec![spawn(
        Role::Controller,
        &prefix,
        "realtime",
        60.0,
        &sets,
    )]);
    w.wait_for(Role::Controller, BOUND, |d| {
        d.service_state() == ServiceState::Ready
    });
    let period_ns = 1_000_000;
    let mut timer = hfpc_rt::PeriodicTimer::starting_in(5_000_000, period_ns);
    let mut answers: Vec<MotorCommand> = Vec::new();
    let mut latest = None;
    for seq in 1..=samples {
        // Sampled at its scheduled instant t_k and stamped with it, as the plant does.
        let tick = timer.wait();
        hfpc_rt::sleep_until_ns(tick.scheduled_ns + publish_after_ns);
        let h = Header {
            seq,
            stamp_ns: tick.scheduled_ns,
            sim_time_s: tick.index as f64 * 1e-3,
            sent_ns: hfpc_rt::monotonic_ns(),
        };
        js.header = h;
        fs.header = h;
        publish(&fs_pub, fs).unwrap();
        publish(&js_pub, js).unwrap();
        // The commands that came during the last period.
        if take_latest(&cmd_sub, &mut latest).unwrap() > 0 {
            answers.extend(latest.take());
        }
    }
    std::thread::sleep(Duration::from_millis(5));
    if take_latest(&cmd_sub, &mut latest).unwrap() > 0 {
        answers.extend(latest.take());
    }
    let d = w
        .get(Role::Controller)
        .expect("the controller publishes diagnostics");
    drop(w);
    sigterm(&g.0[0]);
    let status = wait_exit(&mut g.0[0], Duration::from_secs(5));
    assert!(status.success(), "controller exit {status:?}");
    drop((js_pub, fs_pub, cmd_sub, jss, fss, cs, node));
    remove_prefix_files(&prefix);
    (answers, d)
}

#[test]
fn the_realtime_controller_answers_on_its_own_timer_without_the_sample_event() {
    let _host = realtime_host();
    let samples = 400_u64;
    let period_ns = 1_000_000;
    let (answers, d) = against_test_plant(
        "ttc",
        &[
            "--set",
            "runtime.realtime_actuation_delay_s=9e-4",
            "--set",
            "runtime.controller_offset_s=5e-4",
            "--set",
            "runtime.controller_spin_s=1e-4",
        ],
        0,
        samples,
    );
    // Answered without any event: most samples have their command (the newest per period is
    // seen here; latest-value QoS keeps one).
    assert!(
        answers.len() as u64 >= samples / 2,
        "{} of {samples} samples seen answered; diagnostics {d:?}",
        answers.len()
    );
    let on_grid: Vec<&MotorCommand> = answers.iter().filter(|c| c.answers_seq >= 2).collect();
    assert!(!on_grid.is_empty());
    // The command answering sample k carries its t_k; the controller woke for it at
    // t_k + offset at the earliest, by its own timer (an event-driven controller would answer
    // every sample within tens of µs of its publication at t_k). The one way to answer earlier
    // is a wakeup for sample k − 1 preempted by more than T − offset: it then takes the newer
    // sample k as soon as it runs. On a loaded host that happens (seen at ≈ 0.25 ms after t_k
    // with two test suites compiling on the 2 cores), so a few are allowed, never most.
    let early: Vec<(u64, u64)> = on_grid
        .iter()
        .map(|c| (c.answers_seq, c.header.sent_ns - c.header.stamp_ns))
        .filter(|&(_, after_ns)| after_ns < OFFSET_NS)
        .collect();
    assert!(
        early.len() * 50 <= on_grid.len(),
        "{} of {} samples answered before the controller's wakeup at t_k + {OFFSET_NS} ns \
         (seq, ns after t_k): {:?}; diagnostics {d:?}",
        early.len(),
        on_grid.len(),
        &early[..early.len().min(10)]
    );
    // And the wakeup is the one of its sample's period, not a later deadline: some commands
    // leave before the next sample.
    assert!(
        on_grid
            .iter()
            .any(|c| c.header.sent_ns - c.header.stamp_ns < period_ns),
        "no command left within the period of its sample"
    );
}

/// A sample that comes after the controller's wakeup and its busy poll, but early enough for
/// its command to make the latch t_k + d, is answered in its own period: the controller polls
/// on (in short sleeps) until the last instant it can still answer in time. Here the samples
/// come 0.3 ms after t_k, the controller wakes at t_k + 0.1 ms and does not busy-poll at all,
/// d = 0.8 ms. A controller that gave up at its wakeup would answer each sample only at its
/// next wakeup, 1.1 ms after t_k: after the latch, every time.
#[test]
fn a_late_sample_that_can_still_make_the_latch_is_answered_before_it() {
    let _host = realtime_host();
    let samples = 400_u64;
    let latch_ns = 800_000;
    let (answers, d) = against_test_plant(
        "ttl",
        &[
            "--set",
            "runtime.realtime_actuation_delay_s=8e-4",
            "--set",
            "runtime.controller_offset_s=1e-4",
            "--set",
            "runtime.controller_spin_s=0",
        ],
        300_000,
        samples,
    );
    assert!(
        answers.len() as u64 >= samples / 2,
        "{} of {samples} samples seen answered; diagnostics {d:?}",
        answers.len()
    );
    // Most commands leave before their latch instant (a loaded host makes a few late).
    let in_time = answers
        .iter()
        .filter(|c| c.answers_seq >= 2 && c.header.sent_ns - c.header.stamp_ns < latch_ns)
        .count();
    assert!(
        in_time * 2 >= answers.len(),
        "{in_time} of {} commands left before t_k + d; diagnostics {d:?}",
        answers.len()
    );
    // None before its sample was published.
    for c in &answers {
        assert!(c.header.sent_ns - c.header.stamp_ns >= 300_000, "{c:?}");
    }
}
