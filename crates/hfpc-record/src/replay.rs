//! Replaying the recorded plant on the bus (`hfpc replay`): the joint states and
//! force samples of a recording are published again, in seq order, on the plant's services,
//! with the plant's sample event, so a changed controller or estimator runs against exactly
//! the recorded plant outputs (open loop: the plant does not react to the new commands).
//!
//! - Paced (default): sample i is published at t_start + (stamp_i − stamp_0) / speed on an
//!   absolute CLOCK_MONOTONIC deadline — the recorded pace (`stamp_ns` is the scheduled
//!   instant in real time, the simulated instant in lockstep: 1 kHz either way at speed 1).
//!   `stamp_ns` is rewritten to that deadline and `sent_ns` to the publication time (so a
//!   real-time controller's deadline checks work); `seq` and `sim_time_s` are kept.
//! - Lockstep: each sample is published as soon as the command answering the previous one is
//!   there (deterministic; as fast as the controller).
//!
//! The replay takes the plant's role: the plant's services allow one publisher, so it is
//! refused while a plant runs.

use super::reader::Recording;
use super::recorder::RecordError;
use hfpc_bus::{
    create_node, create_notifier, create_publisher, create_subscriber_with_buffer, notify,
    open_event, open_latest, publish, take_next, wait_event, ForceSensor, JointState, MotorCommand,
    Role, ServiceNames,
};
use hfpc_rt::{monotonic_ns, signals, sleep_until_ns};
use iceoryx2::prelude::PortFactory;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Duration;

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// `runtime.service_root`.
    pub root: String,
    /// `runtime.iceoryx2_prefix`.
    pub prefix: Option<String>,
    /// Pace factor (2 = twice as fast); ignored in lockstep.
    pub speed: f64,
    /// Wait up to this long for a controller (a `motor_command` publisher) before the first
    /// sample; `None` = start at once.
    pub wait_for_controller: Option<Duration>,
    /// Publish each sample only once the command answering the previous one arrived.
    pub lockstep: bool,
    /// Lockstep: give up when a command does not come within this time.
    pub command_timeout: Duration,
}

/// What a replay did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Samples published.
    pub samples: u64,
    /// Joint states without a force sample of the same seq (skipped).
    pub skipped_without_force: u64,
    /// Paced: samples published more than one (scaled) period after their deadline.
    pub late: u64,
    /// Paced: largest lateness (ns).
    pub max_lateness_ns: u64,
    /// Commands seen (lockstep: one per sample expected).
    pub commands_seen: u64,
    /// Wall time of the replay (s).
    pub wall_s: f64,
    /// True when stopped by SIGINT/SIGTERM.
    pub interrupted: bool,
}

fn bus(e: hfpc_bus::BusError) -> RecordError {
    RecordError::Bus(e)
}

