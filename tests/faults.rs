//! Faults with real processes: kill -9 of each service, a rogue commander, bad
//! commands, e-stop and re-enable, the controller's safe stops and the plant's protections.
//! Every test runs in its own iceoryx2 prefix with bounded waits and asserts behaviour (fault
//! bits, zero voltages, counters, periods), never absolute times; measured times are printed
//! (`cargo test --test faults -- --nocapture`).

mod common;

use common::*;
use hfpc_bus::*;
use hfpc_driver::Driver;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BOUND: Duration = Duration::from_secs(30);

fn set_prefix(prefix: &str) -> String {
    format!("runtime.iceoryx2_prefix={prefix}")
}

/// The three services in real time for 60 s (the tests stop them).
fn deployment(prefix: &str, extra: &[&str]) -> Guard {
    Guard(vec![
        spawn(Role::Estimator, prefix, "realtime", 60.0, extra),
        spawn(Role::Controller, prefix, "realtime", 60.0, extra),
        spawn(Role::Plant, prefix, "realtime", 60.0, extra),
    ])
}

fn stop_all(g: &mut Guard) {
    for c in g.0.iter_mut() {
        if c.try_wait().ok().flatten().is_none() {
            sigterm(c);
            wait_exit(c, Duration::from_secs(5));
        }
    }
}

/// The three services in real time with `extra`, once the plant runs and drives: the
/// diagnostics watcher, the applied-voltage recorder and the processes.
fn driving_deployment(prefix: &str, extra: &[&str]) -> (Watcher, Applied, Guard) {
    let mut w = Watcher::new(prefix);
    let applied = Applied::new(prefix);
    let g = deployment(prefix, extra);
    w.wait_for(Role::Plant, BOUND, |d| {
        d.service_state() == ServiceState::Running && d.cycles > 200
    });
    applied.wait_for(BOUND, 0, is_driving);
    (w, applied, g)
}

/// The plant, latched at `p` with its first 0 V sample `zero`, stays there: 100 periods later
/// the watchdog fault still holds and every applied sample since `zero` is 0 V.
fn stays_latched_at_zero(
    w: &mut Watcher,
    applied: &Applied,
    p: &NodeDiagnostics,
    zero: &MotorCommand,
) {
    let later = w.wait_for(Role::Plant, BOUND, |d| d.cycles > p.cycles + 100);
    assert_ne!(later.fault_bits & FAULT_WATCHDOG, 0, "{later:?}");
    let after: Vec<_> = applied
        .snapshot()
        .into_iter()
        .filter(|m| m.header.seq > zero.header.seq)
        .collect();
    assert!(after.len() > 50 && after.iter().all(is_zero));
}

/// After `hfpc enable`: the plant's latches clear and it drives again after `before`. Returns
/// the plant's diagnostics with the enable and the first driven sample.
fn enabled_drives(
    w: &mut Watcher,
    applied: &Applied,
    before: &MotorCommand,
) -> (NodeDiagnostics, MotorCommand) {
    let p = w.wait_for(Role::Plant, BOUND, |d| d.enables >= 1);
    assert_eq!(p.fault_bits & FAULTS_STOPPING, 0, "{p:?}");
    let driven = applied.wait_for(BOUND, before.header.seq, is_driving);
    (p, driven)
}

fn kill9(c: &mut Child) {
    signal(c, libc::SIGKILL);
    let _ = c.wait();
}

fn monotonic_ns() -> u64 {
    hfpc_rt::monotonic_ns()
}

/// `hfpc estop` / `hfpc enable`; returns the notification instant it reports.
fn safety_cli(what: &str, prefix: &str) -> u64 {
    let out = Command::new(hfpc())
        .args([what, "--config", CONFIG, "--set"])
        .arg(set_prefix(prefix))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "hfpc {what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["request"], what);
    assert!(v["listeners"].as_u64().unwrap() >= 1, "{v}");
    v["sent_ns"].as_u64().unwrap()
}

