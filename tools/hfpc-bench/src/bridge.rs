//! `hfpc bench bridge`: N lockstep robots, each on its own iceoryx2 prefix and service root with
//! its own bridge session (`hfpc_bridge::Exporter`), bridged over loopback TCP to one monitor
//! session that imports them all (`hfpc_bridge::Importer`, each robot under
//! `monitor/<robot root>`), for N = 1, 4, 16.
//!
//! Measured at the monitor, on the joint states of every robot read from the monitor's own
//! bus (a subscriber per imported root): messages per second over the run and the latency
//! bus → bridge → Zenoh → bridge → bus (monitor `CLOCK_MONOTONIC` at receipt − the plant's
//! `header.sent_ns`, one host, one clock), plus every message the bridge carried (all
//! services) and the joint states lost.
//!
//! Baseline of the same run, shaped like it: N Zenoh sessions connected to one subscriber
//! session over loopback, each putting the same number of joint states (the JSON of the
//! codec, stamped at the put) at the rate the bridged run delivered per robot; latency put →
//! received. The ratio bridge ÷ bare shows what the two iceoryx2 legs, the polling and the
//! two bridge hops add to a bare Zenoh publish → subscribe.

use crate::{exe, unique_prefix, BenchError, Common, Dist, Machine, Report};
use hfpc_bridge::{open_session, BridgeOptions, Exporter, Importer};
use hfpc_bus::{
    create_node, create_subscriber_with_buffer, open_latest, take_next, JointState, ServiceNames,
    RECORDER_BUFFER_DEPTH,
};
use hfpc_msgs::codec::BusMessage;
use hfpc_rt::{monotonic_ns, LatencyHistogram};
use serde::Serialize;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use zenoh::handlers::FifoChannel;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// What to run.
#[derive(Debug, Clone)]
pub struct BridgeSpec {
    /// Robot counts.
    pub robots: Vec<usize>,
    /// Simulated seconds of each robot's lockstep run.
    pub duration_s: f64,
}

/// One row: N robots through the bridge and bare Zenoh.
#[derive(Debug, Clone, Serialize)]
pub struct BridgeRow {
    /// Robots.
    pub robots: usize,
    /// Joint states expected at the monitor (N × samples).
    pub expected: u64,
    /// Joint states received at the monitor through the bridge.
    pub received: u64,
    /// Messages of every service the monitor's importers published.
    pub carried_all: u64,
    /// Wall time from the first robot's start to the last joint state received (s).
    pub window_s: f64,
    /// Joint states per second through the bridge.
    pub bridge_msgs_per_s: f64,
    /// Every carried message per second.
    pub bridge_all_msgs_per_s: f64,
    /// Joint-state latency through the bridge.
    pub bridge_latency_ns: Dist,
    /// Bare Zenoh: joint states received of those put.
    pub bare_received: u64,
    /// Bare Zenoh: joint states per second (paced at the bridged run's rate).
    pub bare_msgs_per_s: f64,
    /// Bare Zenoh latency.
    pub bare_latency_ns: Dist,
    /// Bridge ÷ bare at p50.
    pub p50_ratio: f64,
    /// Bridge ÷ bare at p99.
    pub p99_ratio: f64,
    /// Robot runs that failed (counted, not hidden).
    pub failed_runs: usize,
}

fn endpoint() -> Result<String, BenchError> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| BenchError::Io(format!("free port: {e}")))?
        .port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

fn zerr(e: impl std::fmt::Display) -> BenchError {
    BenchError::Child(format!("zenoh: {e}"))
}