/// Replay the plant of `rec` (see the module doc).
pub fn replay(rec: &Recording, opts: &ReplayOptions) -> Result<ReplayReport, RecordError> {
    if !(opts.speed.is_finite() && opts.speed > 0.0) {
        return Err(RecordError::Content {
            path: rec.path.clone(),
            message: format!("--speed must be a finite number > 0, got {}", opts.speed),
        });
    }
    let mut samples: Vec<JointState> = rec.joint_states.iter().map(|s| s.msg).collect();
    samples.sort_by_key(|j| j.header.seq);
    samples.dedup_by_key(|j| j.header.seq);
    let force: BTreeMap<u64, ForceSensor> = rec
        .force
        .iter()
        .map(|s| (s.msg.header.seq, s.msg))
        .collect();
    if samples.is_empty() {
        return Err(RecordError::Content {
            path: rec.path.clone(),
            message: "no joint states recorded: nothing to replay".into(),
        });
    }

    let names = ServiceNames::new(&opts.root);
    let node = create_node(
        &format!("hfpc-replay-{}", std::process::id()),
        opts.prefix.as_deref(),
    )
    .map_err(bus)?;
    let js_service = open_latest::<JointState>(&node, &names.joint_state()).map_err(bus)?;
    let fs_service = open_latest::<ForceSensor>(&node, &names.force_sensor()).map_err(bus)?;
    let js_event = open_event(&node, &names.joint_state()).map_err(bus)?;
    let cmd_service = open_latest::<MotorCommand>(&node, &names.motor_command()).map_err(bus)?;
    let cmd_event = open_event(&node, &names.motor_command()).map_err(bus)?;
    let js_pub = create_publisher(&js_service, Role::Plant).map_err(bus)?;
    let fs_pub = create_publisher(&fs_service, Role::Plant).map_err(bus)?;
    let notifier = create_notifier(&js_event).map_err(bus)?;
    let cmd_sub = create_subscriber_with_buffer(&cmd_service, 64).map_err(bus)?;
    let cmd_listener = hfpc_bus::create_listener(&cmd_event).map_err(bus)?;

    let mut report = ReplayReport::default();
    if let Some(limit) = opts.wait_for_controller {
        let start = monotonic_ns();
        while cmd_service.dynamic_config().number_of_publishers() == 0 {
            if signals::termination_requested() {
                report.interrupted = true;
                return Ok(report);
            }
            if monotonic_ns() - start > limit.as_nanos() as u64 {
                return Err(RecordError::Content {
                    path: rec.path.clone(),
                    message: format!(
                        "no controller (publisher of `{}`) appeared within {limit:?}; start it first or pass --no-wait",
                        names.motor_command()
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    let start_ns = monotonic_ns() + 5_000_000;
    let stamp0 = samples[0].header.stamp_ns;
    let period_ns = match samples.get(1) {
        Some(s1) => s1.header.stamp_ns.saturating_sub(stamp0).max(1),
        None => 1_000_000,
    };
    let scaled = |d: u64| (d as f64 / opts.speed).round() as u64;
    let mut newest_answer = 0_u64;
    for js in &samples {
        if signals::termination_requested() {
            report.interrupted = true;
            break;
        }
        let seq = js.header.seq;
        let Some(fs) = force.get(&seq) else {
            report.skipped_without_force += 1;
            continue;
        };
        let mut js = *js;
        let mut fs = *fs;
        let deadline = if opts.lockstep {
            monotonic_ns()
        } else {
            let d = start_ns + scaled(js.header.stamp_ns.saturating_sub(stamp0));
            sleep_until_ns(d);
            let late = monotonic_ns().saturating_sub(d);
            report.max_lateness_ns = report.max_lateness_ns.max(late);
            if late > scaled(period_ns) {
                report.late += 1;
            }
            d
        };
        let now = monotonic_ns();
        for h in [&mut js.header, &mut fs.header] {
            h.stamp_ns = deadline;
            h.sent_ns = now;
        }
        publish(&fs_pub, fs).map_err(bus)?;
        publish(&js_pub, js).map_err(bus)?;
        notify(&notifier).map_err(bus)?;
        report.samples += 1;
        // Commands: counted always; awaited in lockstep.
        let wait_start = monotonic_ns();
        loop {
            while let Some(c) = take_next(&cmd_sub).map_err(bus)? {
                report.commands_seen += 1;
                newest_answer = newest_answer.max(c.answers_seq);
            }
            if !opts.lockstep || newest_answer >= seq || signals::termination_requested() {
                break;
            }
            if monotonic_ns() - wait_start > opts.command_timeout.as_nanos() as u64 {
                return Err(RecordError::Content {
                    path: rec.path.clone(),
                    message: format!(
                        "lockstep replay: no command answering sample seq {seq} within {:?}",
                        opts.command_timeout
                    ),
                });
            }
            wait_event(&cmd_listener, Duration::from_millis(50)).map_err(bus)?;
        }
    }
    // Commands answering the last samples.
    let end = monotonic_ns() + 20_000_000;
    while monotonic_ns() < end {
        while let Some(c) = take_next(&cmd_sub).map_err(bus)? {
            report.commands_seen += 1;
            newest_answer = newest_answer.max(c.answers_seq);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    report.wall_s = monotonic_ns().saturating_sub(start_ns) as f64 * 1e-9;
    Ok(report)
}