#[test]
fn controller_kill9_zeroes_the_plant_within_the_watchdog_and_restart_plus_enable_resumes() {
    let _host = realtime_host();
    let prefix = unique_prefix("fkc");
    // The arm sags while unpowered (no brakes: ~0.27 m/s on the lead screw with the
    // armatures shorted); a wide tracking limit lets the new controller pull it back. The
    // controller's stale-input stop is not what this test is about (a host stall must not
    // latch it); the plant's watchdog, the subject, keeps its configured 20 commands.
    let relaxed = [
        "--set",
        "safety.max_tracking_error_m=0.5",
        "--set",
        "safety.max_input_age_s=5",
    ];
    let (mut w, applied, mut g) = driving_deployment(&prefix, &relaxed);
    let watchdog = 20_u64;

    let t_kill = monotonic_ns();
    kill9(&mut g.0[1]);
    let seq_at_kill = applied.last().unwrap().header.seq;
    let p = w.wait_for(Role::Plant, BOUND, |d| d.fault_bits & FAULT_WATCHDOG != 0);
    assert_eq!(p.last_fault, FAULT_WATCHDOG);
    assert!(p.faults_latched >= 1);
    assert!(p.max_consecutive_misses >= watchdog);
    assert_ne!(p.flags & FLAG_OUTPUT_STOPPED, 0);
    let zero = applied.wait_for(BOUND, seq_at_kill, is_zero);
    // Periods from the last sample driven by a command to the first at 0 V.
    let last_driven = applied
        .snapshot()
        .iter()
        .rev()
        .find(|m| is_driving(m) && m.header.seq < zero.header.seq)
        .copied()
        .expect("a driven sample before the zero one");
    // The plant holds the last command (zero-order hold) until the watchdog trips: count the
    // periods from the last answered sample to the first sample at 0 V. The command answering
    // sample s is latched in the period that publishes sample s + 1; each of the next
    // `watchdog` periods misses its command, the last of them zeroes the voltages, and the
    // sample it publishes is the first at 0 V: exactly watchdog + 1 periods.
    let periods = zero.header.seq - last_driven.answers_seq;
    println!(
        "controller kill -9: plant watchdog latched {:.2} ms after the kill, first 0 V sample \
         {:.2} ms after it, {periods} periods after the last answered sample (watchdog = {watchdog})",
        (p.last_fault_ns as f64 - t_kill as f64) * 1e-6,
        (zero.header.sent_ns as f64 - t_kill as f64) * 1e-6
    );
    // Every sample of the trip was recorded (none lost between the last driven and the zero).
    let seqs: Vec<u64> = applied
        .snapshot()
        .iter()
        .map(|m| m.header.seq)
        .filter(|&q| q >= last_driven.header.seq && q <= zero.header.seq)
        .collect();
    let expect: Vec<u64> = (last_driven.header.seq..=zero.header.seq).collect();
    assert_eq!(seqs, expect, "the recorder lost samples");
    // Every sample from the last answered one to the trip held that command.
    let held: Vec<(u64, u64, u32, u64)> = applied
        .snapshot()
        .iter()
        .filter(|m| m.header.seq > last_driven.answers_seq && m.header.seq < zero.header.seq)
        .map(|m| {
            (
                m.header.seq,
                m.answers_seq,
                m.enable,
                m.header.sent_ns.saturating_sub(m.header.stamp_ns),
            )
        })
        .collect();
    assert!(
        held.iter()
            .all(|&(_, a, e, _)| e == 1 && a == last_driven.answers_seq),
        "(seq, answers_seq, enable, late ns) from the last answered sample to the trip: {held:?}"
    );
    // A period the plant itself served late (a host stall: published more than half a period
    // behind its instant) may be excused and not counted (it can excuse the command of its own
    // period and of the one before, docs/safety.md); on a quiet host there is none and the
    // count is exact.
    let late = applied
        .snapshot()
        .iter()
        .filter(|m| m.header.seq > last_driven.answers_seq && m.header.seq <= zero.header.seq)
        .filter(|m| m.header.sent_ns.saturating_sub(m.header.stamp_ns) > 500_000)
        .count() as u64;
    assert!(
        (watchdog + 1..=watchdog + 1 + 2 * late).contains(&periods),
        "zeroed {periods} periods after the last command (watchdog {watchdog}, {late} late)"
    );
    // Latched: stays at 0 V.
    stays_latched_at_zero(&mut w, &applied, &p, &zero);

    // A new controller: its commands flow but the latch holds until re-enabled.
    g.0[1] = spawn(Role::Controller, &prefix, "realtime", 60.0, &relaxed);
    let c = w.wait_for(Role::Controller, BOUND, |d| {
        d.pid == g.0[1].id() && d.service_state() == ServiceState::Running && d.cycles > 100
    });
    assert_eq!(c.fault_bits & FAULTS_STOPPING, 0, "{c:?}");
    let before_enable = applied.last().unwrap();
    assert!(is_zero(&before_enable), "still latched");
    let t_enable = safety_cli("enable", &prefix);
    let (p2, driven) = enabled_drives(&mut w, &applied, &before_enable);
    println!(
        "re-enable: plant applies the new controller's voltages {:.2} ms after `hfpc enable`",
        (driven.header.sent_ns as f64 - t_enable as f64) * 1e-6
    );
    let p3 = w.wait_for(Role::Plant, BOUND, |d| d.cycles > p2.cycles + 200);
    assert_eq!(
        p3.fault_bits & FAULTS_STOPPING,
        0,
        "resumed without a new fault: {p3:?}"
    );
    drop(w);
    drop(applied);
    stop_all(&mut g);
    remove_prefix_files(&prefix);
}

/// A controller restarted faster than the watchdog can trip (here the watchdog is set to
/// 30 000 periods, 30 s) does not take over unnoticed: its first command, numbered below the
/// last one the plant took, latches the watchdog fault; 0 V until `hfpc enable`, then it drives.
#[test]
fn a_controller_restarted_within_the_watchdog_latches_until_enable() {
    let _host = realtime_host();
    let prefix = unique_prefix("fkr");
    let relaxed = [
        "--set",
        "safety.max_tracking_error_m=0.5",
        "--set",
        "safety.max_input_age_s=5",
        "--set",
        "runtime.watchdog_missed_commands=30000",
    ];
    let (mut w, applied, mut g) = driving_deployment(&prefix, &relaxed);
    let t_kill = monotonic_ns();
    kill9(&mut g.0[1]);
    g.0[1] = spawn(Role::Controller, &prefix, "realtime", 60.0, &relaxed);
    let seq_at_kill = applied.last().unwrap().header.seq;
    let p = w.wait_for(Role::Plant, BOUND, |d| d.fault_bits & FAULT_WATCHDOG != 0);
    assert_eq!(p.last_fault, FAULT_WATCHDOG);
    // Not the missed-command count: it cannot reach 30 000 periods in 30 s of wall clock.
    assert!(p.max_consecutive_misses < 30_000, "{p:?}");
    let latched_after_s = (p.last_fault_ns - t_kill) as f64 * 1e-9;
    assert!(latched_after_s < 30.0, "{latched_after_s} s");
    let c = w.wait_for(Role::Controller, BOUND, |d| {
        d.pid == g.0[1].id() && d.cycles > 0
    });
    assert_eq!(c.fault_bits & FAULTS_STOPPING, 0, "{c:?}");
    let zero = applied.wait_for(BOUND, seq_at_kill, is_zero);
    println!(
        "controller restarted at once: plant latched {:.1} ms after the kill (new instance's first \
         command), first 0 V sample {:.1} ms after it",
        latched_after_s * 1e3,
        (zero.header.sent_ns as f64 - t_kill as f64) * 1e-6
    );
    // Latched: the new controller runs, the plant stays at 0 V.
    stays_latched_at_zero(&mut w, &applied, &p, &zero);
    let before_enable = applied.last().unwrap();
    safety_cli("enable", &prefix);
    let (p2, _) = enabled_drives(&mut w, &applied, &before_enable);
    let p3 = w.wait_for(Role::Plant, BOUND, |d| d.cycles > p2.cycles + 200);
    assert_eq!(p3.fault_bits & FAULTS_STOPPING, 0, "{p3:?}");
    drop(w);
    drop(applied);
    stop_all(&mut g);
    remove_prefix_files(&prefix);
}