/// Collect the joint states of `roots` on the monitor's bus: count and latency.
fn monitor_thread(
    prefix: String,
    roots: Vec<String>,
    stop: Arc<AtomicBool>,
    last_ns: Arc<AtomicU64>,
    ready: std::sync::mpsc::Sender<Result<(), String>>,
) -> std::thread::JoinHandle<(u64, LatencyHistogram)> {
    std::thread::spawn(move || {
        let mut h = LatencyHistogram::new();
        let mut n = 0u64;
        let opened = (|| {
            let node = create_node("hfpc-bench-monitor", Some(&prefix))?;
            let mut subs = Vec::new();
            for r in &roots {
                let s = open_latest::<JointState>(&node, &ServiceNames::new(r).joint_state())?;
                let sub = create_subscriber_with_buffer(&s, RECORDER_BUFFER_DEPTH)?;
                subs.push((s, sub));
            }
            Ok::<_, hfpc_bus::BusError>((node, subs))
        })();
        let (_node, subs) = match opened {
            Ok(x) => {
                let _ = ready.send(Ok(()));
                x
            }
            Err(e) => {
                let _ = ready.send(Err(e.to_string()));
                return (0, h);
            }
        };
        while !stop.load(Ordering::Relaxed) {
            let mut got = false;
            for (_, sub) in &subs {
                while let Ok(Some(m)) = take_next(sub) {
                    let now = monotonic_ns();
                    h.record(now.saturating_sub(m.header.sent_ns));
                    n += 1;
                    last_ns.store(now, Ordering::Relaxed);
                    got = true;
                }
            }
            if !got {
                std::thread::sleep(Duration::from_micros(100));
            }
        }
        (n, h)
    })
}

fn bridged(c: &Common, spec: &BridgeSpec, n: usize) -> Result<BridgeRow, BenchError> {
    let samples = (spec.duration_s / 1e-3).round() as u64 + 1;
    let monitor_prefix = unique_prefix("brmon");
    let ep = endpoint()?;
    let base = BridgeOptions::default();
    let mon_opts = BridgeOptions {
        listen: vec![ep.clone()],
        ..base.clone()
    };
    let robot_opts = BridgeOptions {
        connect: vec![ep.clone()],
        ..base.clone()
    };
    let monitor = open_session(&mon_opts).map_err(|e| BenchError::Child(e.to_string()))?;
    let robots: Vec<(String, String)> = (0..n)
        .map(|i| (unique_prefix(&format!("brr{i}")), format!("hfpc/robot{i}")))
        .collect();
    let local_roots: Vec<String> = robots.iter().map(|(_, r)| format!("monitor/{r}")).collect();
    let mut importers = Vec::new();
    for ((_, root), local) in robots.iter().zip(&local_roots) {
        importers.push(
            Importer::start(&monitor, root, local, Some(&monitor_prefix), &mon_opts)
                .map_err(|e| BenchError::Child(e.to_string()))?,
        );
    }
    let (stop, last_ns) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(0)),
    );
    let (tx, rx) = std::sync::mpsc::channel();
    let mon = monitor_thread(
        monitor_prefix.clone(),
        local_roots.clone(),
        stop.clone(),
        last_ns.clone(),
        tx,
    );
    rx.recv()
        .map_err(|e| BenchError::Child(e.to_string()))?
        .map_err(BenchError::Child)?;
    let mut exporters = Vec::new();
    let mut sessions = Vec::new();
    for (prefix, root) in &robots {
        let s = open_session(&robot_opts).map_err(|e| BenchError::Child(e.to_string()))?;
        exporters.push(
            Exporter::start(&s, root, Some(prefix), &robot_opts)
                .map_err(|e| BenchError::Child(e.to_string()))?,
        );
        sessions.push(s);
    }
    let start_ns = monotonic_ns();
    let mut children = Vec::new();
    for (i, (prefix, root)) in robots.iter().enumerate() {
        let mut cmd = Command::new(exe()?);
        cmd.arg("run").arg("--config").arg(&c.config);
        for s in &c.sets {
            cmd.arg("--set").arg(s);
        }
        cmd.args(["--mode", "lockstep", "--quiet", "--duration"])
            .arg(spec.duration_s.to_string())
            .arg("--set")
            .arg(format!("runtime.iceoryx2_prefix={prefix}"))
            .arg("--set")
            .arg(format!("runtime.service_root={root}"))
            .arg("--out")
            .arg(c.work_dir.join(format!("bridge-n{n}-r{i}")))
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        children.push(
            cmd.spawn()
                .map_err(|e| BenchError::Child(format!("hfpc run: {e}")))?,
        );
    }
    let mut failed = 0;
    for mut ch in children {
        match ch.wait() {
            Ok(s) if s.success() => {}
            _ => failed += 1,
        }
    }
    // Drain: wait until the monitor has everything, or nothing arrived for 2 s.
    let expected = samples * n as u64;
    let drain_start = monotonic_ns();
    loop {
        std::thread::sleep(Duration::from_millis(20));
        let carried: u64 = importers
            .iter()
            .map(|i| {
                i.report()
                    .published
                    .iter()
                    .filter(|(k, _)| k.ends_with("/joint_state"))
                    .map(|(_, v)| *v)
                    .sum::<u64>()
            })
            .sum();
        let quiet = monotonic_ns().saturating_sub(last_ns.load(Ordering::Relaxed).max(drain_start));
        if carried >= expected && quiet > 50_000_000 || quiet > 2_000_000_000 {
            break;
        }
    }
    stop.store(true, Ordering::Relaxed);
    let (received, hist) = mon
        .join()
        .map_err(|_| BenchError::Child("monitor thread panicked".into()))?;
    let mut carried_all = 0;
    for i in importers {
        let r = i.stop().map_err(|e| BenchError::Child(e.to_string()))?;
        carried_all += r.published.values().sum::<u64>();
    }
    for x in exporters {
        x.stop().map_err(|e| BenchError::Child(e.to_string()))?;
    }
    for s in sessions {
        let _ = s.close().wait();
    }
    let _ = monitor.close().wait();
    let window_s = (last_ns.load(Ordering::Relaxed).saturating_sub(start_ns)) as f64 * 1e-9;
    let _ = hfpc_bus::release_domain(&monitor_prefix);
    for (p, _) in &robots {
        let _ = hfpc_bus::release_domain(p);
    }
    let rate = |k: u64| {
        if window_s > 0.0 {
            k as f64 / window_s
        } else {
            0.0
        }
    };
    Ok(BridgeRow {
        robots: n,
        expected,
        received,
        carried_all,
        window_s,
        bridge_msgs_per_s: rate(received),
        bridge_all_msgs_per_s: rate(carried_all),
        bridge_latency_ns: Dist::of(&hist),
        bare_received: 0,
        bare_msgs_per_s: 0.0,
        bare_latency_ns: Dist::default(),
        p50_ratio: 0.0,
        p99_ratio: 0.0,
        failed_runs: failed,
    })
}

