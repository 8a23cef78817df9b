//! `hfpc bench viewer`: the controller's sample→command latency with and without a connected
//! Foxglove viewer, in one real-time run, interleaved.
//!
//! One `hfpc run --mode realtime` deployment; this process subscribes to its joint states and
//! motor commands (queues of 1024, the same in both arms) and takes, per command, the
//! latency `command.sent_ns − sample.stamp_ns` of the sample it answers. The run is cut into
//! windows in the order A B B A A B B A …: in A a viewer (`hfpc_view::Viewer`, a thread of this
//! non-real-time process, as in `hfpc run --foxglove`) serves a real WebSocket client subscribed
//! to every channel; in B there is neither. The first `settle` seconds of each window are left
//! out of both arms (starting and stopping the viewer's subscribers). Figures: each arm's
//! p50/p99/p99.9/max and the ratio of the viewer's p99 to the baseline's.

use hfpc_bench::{exe, ratio, unique_prefix, us, BenchError, Common, Dist, Machine, Report};
use hfpc_bus::{
    create_node, create_subscriber_with_buffer, open_latest, JointState, MotorCommand,
    ServiceNames, RECORDER_BUFFER_DEPTH,
};
use hfpc_rt::{monotonic_ns, LatencyHistogram};
use hfpc_view::client::Client;
use hfpc_view::{LogClock, SceneRates, SceneStream, Viewer, ViewerOptions};
use std::process::{Command, Stdio};
use std::time::Duration;

/// What to run.
#[derive(Debug, Clone)]
pub struct ViewerSpec {
    /// Run length (s).
    pub duration_s: f64,
    /// Window length (s).
    pub window_s: f64,
    /// Left out at the start of every window (s).
    pub settle_s: f64,
}

/// Samples whose stamp is remembered to match commands to (a power of two).
const RING: usize = 8192;

struct Arm {
    hist: LatencyHistogram,
    windows: u32,
}

fn viewer_on(cfg: &hfpc_config::Config) -> Result<(Viewer, Client), BenchError> {
    let opts = ViewerOptions::new(
        &cfg.runtime.service_root,
        cfg.runtime.iceoryx2_prefix.as_deref(),
        LogClock::Wall,
    )
    .with_addr("127.0.0.1:0")
    .map_err(|e| BenchError::Config(e.to_string()))?;
    let scene = SceneStream::from_config(cfg, SceneRates::default())
        .map_err(|e| BenchError::Config(e.to_string()))?;
    let v = Viewer::start(opts, scene).map_err(|e| BenchError::Child(e.to_string()))?;
    let c = Client::connect(v.port()).map_err(|e| BenchError::Child(e.to_string()))?;
    if !v.wait_for_subscriber(Duration::from_secs(5)) {
        return Err(BenchError::Child(
            "the benchmark's client did not subscribe within 5 s".into(),
        ));
    }
    Ok((v, c))
}