#[test]
fn estimator_kill9_freezes_adaptation_and_a_new_estimator_resumes_it() {
    let _host = realtime_host();
    let prefix = unique_prefix("fke");
    let mut w = Watcher::new(&prefix);
    let mut g = deployment(&prefix, &NOT_ABOUT_SAFETY);
    let c = w.wait_for(Role::Controller, BOUND, |d| {
        d.service_state() == ServiceState::Running && d.cycles > 100
    });
    assert_eq!(c.flags & FLAG_ADAPTATION_FROZEN, 0);
    kill9(&mut g.0[0]);
    let frozen = w.wait_for(Role::Controller, BOUND, |d| {
        d.flags & FLAG_ADAPTATION_FROZEN != 0
    });
    let going = w.wait_for(Role::Controller, BOUND, |d| d.cycles > frozen.cycles + 100);
    assert_ne!(going.flags & FLAG_ADAPTATION_FROZEN, 0, "still frozen");
    assert_eq!(going.fault_bits & FAULTS_STOPPING, 0, "goes on, no stop");
    g.0[0] = spawn(
        Role::Estimator,
        &prefix,
        "realtime",
        60.0,
        &NOT_ABOUT_SAFETY,
    );
    let resumed = w.wait_for(Role::Controller, BOUND, |d| {
        d.flags & FLAG_ADAPTATION_FROZEN == 0
    });
    let e = w.wait_for(Role::Estimator, BOUND, |d| {
        d.pid == g.0[0].id() && d.cycles > 100
    });
    assert_eq!(e.refused_inputs, 0);
    assert_eq!(resumed.fault_bits & FAULTS_STOPPING, 0);
    drop(w);
    stop_all(&mut g);
    remove_prefix_files(&prefix);
}

fn dead_nodes(prefix: &str) -> usize {
    use iceoryx2::prelude::*;
    let cfg = iceoryx_config(Some(prefix)).unwrap();
    let mut dead = 0;
    Node::<ipc::Service>::list(&cfg, |n| {
        if matches!(n, NodeState::Dead(_)) {
            dead += 1;
        }
        CallbackProgression::Continue
    })
    .unwrap();
    dead
}

#[test]
fn plant_kill9_controller_stops_commanding_and_recovers_with_a_new_plant() {
    let _host = realtime_host();
    let prefix = unique_prefix("fkp");
    // Neither the plant's watchdog nor the controller's stops are what this test is about (a
    // host stall of this shared machine, 150 ms seen under a parallel build, must not latch
    // them): that the controller answers the new plant is shown by the new plant applying its
    // commands.
    let limits = [
        "--set",
        "runtime.watchdog_missed_commands=100000",
        "--set",
        "safety.max_input_age_s=5",
        "--set",
        "safety.max_tracking_error_m=inf",
        "--set",
        "safety.max_contact_loss_s=inf",
    ];
    let mut w = Watcher::new(&prefix);
    let applied = Applied::new(&prefix);
    let mut g = deployment(&prefix, &limits);
    w.wait_for(Role::Controller, BOUND, |d| {
        d.service_state() == ServiceState::Running && d.cycles > 100
    });
    kill9(&mut g.0[2]);
    let killed = monotonic_ns();
    // Absent as seen in a report published after the kill (one from an earlier host stall
    // would not say anything about the dead plant).
    let absent = w.wait_for(Role::Controller, BOUND, |d| {
        d.flags & FLAG_PLANT_ABSENT != 0 && d.header.sent_ns > killed
    });
    std::thread::sleep(Duration::from_millis(300));
    w.poll();
    let still = w.get(Role::Controller).unwrap();
    assert_ne!(still.flags & FLAG_PLANT_ABSENT, 0);
    assert_eq!(still.cycles, absent.cycles, "no commands without samples");
    assert!(
        dead_nodes(&prefix) >= 1,
        "the killed plant left a dead node"
    );

    // A new plant: its publishers are not refused (the dead node's ports are cleaned up).
    g.0[2] = spawn(Role::Plant, &prefix, "realtime", 60.0, &limits);
    let p = w.wait_for(Role::Plant, BOUND, |d| {
        d.pid == g.0[2].id() && d.service_state() == ServiceState::Running && d.cycles > 500
    });
    assert_eq!(
        p.fault_bits & FAULT_WATCHDOG,
        0,
        "the controller answers: {p:?}"
    );
    let c = w.wait_for(Role::Controller, BOUND, |d| {
        d.flags & FLAG_PLANT_ABSENT == 0 && d.cycles > still.cycles + 100
    });
    assert_eq!(c.fault_bits & FAULTS_STOPPING, 0, "{c:?}");
    // The new plant (every applied-voltage sample after the kill is its) applies the
    // controller's commands.
    let driven = applied.wait_for(BOUND, 0, |m| is_driving(m) && m.header.sent_ns > killed);
    assert!(driven.answers_seq >= 1, "{driven:?}");
    // The estimator follows the new plant's numbering too: the controller's adaptation is
    // active with it (frozen after 50 periods if the estimator refused the new numbers).
    let adapting = w.wait_for(Role::Controller, BOUND, |d| {
        d.cycles > c.cycles + 200 && d.flags & FLAG_ADAPTATION_FROZEN == 0
    });
    assert_eq!(adapting.fault_bits & FAULTS_STOPPING, 0, "{adapting:?}");
    assert_eq!(dead_nodes(&prefix), 0, "stale node cleaned up");
    drop(w);
    drop(applied);
    stop_all(&mut g);
    let (services, nodes) = leftovers(&prefix);
    assert!(services.is_empty() && nodes == 0, "{services:?} {nodes}");
    assert_only_global_mgmt_left(&prefix);
    remove_prefix_files(&prefix);
}

