//! Recording, plotting and replaying a deployment, with real processes. Every test
//! runs in its own iceoryx2 prefix; the MCAP files are read back with the Rust `mcap` crate
//! and with the official Python reader (where its package is missing the check says so and is
//! left out, except under CI, where that fails).

mod common;

use common::*;
use hfpc_bus::Role;
use hfpc_bus::{
    AdaptationSignals, ForceSensor, JointState, MotorCommand, NodeDiagnostics, ParameterEstimate,
};
use hfpc_record::{BusMessage, MessageKind, Recording, META_CONFIG, META_RECORDING, META_SUMMARY};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

fn read_json(p: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap()
}

/// `hfpc run --mode lockstep --record` into `dir`; returns the MCAP path.
fn lockstep_run(prefix: &str, dir: &Path, duration: &str, extra: &[&str]) -> std::path::PathBuf {
    let mcap = dir.join("run.mcap");
    let r = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
        .args(["--duration", duration, "--set"])
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .args(extra)
        .arg("--out")
        .arg(dir.join("run"))
        .arg("--record")
        .arg(&mcap)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    mcap
}

fn topic(kind: &str) -> String {
    format!("{ROOT}/{kind}")
}

/// Expected message counts of a lockstep run of `samples` samples (diagnostics: as recorded,
/// checked separately).
fn data_counts(samples: u64) -> BTreeMap<String, u64> {
    let mut m = BTreeMap::new();
    for k in [
        "joint_state",
        "force_sensor",
        "motor_command",
        "adaptation_signals",
    ] {
        m.insert(topic(k), samples);
    }
    // π̂(0) and one estimate per sample.
    m.insert(topic("parameter_estimate"), samples + 1);
    m
}

fn bus_channels(rec: &Recording) -> Vec<&hfpc_record::ChannelInfo> {
    rec.channels
        .iter()
        .filter(|c| !c.topic.contains("/foxglove/"))
        .collect()
}

fn assert_complete(rec: &Recording, samples: u64) {
    // Channels and schemas.
    // The bus channels; the viewer's `<root>/foxglove/*` channels are checked by
    // tests/viewer.rs.
    let bus = bus_channels(rec);
    assert_eq!(bus.len(), 8, "{:?}", rec.channels);
    for c in &bus {
        assert_eq!(c.message_encoding, "json", "{}", c.topic);
        assert_eq!(c.schema_encoding, "jsonschema", "{}", c.topic);
        let kind = MessageKind::from_type_name(&c.schema_name)
            .unwrap_or_else(|| panic!("{}: schema {}", c.topic, c.schema_name));
        assert!(c.topic.starts_with(ROOT), "{}", c.topic);
        if kind == MessageKind::NodeDiagnostics {
            assert!(c.messages >= 3, "{}: {} diagnostics", c.topic, c.messages);
        }
    }
    for (t, n) in data_counts(samples) {
        assert_eq!(rec.channel(&t).map(|c| c.messages), Some(n), "{t}");
    }
    // Every sequence number, in order, once.
    let seqs = |v: Vec<u64>| v == (1..=samples).collect::<Vec<_>>();
    assert!(seqs(
        rec.joint_states.iter().map(|s| s.msg.header.seq).collect()
    ));
    assert!(seqs(rec.force.iter().map(|s| s.msg.header.seq).collect()));
    assert!(seqs(
        rec.commands.iter().map(|s| s.msg.answers_seq).collect()
    ));
    assert!(seqs(
        rec.signals.iter().map(|s| s.msg.answers_seq).collect()
    ));
    let est: Vec<u64> = rec.estimates.iter().map(|s| s.msg.answers_seq).collect();
    assert_eq!(est, (0..=samples).collect::<Vec<_>>());
    for role in Role::ALL {
        assert!(rec.diagnostics_of(role).count() >= 3, "{role:?}");
    }
    // MCAP times: publish = the message stamp; log = receive time, after publication.
    for s in &rec.joint_states {
        assert_eq!(s.publish_time_ns, s.msg.header.stamp_ns);
        assert!(s.log_time_ns >= s.msg.header.sent_ns);
    }
    // The recorder's own accounting, stored in the file.
    let summary = &rec.metadata[META_SUMMARY];
    assert_eq!(summary["missing"], "0");
    for c in &bus {
        let s: serde_json::Value = serde_json::from_str(&summary[&c.topic]).unwrap();
        assert_eq!(s["missing"], 0, "{}", c.topic);
        assert_eq!(s["gaps"], 0, "{}", c.topic);
        assert_eq!(s["missed_before_first"], 0, "{}", c.topic);
        assert_eq!(s["out_of_order"], 0, "{}", c.topic);
        assert_eq!(s["received"], c.messages, "{}", c.topic);
    }
    assert!(rec.metadata.contains_key(META_RECORDING));
    assert_eq!(rec.metadata[META_CONFIG]["mode"], "lockstep");
}