/// Run the benchmark.
pub fn run(c: &Common, spec: &ViewerSpec) -> Result<Report, BenchError> {
    let mut machine = Machine::start();
    let prefix = unique_prefix("view");
    // The real-time benchmarks' relaxed stall limits (a host stall must not end the run
    // without a report), and the tracking and contact stops too: a stall of the shared host
    // trips them and zeroes the output, and this benchmark compares latencies, not safety.
    // The user's `--set` come after them; enough laps to fill the run.
    let mut sets: Vec<String> = hfpc_bench::deploy::RELAXED_LIMITS
        .iter()
        .map(|s| s.to_string())
        .chain([
            "safety.max_tracking_error_m=inf".to_string(),
            "safety.max_contact_loss_s=inf".to_string(),
        ])
        .collect();
    sets.extend(c.sets.iter().cloned());
    let base = hfpc_config::Config::load(&c.config, &sets)
        .map_err(|e| BenchError::Config(e.to_string()))?;
    if !c
        .sets
        .iter()
        .any(|s| s.trim_start().starts_with("task.laps"))
    {
        let laps = hfpc_bench::realtime::laps_to_fill(&base.task, spec.duration_s)?;
        sets.push(format!("task.laps={laps}"));
    }
    sets.push(format!("runtime.iceoryx2_prefix={prefix}"));
    let cfg = hfpc_config::Config::load(&c.config, &sets)
        .map_err(|e| BenchError::Config(e.to_string()))?;
    let names = ServiceNames::new(&cfg.runtime.service_root);
    let node = create_node(
        &format!("hfpc-bench-view-{}", std::process::id()),
        Some(&prefix),
    )?;
    let js_service = open_latest::<JointState>(&node, &names.joint_state())?;
    let cmd_service = open_latest::<MotorCommand>(&node, &names.motor_command())?;
    let js_sub = create_subscriber_with_buffer(&js_service, RECORDER_BUFFER_DEPTH)?;
    let cmd_sub = create_subscriber_with_buffer(&cmd_service, RECORDER_BUFFER_DEPTH)?;

    let out = c.work_dir.join("viewer-run");
    let mut cmd = Command::new(exe()?);
    cmd.arg("run")
        .arg("--config")
        .arg(&c.config)
        .args(["--mode", "realtime", "--quiet", "--duration"])
        .arg(spec.duration_s.to_string());
    for s in &sets {
        cmd.arg("--set").arg(s);
    }
    let mut child = cmd
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| BenchError::Child(format!("hfpc run: {e}")))?;

    let mut stamps = vec![(0_u64, 0_u64); RING];
    let mut arms = [
        Arm {
            hist: LatencyHistogram::new(),
            windows: 0,
        },
        Arm {
            hist: LatencyHistogram::new(),
            windows: 0,
        },
    ];
    let mut unmatched = 0_u64;
    let mut commands: Vec<MotorCommand> = Vec::with_capacity(RECORDER_BUFFER_DEPTH);
    let mut client_messages = 0_u64;
    let mut client_bytes = 0_u64;
    let mut viewer: Option<(Viewer, Client)> = None;
    let window_ns = (spec.window_s * 1e9) as u64;
    let settle_ns = (spec.settle_s * 1e9) as u64;
    let mut window = 0_u64;
    let mut started = false;
    let mut window_start = 0_u64;
    let status = loop {
        if let Some(s) = child
            .try_wait()
            .map_err(|e| BenchError::Child(e.to_string()))?
        {
            break s;
        }
        // Commands first, then samples: a command seen here answers a sample published
        // before it, so that sample is in the ring once the samples are drained.
        commands.clear();
        while let Ok(Some(s)) = cmd_sub.receive() {
            commands.push(*s.payload());
        }
        while let Ok(Some(s)) = js_sub.receive() {
            let m = *s.payload();
            stamps[(m.header.seq as usize) & (RING - 1)] = (m.header.seq, m.header.stamp_ns);
            started = true;
        }
        let now = monotonic_ns();
        if started && (window_start == 0 || now - window_start >= window_ns) {
            // A B B A: arm 0 (viewer) in windows 0, 3, 4, 7, …
            let with = matches!(window % 4, 0 | 3);
            match (&viewer, with) {
                (None, true) => viewer = Some(viewer_on(&cfg)?),
                (Some(_), false) => {
                    if let Some((v, cl)) = viewer.take() {
                        let counts = cl.close().map_err(|e| BenchError::Child(e.to_string()))?;
                        client_messages += counts.messages;
                        client_bytes += counts.bytes;
                        v.stop().map_err(|e| BenchError::Child(e.to_string()))?;
                    }
                }
                _ => {}
            }
            arms[usize::from(!with)].windows += 1;
            window += 1;
            window_start = monotonic_ns();
        }
        let arm = usize::from(viewer.is_none());
        let counting = started && monotonic_ns() - window_start >= settle_ns;
        for m in &commands {
            let (seq, stamp) = stamps[(m.answers_seq as usize) & (RING - 1)];
            if seq != m.answers_seq || m.answers_seq == 0 {
                unmatched += 1;
                continue;
            }
            if counting {
                arms[arm]
                    .hist
                    .record(m.header.sent_ns.saturating_sub(stamp));
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    };
    if let Some((v, cl)) = viewer.take() {
        if let Ok(counts) = cl.close() {
            client_messages += counts.messages;
            client_bytes += counts.bytes;
        }
        let _ = v.stop();
    }
    machine.finish();
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read as _;
        let _ = e.read_to_string(&mut stderr);
    }
    // What the run latched, if anything (exit code 4), from its summary.
    let fault = hfpc_bench::read_json(&out.join("summary.json"))
        .map(|v| v["fault"].clone())
        .unwrap_or(serde_json::Value::Null);
    let with = Dist::of(&arms[0].hist);
    let without = Dist::of(&arms[1].hist);
    let r = ratio(with.p99 as f64, without.p99 as f64);
    let json = serde_json::json!({
        "bench": "viewer",
        "quick": c.quick,
        "duration_s": spec.duration_s,
        "window_s": spec.window_s,
        "settle_s": spec.settle_s,
        "run_exit_code": status.code(),
        "sets": sets,
        "run_fault": fault,
        "run_stderr_tail": stderr.lines().rev().take(5).collect::<Vec<_>>(),
        "with_viewer": {"sample_to_command_ns": with, "windows": arms[0].windows},
        "without_viewer": {"sample_to_command_ns": without, "windows": arms[1].windows},
        "p99_ratio_with_over_without": r,
        "unmatched_commands": unmatched,
        "client": {"messages": client_messages, "bytes": client_bytes},
        "machine": machine,
    });
    let mut text = format!(
        "hfpc bench viewer: controller sample→command, one {:.0} s real-time run, {:.1} s windows A B B A \
         (first {:.2} s of each left out)\n",
        spec.duration_s, spec.window_s, spec.settle_s
    );
    text.push_str(&format!(
        "{:<34} {:>8} {:>9} {:>9} {:>9} {:>9}\n",
        "arm", "count", "p50", "p99", "p99.9", "max"
    ));
    for (name, d, w) in [
        ("with a connected viewer", with, arms[0].windows),
        ("without (baseline)", without, arms[1].windows),
    ] {
        text.push_str(&format!(
            "{:<34} {:>8} {:>9} {:>9} {:>9} {:>9}\n",
            format!("{name} ({w} windows)"),
            d.count,
            us(d.p50 as f64),
            us(d.p99 as f64),
            us(d.p999 as f64),
            us(d.max as f64)
        ));
    }
    text.push_str(&format!(
        "p99 with / without: {}; the client received {} messages ({:.1} MB); run exit code {:?}; {} commands unmatched\n{}\n",
        hfpc_bench::fmt_ratio(r),
        client_messages,
        client_bytes as f64 / 1e6,
        status.code(),
        unmatched,
        machine.line()
    ));
    if !status.success() {
        text.push_str(&format!("hfpc run: fault {fault}\n{stderr}\n"));
    }
    Ok(Report { json, text })
}