#[test]
fn estop_zeroes_every_service_and_enable_resumes() {
    let _host = realtime_host();
    let prefix = unique_prefix("fes");
    // Only the e-stop may latch here: a host stall of this shared machine must not add a
    // watchdog or stale-input latch (tests of their own cover those).
    let relaxed = [
        "--set",
        "safety.max_tracking_error_m=0.5",
        "--set",
        "runtime.watchdog_missed_commands=100000",
        "--set",
        "safety.max_input_age_s=5",
        "--set",
        "safety.plant_timeout_s=5",
    ];
    let mut w = Watcher::new(&prefix);
    let applied = Applied::new(&prefix);
    let mut g = deployment(&prefix, &relaxed);
    for r in [Role::Plant, Role::Controller, Role::Estimator] {
        w.wait_for(r, BOUND, |d| {
            d.service_state() == ServiceState::Running && d.cycles > 100
        });
    }
    applied.wait_for(BOUND, 0, is_driving);
    let seq_at_estop = applied.last().unwrap().header.seq;
    let t_estop = safety_cli("estop", &prefix);
    let mut latched = Vec::new();
    for r in [Role::Plant, Role::Controller, Role::Estimator] {
        let d = w.wait_for(r, BOUND, |d| d.fault_bits & FAULT_ESTOP != 0);
        assert_ne!(d.flags & FLAG_OUTPUT_STOPPED, 0);
        latched.push((r, d.last_fault_ns));
    }
    let zero = applied.wait_for(BOUND, seq_at_estop, is_zero);
    for (r, ns) in &latched {
        println!(
            "e-stop: {} latched {:.2} ms after `hfpc estop` notified",
            r.name(),
            (*ns as f64 - t_estop as f64) * 1e-6
        );
    }
    println!(
        "e-stop: first 0 V plant sample {:.2} ms after the notification",
        (zero.header.sent_ns as f64 - t_estop as f64) * 1e-6
    );
    // `hfpc stats` shows it.
    let out = Command::new(hfpc())
        .args(["stats", "--json", "--once", "--config", CONFIG, "--set"])
        .arg(set_prefix(&prefix))
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for r in ["plant", "controller", "estimator"] {
        let s = &v["services"][r];
        assert!(
            s["faults"].as_array().unwrap().iter().any(|f| f == "estop"),
            "{r}: {s}"
        );
        assert_eq!(s["last_fault"], "estop");
        assert!(s["faults_latched"].as_u64().unwrap() >= 1);
    }
    // Stays stopped.
    let after: Vec<_> = applied
        .snapshot()
        .into_iter()
        .filter(|m| m.header.seq > zero.header.seq)
        .collect();
    assert!(after.len() > 50 && after.iter().all(is_zero));

    let seq_at_enable = applied.last().unwrap().header.seq;
    safety_cli("enable", &prefix);
    for r in [Role::Plant, Role::Controller, Role::Estimator] {
        let d = w.wait_for(r, BOUND, |d| d.enables >= 1);
        assert_eq!(d.fault_bits & FAULTS_STOPPING, 0, "{r:?}: {d:?}");
    }
    let driving = applied.wait_for(BOUND, seq_at_enable, is_driving);

    // 0 V from the plant's next sample: an e-stop raised here, between two clock readings.
    // The plant polls the safety event at each period's start, before it computes the period:
    // a sample published before the notification still drives, and the sample of the first
    // period scheduled after the notification returned is at 0 V (a late wakeup cannot hide a
    // slow reaction: the bound is on the sample's scheduled instant, not on when it came).
    let cfg = hfpc_config::Config::load(std::path::Path::new(CONFIG), &[]).unwrap();
    let period_ns = hfpc_rt::s_to_ns(cfg.controller.period_s);
    let names = ServiceNames::new(ROOT);
    let node = create_node("hfpc-test-estop", Some(prefix.as_str())).unwrap();
    let service = open_safety_event(&node, &names.safety()).unwrap();
    let notifier = create_notifier(&service).unwrap();
    let at = monotonic_ns();
    notify_id(&notifier, SAFETY_EVENT_ESTOP).unwrap();
    let returned = monotonic_ns();
    let zero = applied.wait_for(BOUND, driving.header.seq, is_zero);
    let log = applied.snapshot();
    let before: Vec<_> = log
        .iter()
        .filter(|m| m.header.seq > driving.header.seq && m.header.sent_ns < at)
        .collect();
    assert!(
        before.iter().all(|m| is_driving(m)),
        "zeroed before the e-stop"
    );
    println!(
        "e-stop: first 0 V sample scheduled {:.3} ms after the notification returned",
        (zero.header.stamp_ns as f64 - returned as f64) * 1e-6
    );
    assert!(
        zero.header.stamp_ns <= returned + period_ns,
        "first 0 V sample scheduled {} ns after the e-stop returned (period {period_ns} ns)",
        zero.header.stamp_ns as i64 - returned as i64
    );
    drop(notifier);
    drop(service);
    drop(node);
    // And no sample after it drives.
    assert!(log
        .iter()
        .filter(|m| m.header.seq > zero.header.seq)
        .all(is_zero));
    drop(w);
    drop(applied);
    stop_all(&mut g);
    remove_prefix_files(&prefix);
}