/// Every message of `file` as the Rust side reads it — the `mcap` crate and the hfpc codec
/// (decoded, then encoded again) — per topic in file order: what the Python reader's values
/// are compared with.
fn rust_view(file: &Path) -> BTreeMap<String, Vec<serde_json::Value>> {
    fn reencode<T: BusMessage>(data: &[u8]) -> serde_json::Value {
        let mut out = Vec::new();
        T::decode_json(data).unwrap().encode_json(&mut out);
        serde_json::from_slice(&out).unwrap()
    }
    let buf = std::fs::read(file).unwrap();
    let mut view: BTreeMap<String, Vec<serde_json::Value>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        let name = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.as_str())
            .unwrap_or("");
        let v = match MessageKind::from_type_name(name) {
            Some(MessageKind::JointState) => reencode::<JointState>(&m.data),
            Some(MessageKind::ForceSensor) => reencode::<ForceSensor>(&m.data),
            Some(MessageKind::MotorCommand) => reencode::<MotorCommand>(&m.data),
            Some(MessageKind::AdaptationSignals) => reencode::<AdaptationSignals>(&m.data),
            Some(MessageKind::ParameterEstimate) => reencode::<ParameterEstimate>(&m.data),
            Some(MessageKind::NodeDiagnostics) => reencode::<NodeDiagnostics>(&m.data),
            None if m.channel.topic.contains("/foxglove/") => continue,
            None => panic!("{}: no hfpc type {name}", m.channel.topic),
        };
        view.entry(m.channel.topic.clone()).or_default().push(v);
    }
    view
}