/// Bare Zenoh, same shape: `n` sessions put `per_robot` joint states each at `rate_hz` to one
/// subscriber session over loopback.
fn bare(n: usize, per_robot: u64, rate_hz: f64) -> Result<(u64, f64, Dist), BenchError> {
    let ep = endpoint()?;
    let base = BridgeOptions::default();
    let sub_session = open_session(&BridgeOptions {
        listen: vec![ep.clone()],
        ..base.clone()
    })
    .map_err(|e| BenchError::Child(e.to_string()))?;
    let sub = sub_session
        .declare_subscriber("bare/**")
        .with(FifoChannel::new(hfpc_bridge::IMPORT_QUEUE))
        .wait()
        .map_err(zerr)?;
    let mut pubs = Vec::new();
    for i in 0..n {
        let s = open_session(&BridgeOptions {
            connect: vec![ep.clone()],
            ..base.clone()
        })
        .map_err(|e| BenchError::Child(e.to_string()))?;
        let p = s
            .declare_publisher(format!("bare/robot{i}/joint_state"))
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(zerr)?;
        let t0 = monotonic_ns();
        while !p.matching_status().wait().map_err(zerr)?.matching() {
            if monotonic_ns() - t0 > 10_000_000_000 {
                return Err(BenchError::Child("bare publisher never matched".into()));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        pubs.push((s, p));
    }
    let period_ns = if rate_hz > 0.0 {
        (1e9 / rate_hz) as u64
    } else {
        0
    };
    let start = monotonic_ns();
    let threads: Vec<_> = pubs
        .into_iter()
        .map(|(s, p)| {
            std::thread::spawn(move || {
                let mut m = JointState::zeroed();
                m.n_joints = 3;
                let mut buf = Vec::with_capacity(1024);
                let mut next = monotonic_ns();
                for k in 1..=per_robot {
                    hfpc_rt::sleep_until_ns(next);
                    next += period_ns;
                    m.header.seq = k;
                    m.header.sim_time_s = k as f64 * 1e-3;
                    m.q[0] = k as f64 * 1e-4;
                    m.header.sent_ns = monotonic_ns();
                    buf.clear();
                    m.encode_json(&mut buf);
                    if p.put(buf.as_slice()).wait().is_err() {
                        break;
                    }
                }
                drop(p);
                s
            })
        })
        .collect();
    let total = per_robot * n as u64;
    let mut h = LatencyHistogram::new();
    let mut got = 0u64;
    let mut last = start;
    while got < total {
        match sub.recv_timeout(Duration::from_secs(2)).map_err(zerr)? {
            Some(sample) => {
                let now = monotonic_ns();
                if let Ok(m) = JointState::decode_json(&sample.payload().to_bytes()) {
                    h.record(now.saturating_sub(m.header.sent_ns));
                    got += 1;
                    last = now;
                }
            }
            None => break,
        }
    }
    for t in threads {
        if let Ok(s) = t.join() {
            let _ = s.close().wait();
        }
    }
    let _ = sub_session.close().wait();
    let window = (last - start) as f64 * 1e-9;
    let rate = if window > 0.0 {
        got as f64 / window
    } else {
        0.0
    };
    Ok((got, rate, Dist::of(&h)))
}

fn ratio(a: u64, b: u64) -> f64 {
    if b > 0 {
        a as f64 / b as f64
    } else {
        f64::NAN
    }
}

/// Run the benchmark.
pub fn run(c: &Common, spec: &BridgeSpec) -> Result<Report, BenchError> {
    c.load(&[])?;
    let mut machine = Machine::start();
    let mut rows = Vec::new();
    for &n in &spec.robots {
        let mut row = bridged(c, spec, n)?;
        let per_robot = row.received / n as u64;
        let rate = row.bridge_msgs_per_s / n as f64;
        let (got, r, d) = bare(n, per_robot, rate)?;
        row.bare_received = got;
        row.bare_msgs_per_s = r;
        row.bare_latency_ns = d;
        row.p50_ratio = ratio(row.bridge_latency_ns.p50, d.p50);
        row.p99_ratio = ratio(row.bridge_latency_ns.p99, d.p99);
        rows.push(row);
    }
    machine.finish();
    let us = |ns: u64| ns as f64 * 1e-3;
    let mut text = format!(
        "hfpc bench bridge: N lockstep robots ({} s simulated each) → one monitor over loopback \
         Zenoh; joint states at the monitor, next to bare Zenoh put → subscribe of the same count \
         and rate\n\n",
        spec.duration_s
    );
    text.push_str(
        "  N | joint states recv/expected | bridge msg/s (all services) | bridge p50 / p99 / max µs | \
         bare msg/s | bare p50 / p99 / max µs | p50 ×  | p99 ×  | failed runs\n",
    );
    for r in &rows {
        text.push_str(&format!(
            "{:>3} | {:>12} / {:<12} | {:>9.0} ({:>9.0})       | {:>7.0} / {:>7.0} / {:>7.0} | {:>10.0} | {:>6.0} / {:>6.0} / {:>7.0} | {:>6.2} | {:>6.2} | {}\n",
            r.robots,
            r.received,
            r.expected,
            r.bridge_msgs_per_s,
            r.bridge_all_msgs_per_s,
            us(r.bridge_latency_ns.p50),
            us(r.bridge_latency_ns.p99),
            us(r.bridge_latency_ns.max),
            r.bare_msgs_per_s,
            us(r.bare_latency_ns.p50),
            us(r.bare_latency_ns.p99),
            us(r.bare_latency_ns.max),
            r.p50_ratio,
            r.p99_ratio,
            r.failed_runs
        ));
    }
    text.push_str(&format!("\n{}\n", machine.line()));
    Ok(Report {
        json: serde_json::json!({
            "bench": "bridge", "quick": c.quick, "machine": machine,
            "duration_s": spec.duration_s, "rows": rows,
        }),
        text,
    })
}