#[test]
fn a_rogue_second_commander_is_refused() {
    let prefix = unique_prefix("frg");
    let mut w = Watcher::new(&prefix);
    let mut g = Guard(vec![spawn(Role::Controller, &prefix, "lockstep", 1.0, &[])]);
    w.wait_for(Role::Controller, BOUND, |d| {
        d.service_state() == ServiceState::Ready
    });
    let node = create_node("hfpc-test-rogue", Some(&prefix)).unwrap();
    let names = ServiceNames::new(ROOT);
    let svc = open_latest::<MotorCommand>(&node, &names.motor_command()).unwrap();
    match create_publisher(&svc, Role::Controller) {
        Err(BusError::AlreadyRunning { service, .. }) => {
            assert_eq!(service, names.motor_command())
        }
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("a second command publisher was accepted"),
    }
    drop(svc);
    drop(node);
    drop(w);
    stop_all(&mut g);
    remove_prefix_files(&prefix);
}

/// A test commander on a lockstep plant with no controller.
struct FakeController {
    _node: IoxNode,
    _services: (PubSub<MotorCommand>, Event, PubSub<JointState>),
    publisher: Pub<MotorCommand>,
    notifier: Notifier,
    js: Sub<JointState>,
    seq: u64,
}

impl FakeController {
    fn new(prefix: &str) -> FakeController {
        let node = create_node("hfpc-test-commander", Some(prefix)).unwrap();
        let names = ServiceNames::new(ROOT);
        let js_service = open_latest::<JointState>(&node, &names.joint_state()).unwrap();
        let js = create_subscriber(&js_service).unwrap();
        let svc = open_latest::<MotorCommand>(&node, &names.motor_command()).unwrap();
        let ev = open_event(&node, &names.motor_command()).unwrap();
        let publisher = create_publisher(&svc, Role::Controller).unwrap();
        let notifier = create_notifier(&ev).unwrap();
        FakeController {
            _node: node,
            _services: (svc, ev, js_service),
            publisher,
            notifier,
            js,
            seq: 0,
        }
    }
    fn sample(&mut self, bound: Duration, seq: u64) -> JointState {
        let start = Instant::now();
        let mut latest = None;
        loop {
            take_latest(&self.js, &mut latest).unwrap();
            if let Some(j) = latest {
                if j.header.seq == seq {
                    return j;
                }
            }
            assert!(start.elapsed() < bound, "no sample {seq}: {latest:?}");
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    fn send(&mut self, answers: u64, n_joints: u32, u: [f64; 3]) {
        self.seq += 1;
        let mut c = MotorCommand::zeroed();
        c.header.seq = self.seq;
        c.header.sent_ns = monotonic_ns();
        c.answers_seq = answers;
        c.n_joints = n_joints;
        c.enable = 1;
        c.voltage_v[..3].copy_from_slice(&u);
        publish(&self.publisher, c).unwrap();
        notify(&self.notifier).unwrap();
    }
}

#[test]
fn bad_commands_are_refused_counted_and_never_applied() {
    let prefix = unique_prefix("fbc");
    let mut w = Watcher::new(&prefix);
    let applied = Applied::new(&prefix);
    let mut g = Guard(vec![spawn(Role::Plant, &prefix, "lockstep", 1.0, &[])]);
    w.wait_for(Role::Plant, BOUND, |d| {
        d.service_state() == ServiceState::Ready
    });
    let mut fake = FakeController::new(&prefix);
    fake.sample(BOUND, 1);
    let bad: [(u32, [f64; 3], u32); 3] = [
        (3, [1.0, f64::NAN, 0.0], 1), // non-finite
        (5, [1.0, 2.0, 3.0], 2),      // joint count
        (3, [1.0, 2.0, 1.0e4], 4),    // out of range (> 10 × supply)
    ];
    for (i, (n, u, code)) in bad.iter().enumerate() {
        fake.send(1, *n, *u);
        let d = w.wait_for(Role::Plant, BOUND, |d| d.refused_inputs == i as u64 + 1);
        assert_eq!(d.last_refusal, *code);
        assert_ne!(d.fault_bits & FAULT_REFUSED_INPUT, 0);
        // Not applied: the plant did not advance and holds 0 V.
        assert_eq!(d.cycles, 0);
        let a = applied.wait_for(BOUND, 0, |m| m.header.seq == 1);
        assert!(is_zero(&a), "{a:?}");
    }
    // A valid command within the supply is applied exactly.
    fake.send(1, 3, [1.0, 2.0, 3.0]);
    fake.sample(BOUND, 2);
    let a = applied.wait_for(BOUND, 1, |m| m.header.seq == 2);
    assert_eq!(a.enable, 1);
    assert_eq!(a.answers_seq, 1);
    assert_eq!(&a.voltage_v[..3], &[1.0, 2.0, 3.0]);
    let d = w.wait_for(Role::Plant, BOUND, |d| d.cycles == 1);
    assert_eq!(d.refused_inputs, 3);
    // A valid command beyond the 48 V supply (but within the validation range) is applied
    // saturated at the supply, not refused.
    fake.send(2, 3, [1.0, -60.0, 100.0]);
    fake.sample(BOUND, 3);
    let a = applied.wait_for(BOUND, 2, |m| m.header.seq == 3);
    assert_eq!((a.enable, a.answers_seq), (1, 2));
    assert_eq!(&a.voltage_v[..3], &[1.0, -48.0, 48.0]);
    let d = w.wait_for(Role::Plant, BOUND, |d| d.cycles == 2);
    assert_eq!(d.refused_inputs, 3);
    drop(fake);
    drop(w);
    drop(applied);
    stop_all(&mut g);
    remove_prefix_files(&prefix);
}

/// A test plant publishing samples to a real-time controller.
struct FakePlant {
    _node: IoxNode,
    _services: (
        PubSub<JointState>,
        PubSub<ForceSensor>,
        Event,
        PubSub<MotorCommand>,
    ),
    js_pub: Pub<JointState>,
    fs_pub: Pub<ForceSensor>,
    notifier: Notifier,
    cmd: Sub<MotorCommand>,
    js: JointState,
    fs: ForceSensor,
    seq: u64,
}

impl FakePlant {
    fn new(prefix: &str) -> FakePlant {
        let cfg = hfpc_config::Config::load(std::path::Path::new(CONFIG), &[]).unwrap();
        let mut core = hfpc_services::wiring::sim_driver(&cfg).unwrap();
        let (mut js, mut fs) = (JointState::zeroed(), ForceSensor::zeroed());
        let t0 = hfpc_driver::CycleTime {
            time_s: 0.0,
            period_s: cfg.controller.period_s,
        };
        core.read(t0, &mut js, &mut fs).unwrap();
        let node = create_node("hfpc-test-plant", Some(prefix)).unwrap();
        let names = ServiceNames::new(ROOT);
        let jss = open_latest::<JointState>(&node, &names.joint_state()).unwrap();
        let fss = open_latest::<ForceSensor>(&node, &names.force_sensor()).unwrap();
        let ev = open_event(&node, &names.joint_state()).unwrap();
        let cs = open_latest::<MotorCommand>(&node, &names.motor_command()).unwrap();
        FakePlant {
            js_pub: create_publisher(&jss, Role::Plant).unwrap(),
            fs_pub: create_publisher(&fss, Role::Plant).unwrap(),
            notifier: create_notifier(&ev).unwrap(),
            cmd: create_subscriber(&cs).unwrap(),
            _node: node,
            _services: (jss, fss, ev, cs),
            js,
            fs,
            seq: 0,
        }
    }
    /// Publish a sample stamped `age_ns` in the past, with `qd[0]` = `qd0`.
    fn publish(&mut self, age_ns: u64, qd0: f64) {
        self.seq += 1;
        let now = monotonic_ns();
        let h = Header {
            seq: self.seq,
            stamp_ns: now - age_ns,
            sim_time_s: self.seq as f64 * 1e-3,
            sent_ns: now,
        };
        let mut js = self.js;
        js.qd[0] = qd0;
        js.header = h;
        self.fs.header = h;
        publish(&self.fs_pub, self.fs).unwrap();
        publish(&self.js_pub, js).unwrap();
        notify(&self.notifier).unwrap();
    }
    fn answer(&mut self, bound: Duration) -> MotorCommand {
        match self.try_answer(bound) {
            Some(c) => c,
            None => panic!("no answer to {}", self.seq),
        }
    }
    /// The command answering the last sample, if one comes within `bound`.
    fn try_answer(&mut self, bound: Duration) -> Option<MotorCommand> {
        self.answer_where(bound, |_| true)
    }
    /// The newest command answering the last sample once it satisfies `pred`, if that
    /// happens within `bound`.
    fn answer_where(
        &mut self,
        bound: Duration,
        pred: impl Fn(&MotorCommand) -> bool,
    ) -> Option<MotorCommand> {
        let start = Instant::now();
        let mut latest = None;
        loop {
            take_latest(&self.cmd, &mut latest).unwrap();
            if let Some(c) = latest {
                if c.answers_seq == self.seq && pred(&c) {
                    return Some(c);
                }
            }
            if start.elapsed() >= bound {
                return None;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// The controller alone in `mode` (with the `extra` arguments), fed by a [`FakePlant`], once
/// it is ready.
fn controller_with_fake_plant(
    prefix: &str,
    mode: &str,
    extra: &[&str],
) -> (Watcher, FakePlant, Guard) {
    let mut w = Watcher::new(prefix);
    let plant = FakePlant::new(prefix);
    let g = Guard(vec![spawn(Role::Controller, prefix, mode, 60.0, extra)]);
    w.wait_for(Role::Controller, BOUND, |d| {
        d.service_state() == ServiceState::Ready
    });
    (w, plant, g)
}

/// Stop what [`controller_with_fake_plant`] started and remove the prefix's files.
fn stop_controller_with_fake_plant(w: Watcher, mut g: Guard, plant: FakePlant, prefix: &str) {
    drop(w);
    stop_all(&mut g);
    drop(plant);
    remove_prefix_files(prefix);
}

/// In lockstep the adaptive controller waits for the estimate before it computes; with no
/// estimator none comes. An e-stop raised meanwhile is served without it: the waiting sample
/// is answered with 0 V and the stop is latched.
#[test]
fn an_estop_is_served_while_the_lockstep_controller_waits_for_its_estimate() {
    let prefix = unique_prefix("fle");
    let (mut w, mut plant, g) = controller_with_fake_plant(&prefix, "lockstep", &[]);
    plant.publish(0, 0.0);
    let early = plant.try_answer(Duration::from_millis(300));
    assert!(early.is_none(), "answered without an estimate: {early:?}");
    safety_cli("estop", &prefix);
    let c = plant.answer(BOUND);
    assert!(is_zero(&c), "{c:?}");
    let d = w.wait_for(Role::Controller, BOUND, |d| d.fault_bits & FAULT_ESTOP != 0);
    assert_ne!(d.flags & FLAG_OUTPUT_STOPPED, 0);
    stop_controller_with_fake_plant(w, g, plant, &prefix);
}

/// In real time the controller polls the safety service after its outputs. An e-stop raised
/// as a sample comes, before the pass that takes the sample has polled, is answered for that
/// very sample: the computed command is followed by a 0 V one for the same sample, the newest
/// the plant latches at t_k + d.
#[test]
fn an_estop_raised_as_a_sample_comes_is_answered_with_0_v_for_that_sample() {
    let _host = realtime_host();
    let prefix = unique_prefix("fre");
    let (mut w, mut plant, g) = controller_with_fake_plant(&prefix, "realtime", &[]);
    plant.publish(0, 0.0);
    assert_eq!(plant.answer(BOUND).enable, 1);
    let names = ServiceNames::new(ROOT);
    let node = create_node("hfpc-test-estop-rt", Some(prefix.as_str())).unwrap();
    let service = open_safety_event(&node, &names.safety()).unwrap();
    let notifier = create_notifier(&service).unwrap();
    plant.publish(0, 0.0);
    notify_id(&notifier, SAFETY_EVENT_ESTOP).unwrap();
    let zero = plant.answer_where(BOUND, is_zero);
    assert!(
        zero.is_some(),
        "sample {} was never answered with 0 V after the e-stop",
        plant.seq
    );
    let d = w.wait_for(Role::Controller, BOUND, |d| d.fault_bits & FAULT_ESTOP != 0);
    assert_ne!(d.flags & FLAG_OUTPUT_STOPPED, 0);
    drop(notifier);
    drop(service);
    drop(node);
    stop_controller_with_fake_plant(w, g, plant, &prefix);
}

#[test]
fn controller_safe_stops_on_stale_and_nan_samples() {
    let _host = realtime_host();
    let prefix = unique_prefix("fcs");
    // A 1 s old sample is stale against a 0.5 s limit, a host stall of this machine (tens of
    // ms) is not: only the faults this test provokes may latch.
    let (mut w, mut plant, g) = controller_with_fake_plant(
        &prefix,
        "realtime",
        &["--set", "safety.max_input_age_s=0.5"],
    );
    // A fresh sample is answered with an enabled command.
    plant.publish(0, 0.0);
    let c = plant.answer(BOUND);
    assert_eq!(c.enable, 1);
    // A sample 1 s old: stale → safe stop, answered with 0 V.
    plant.publish(1_000_000_000, 0.0);
    let c = plant.answer(BOUND);
    assert!(is_zero(&c), "{c:?}");
    let d = w.wait_for(Role::Controller, BOUND, |d| {
        d.fault_bits & FAULT_STALE_INPUT != 0
    });
    assert_ne!(d.flags & FLAG_OUTPUT_STOPPED, 0);
    // Latched: a fresh sample is still answered with 0 V until re-enabled.
    plant.publish(0, 0.0);
    assert!(is_zero(&plant.answer(BOUND)));
    safety_cli("enable", &prefix);
    w.wait_for(Role::Controller, BOUND, |d| d.enables >= 1);
    plant.publish(0, 0.0);
    assert_eq!(plant.answer(BOUND).enable, 1);
    // NaN in a sample: refused, counted, safe stop.
    plant.publish(0, f64::NAN);
    let c = plant.answer(BOUND);
    assert!(is_zero(&c), "{c:?}");
    let d = w.wait_for(Role::Controller, BOUND, |d| {
        d.fault_bits & FAULT_BAD_INPUT != 0
    });
    assert_eq!(d.refused_inputs, 1);
    assert_eq!(d.last_refusal, 1);
    assert_eq!(d.last_fault, FAULT_BAD_INPUT);
    assert_eq!(d.faults_latched, 2);
    stop_controller_with_fake_plant(w, g, plant, &prefix);
}

/// A lockstep `hfpc run` with overrides, recorded: its exit code, summary, telemetry and
/// recording.
struct LockstepRun {
    code: Option<i32>,
    summary: serde_json::Value,
    telemetry: hfpc_nodes::telemetry::Telemetry,
    recording: hfpc_record::Recording,
    /// The plant's `<root>/applied_voltage` samples.
    applied: Vec<MotorCommand>,
}

fn lockstep_run(tag: &str, duration: &str, sets: &[&str]) -> LockstepRun {
    let _host = busy_host();
    let prefix = unique_prefix(tag);
    let dir = tmp_dir(tag);
    let applied = Applied::new(&prefix);
    let mut cmd = Command::new(hfpc());
    cmd.args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
        .args(["--duration", duration, "--set"])
        .arg(set_prefix(&prefix));
    for s in sets {
        cmd.arg("--set").arg(s);
    }
    let out = cmd
        .arg("--out")
        .arg(dir.join("run"))
        .arg("--record")
        .arg(dir.join("run.mcap"))
        .stdout(Stdio::null())
        .output()
        .unwrap();
    let text = std::fs::read_to_string(dir.join("run/summary.json"))
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    let telemetry =
        hfpc_nodes::telemetry::Telemetry::read_csv(&dir.join("run/telemetry.csv")).unwrap();
    let recording = hfpc_record::Recording::read(&dir.join("run.mcap")).unwrap();
    let applied_log = applied.snapshot();
    drop(applied);
    let _ = std::fs::remove_dir_all(&dir);
    remove_prefix_files(&prefix);
    LockstepRun {
        code: out.status.code(),
        summary: serde_json::from_str(&text).unwrap(),
        telemetry,
        recording,
        applied: applied_log,
    }
}

fn faults_of(s: &serde_json::Value, role: &str) -> Vec<String> {
    s["timing"][role]["faults"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect()
}

/// The controller stopped at sample `stop_seq`: its commands drive the plant up to the one
/// before, and answer that sample and every later one with 0 V, drives disabled.
fn commands_stop_at(r: &hfpc_record::Recording, stop_seq: u64) {
    let last = r.joint_states.last().map(|j| j.msg.header.seq).unwrap();
    assert!(
        last > stop_seq + 10,
        "the plant ran on after the stop: {last}"
    );
    for c in &r.commands {
        let m = &c.msg;
        if m.answers_seq < stop_seq {
            assert!(m.enable == 1, "{m:?}");
        } else {
            assert!(
                is_zero(m),
                "answer to {} after the stop: {m:?}",
                m.answers_seq
            );
        }
    }
    // Every sample was answered, the stopped ones too.
    assert_eq!(r.commands.len() as u64, last);
}

/// The plant applies 0 V with its drives disabled from sample `seq` on, up to its last sample.
fn zero_volts_from(r: &LockstepRun, seq: u64) {
    let last = r
        .recording
        .joint_states
        .last()
        .map(|j| j.msg.header.seq)
        .unwrap();
    let seqs: Vec<u64> = r.applied.iter().map(|m| m.header.seq).collect();
    let expect: Vec<u64> = (1..=last).collect();
    assert_eq!(seqs, expect, "every applied-voltage sample recorded");
    assert!(last > seq + 10, "the plant ran on after the trip: {last}");
    for m in &r.applied {
        if m.header.seq < seq {
            assert!(is_driving(m) || m.header.seq == 1, "before the trip: {m:?}");
        } else {
            assert!(is_zero(m), "sample {} after the trip: {m:?}", m.header.seq);
        }
    }
}

#[test]
fn tracking_error_beyond_the_limit_stops_the_controller() {
    let limit = 1e-4;
    // The same run without the limit: its first sample beyond 0.1 mm is where the stop belongs.
    let free = lockstep_run("ftrf", "0.3", &[]);
    let first = free
        .telemetry
        .rows()
        .position(|r| r.error_norm_m() > limit)
        .expect("the error exceeds 0.1 mm within 0.3 s");
    let r = lockstep_run("ftr", "0.3", &["safety.max_tracking_error_m=1e-4"]);
    let s = &r.summary;
    assert_eq!(r.code, Some(4), "a latched fault fails the run");
    assert!(faults_of(s, "controller").contains(&"tracking_error".to_string()));
    assert!(s["fault"].as_str().unwrap().contains("tracking_error"));
    // The law ran up to and including the first violating sample, not one more: its row is
    // the last one.
    assert_eq!(
        s["samples"].as_u64().unwrap(),
        first as u64 + 1,
        "{}",
        s["samples"]
    );
    // Its command and every later one are 0 V (sample seq = index + 1).
    commands_stop_at(&r.recording, first as u64 + 1);
    assert_eq!(s["timing"]["plant"]["state"], "finished");
}

#[test]
fn contact_loss_beyond_the_limit_stops_the_controller() {
    let r = lockstep_run(
        "fcl",
        "0.2",
        &["contact.model=none", "safety.max_contact_loss_s=0.01"],
    );
    let s = &r.summary;
    assert_eq!(r.code, Some(4));
    assert!(faults_of(s, "controller").contains(&"contact_loss".to_string()));
    // Without a contact model no sample is in contact: lost since t = 0, more than 10 ms of
    // sample time first at t = 11 ms, the twelfth sample; its row is the last.
    assert_eq!(s["samples"].as_u64().unwrap(), 12, "{}", s["samples"]);
    commands_stop_at(&r.recording, 12);
}

#[test]
fn overcurrent_opens_the_drive_and_latches() {
    // i(0) of joint 1 is 1.86 A: a 1.5 A limit trips at the first physics step.
    let r = lockstep_run("foc", "0.1", &["motors[0].current_limit_a=1.5"]);
    assert_eq!(r.code, Some(4));
    assert_eq!(
        faults_of(&r.summary, "plant"),
        vec!["overcurrent".to_string()]
    );
    assert!(r.summary["fault"]
        .as_str()
        .unwrap()
        .contains("plant: overcurrent"));
    // From the first sample after that step on: 0 V on every drive, and the tripped one open
    // (no current through it).
    zero_volts_from(&r, 2);
    for j in r
        .recording
        .joint_states
        .iter()
        .filter(|j| j.msg.header.seq >= 2)
    {
        assert_eq!(j.msg.current_a[0], 0.0, "sample {}", j.msg.header.seq);
    }
}

#[test]
fn leaving_the_joint_limits_latches_the_plant() {
    // Soft limits 0.33 inside the URDF's: joint 1 leaves [0.33, 0.37] m at ~0.7 s.
    let r = lockstep_run("fjl", "0.8", &["safety.joint_limit_margin=-0.33"]);
    assert_eq!(r.code, Some(4));
    assert_eq!(
        faults_of(&r.summary, "plant"),
        vec!["joint_limit".to_string()]
    );
    // From the first sample that left the limits on, 0 V.
    // (joint 1's URDF range [0, 0.7] m narrowed by 0.33 m on each side)
    let (lo, hi) = (0.33, 0.37);
    let out = r
        .recording
        .joint_states
        .iter()
        .find(|j| j.msg.q[0] < lo || j.msg.q[0] > hi)
        .map(|j| j.msg.header.seq)
        .expect("joint 1 left its soft limits");
    zero_volts_from(&r, out);
}