/// The official Python reader on `file`: channels, schemas, every `validate_every`-th message
/// against its JSON Schema, counts, sequence order (`contiguous` topics run 1..n), and, with
/// `compare_values`, every message equal to the Rust reader's.
fn python_check(
    file: &Path,
    rec: &Recording,
    contiguous: &[String],
    compare_values: bool,
    validate_every: usize,
) {
    if !python_has(
        "Python MCAP check",
        "mcap.reader, jsonschema, hfpc_contract",
        &format!("pip install mcap==1.6.0 jsonschema==4.26.0; {PIP_CONTRACT}"),
    ) {
        return;
    }
    let expect: BTreeMap<&str, u64> = bus_channels(rec)
        .iter()
        .map(|c| (c.topic.as_str(), c.messages))
        .collect();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/mcap_check.py");
    let mut cmd = Command::new("python3");
    cmd.arg(script)
        .arg("--file")
        .arg(file)
        .arg("--expect")
        .arg(serde_json::to_string(&expect).unwrap())
        .arg("--contiguous")
        .arg(contiguous.join(","))
        .arg("--validate-every")
        .arg(validate_every.to_string());
    let values = file.with_extension("rust_view.json");
    if compare_values {
        std::fs::write(&values, serde_json::to_vec(&rust_view(file)).unwrap()).unwrap();
        cmd.arg("--values").arg(&values);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprint!("{}", String::from_utf8_lossy(&out.stdout));
}

#[test]
fn lockstep_run_is_recorded_completely_and_plots_from_the_recording() {
    let _host = busy_host();
    let prefix = unique_prefix("rec");
    let dir = tmp_dir("rec");
    let mcap = lockstep_run(&prefix, &dir, "0.4", &[]);
    let rec = Recording::read(&mcap).unwrap();
    assert_complete(&rec, 401);
    let report = read_json(&dir.join("run/recording.json"));
    assert_eq!(report["missing"], 0);
    assert_eq!(
        report["messages"].as_u64(),
        Some(bus_channels(&rec).iter().map(|c| c.messages).sum())
    );
    python_check(
        &mcap,
        &rec,
        &["joint_state", "force_sensor", "motor_command"].map(topic),
        true,
        1,
    );

    // The table rebuilt from the bus messages is the controller's own telemetry, exactly.
    let plots = dir.join("plot");
    let p = Command::new(hfpc())
        .arg("plot")
        .arg(&mcap)
        .arg("--out")
        .arg(&plots)
        .output()
        .unwrap();
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let a = std::fs::read_to_string(plots.join("telemetry.csv")).unwrap();
    let b = std::fs::read_to_string(dir.join("run/telemetry.csv")).unwrap();
    assert_eq!(
        a, b,
        "telemetry from the MCAP differs from the controller's"
    );
    let mut run_summary = read_json(&dir.join("run/summary.json"));
    if let serde_json::Value::Object(o) = &mut run_summary {
        // Keys only a run knows (its mode, the services' timing, the effective delay, the
        // safety limits it ran with, whether it was interrupted).
        o.remove("mode");
        o.remove("interrupted");
        o.remove("timing");
        o.remove("actuation_delay_s");
        o.remove("limits");
    }
    let plot_summary = read_json(&plots.join("summary.json"));
    let diff = json_diff(&plot_summary, &run_summary, 0.0, "");
    assert!(diff.is_empty(), "{diff:?}");
    assert_eq!(plot_summary["recording"]["table"]["rows"], 401);
    for f in [
        "path_3d.png",
        "positions.png",
        "tracking_error.png",
        "params.png",
        "force.png",
        "currents.png",
        "voltages.png",
        "timing.png",
    ] {
        let len = std::fs::metadata(plots.join(f))
            .map(|m| m.len())
            .unwrap_or(0);
        assert!(len > 10_000, "{f}: {len} bytes");
    }
    let (services, nodes) = leftovers(&prefix);
    assert!(services.is_empty() && nodes == 0, "{services:?} {nodes}");
    assert_only_global_mgmt_left(&prefix);
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sixty_second_lockstep_run_at_1khz_records_every_sample() {
    let _host = busy_host();
    let prefix = unique_prefix("rec60");
    let dir = tmp_dir("rec60");
    let mcap = lockstep_run(&prefix, &dir, "60", &[]);
    let rec = Recording::read(&mcap).unwrap();
    assert_complete(&rec, 60_001);
    // The summary section's statistics agree with what was read.
    let buf = std::fs::read(&mcap).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    let stats = summary.stats.unwrap();
    assert_eq!(
        stats.message_count,
        rec.channels.iter().map(|c| c.messages).sum::<u64>()
    );
    for c in &rec.channels {
        assert_eq!(stats.channel_message_counts.get(&c.id), Some(&c.messages));
    }
    // The Python reader on the long recording too: counts, order, and a schema check of one
    // message in 101 (all of them would take longer than the run).
    python_check(
        &mcap,
        &rec,
        &["joint_state", "force_sensor", "motor_command"].map(topic),
        false,
        101,
    );
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Record a lockstep run of the `known` controller, replay its plant (lockstep replay) against
/// a fresh real-time controller of the same kind while a standalone `hfpc record` listens:
/// the new controller answers every replayed sample with the recorded voltages, bit for bit.
#[test]
fn replayed_plant_drives_a_new_controller_to_the_recorded_commands() {
    // A real-time controller answers the replayed samples.
    let _host = realtime_host();
    let prefix = unique_prefix("rpl");
    let dir = tmp_dir("rpl");
    // Both controllers compensate the same actuation delay: the lockstep recording latches at
    // d like a real-time run (d = 0.8 ms).
    let known = [
        "--set",
        "controller.kind=known",
        "--set",
        "plant.actuation_delay_s=0.0008",
        "--set",
        "runtime.realtime_actuation_delay_s=0.0008",
    ];
    let original = Recording::read(&lockstep_run(&prefix, &dir, "0.2", &known)).unwrap();
    assert_eq!(original.joint_states.len(), 201);

    let prefix2 = unique_prefix("rpl2");
    let set_prefix = format!("runtime.iceoryx2_prefix={prefix2}");
    let replayed = dir.join("replayed.mcap");
    let mut guard = Guard(Vec::new());
    guard.0.push(
        Command::new(hfpc())
            .args(["record", "--config", CONFIG, "--set", &set_prefix])
            .arg("--out")
            .arg(&replayed)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // The replayed samples carry the recording's stamps, seconds old by now: the controller's
    // stale-input stop (an age limit on the host's clock) is not what this test is about.
    let mut controller_args = known.to_vec();
    controller_args.extend(["--set", "safety.max_input_age_s=inf"]);
    guard.0.push(spawn(
        Role::Controller,
        &prefix2,
        "realtime",
        10.0,
        &controller_args,
    ));
    let mut watcher = Watcher::new(&prefix2);
    watcher.wait_for(Role::Controller, Duration::from_secs(30), |_| true);
    let r = Command::new(hfpc())
        .arg("replay")
        .arg(dir.join("run.mcap"))
        .args(["--lockstep", "--set", &set_prefix])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let report: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(report["samples"], 201, "{report}");
    assert!(report["commands_seen"].as_u64() >= Some(201), "{report}");

    // The controller's last diagnostics and its log, for the failure message below.
    std::thread::sleep(Duration::from_millis(200));
    watcher.poll();
    let controller_diag = watcher.get(Role::Controller);
    sigterm(&guard.0[1]);
    assert!(wait_exit(&mut guard.0[1], Duration::from_secs(5)).success());
    let mut controller_log = String::new();
    if let Some(mut e) = guard.0[1].stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut controller_log);
    }
    signal(&guard.0[0], libc::SIGINT);
    assert!(wait_exit(&mut guard.0[0], Duration::from_secs(10)).success());

    let new = Recording::read(&replayed).unwrap();
    // The replayed plant: the recorded samples, same seq and values.
    assert_eq!(new.joint_states.len(), 201);
    for (a, b) in new.joint_states.iter().zip(&original.joint_states) {
        assert_eq!(a.msg.header.seq, b.msg.header.seq);
        assert_eq!(a.msg.header.sim_time_s, b.msg.header.sim_time_s);
        assert_eq!(
            (a.msg.q, a.msg.qd, a.msg.current_a),
            (b.msg.q, b.msg.qd, b.msg.current_a)
        );
    }
    // The new controller's commands equal the recorded ones.
    let recorded: BTreeMap<u64, [f64; 8]> = original
        .commands
        .iter()
        .map(|c| (c.msg.answers_seq, c.msg.voltage_v))
        .collect();
    let answered: BTreeMap<u64, [f64; 8]> = new
        .commands
        .iter()
        .map(|c| (c.msg.answers_seq, c.msg.voltage_v))
        .collect();
    assert!(
        answered == recorded,
        "the new controller's commands differ from the recorded ones; its diagnostics: \
         {controller_diag:?}\nits log:\n{controller_log}"
    );
    let summary = &new.metadata[META_SUMMARY];
    assert_eq!(summary["missing"], "0");
    remove_prefix_files(&prefix);
    remove_prefix_files(&prefix2);
    let _ = std::fs::remove_dir_all(&dir);
}
