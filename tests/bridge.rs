//! The bus across hosts (`hfpc bridge`), on loopback only: the robot's bridge (`export`) and a
//! remote one (`import`) are two Zenoh sessions in peer mode with scouting off and explicit
//! 127.0.0.1 endpoints, each on its own iceoryx2 prefix (two "hosts"), the remote one under
//! another service root. Real processes, real lockstep runs; bounded waits, no timing asserted.

mod common;

use common::*;
use hfpc_bus::*;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const BOUND: Duration = Duration::from_secs(60);
/// The root under which the remote host sees the robot.
const REMOTE_ROOT: &str = "remote/robot1";

/// A free TCP port on 127.0.0.1 (the OS picks it; the listener closes before the bridge binds).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A bridge process and the JSON lines it prints.
struct Bridge {
    child: Child,
    lines: mpsc::Receiver<serde_json::Value>,
}

impl Bridge {
    fn start(side: &str, sets: &[String]) -> Bridge {
        let mut cmd = Command::new(hfpc());
        cmd.args(["bridge", side, "--config", CONFIG]);
        for s in sets {
            cmd.arg("--set").arg(s);
        }
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let out = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) {
                    let _ = tx.send(v);
                }
            }
        });
        let mut b = Bridge { child, lines };
        let ready = b.wait_line(|v| v["ready"] == true);
        assert_eq!(ready["bridge"], side, "{ready}");
        b
    }

    /// The first line (from now on) that satisfies `pred` (bounded wait).
    fn wait_line(&mut self, pred: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
        let start = Instant::now();
        loop {
            let left = BOUND.saturating_sub(start.elapsed());
            match self.lines.recv_timeout(left) {
                Ok(v) if pred(&v) => return v,
                Ok(_) => {}
                Err(e) => panic!("no such line from the bridge within {BOUND:?}: {e}"),
            }
        }
    }

    /// SIGTERM; the final report line.
    fn stop(&mut self) -> serde_json::Value {
        sigterm(&self.child);
        let status = wait_exit(&mut self.child, Duration::from_secs(10));
        assert!(status.success(), "bridge exit: {status:?}");
        self.wait_line(|v| v.get("export").is_some() || v.get("import").is_some())
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            signal(&self.child, libc::SIGKILL);
            let _ = self.child.wait();
        }
    }
}

/// The two halves over one loopback link: the remote side listens, the robot side connects.
fn bridge_pair(robot_prefix: &str, remote_prefix: &str, robot_sets: &[&str]) -> (Bridge, Bridge) {
    let endpoint = format!("[\"tcp/127.0.0.1:{}\"]", free_port());
    let import = Bridge::start(
        "import",
        &[
            format!("runtime.iceoryx2_prefix={remote_prefix}"),
            format!("runtime.service_root={REMOTE_ROOT}"),
            format!("bridge.remote_root={ROOT}"),
            format!("bridge.listen={endpoint}"),
        ],
    );
    let mut sets = vec![
        format!("runtime.iceoryx2_prefix={robot_prefix}"),
        format!("bridge.connect={endpoint}"),
    ];
    sets.extend(robot_sets.iter().map(|s| s.to_string()));
    let export = Bridge::start("export", &sets);
    (export, import)
}

/// Every message of a service in `prefix` under `root`, from now on, in a thread.
struct Collect<T: Copy + Send + 'static> {
    log: std::sync::Arc<std::sync::Mutex<Vec<T>>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl<T: core::fmt::Debug + Copy + Send + iceoryx2::prelude::ZeroCopySend + 'static> Collect<T> {
    fn new(prefix: &str, service: String) -> Collect<T> {
        let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (l, st, prefix) = (log.clone(), stop.clone(), prefix.to_string());
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let node = create_node("hfpc-test-collect", Some(&prefix)).unwrap();
            let svc = open_latest::<T>(&node, &service).unwrap();
            let sub = create_subscriber_with_buffer(&svc, RECORDER_BUFFER_DEPTH).unwrap();
            tx.send(()).unwrap();
            while !st.load(std::sync::atomic::Ordering::Relaxed) {
                while let Some(m) = take_next(&sub).unwrap() {
                    l.lock().unwrap().push(m);
                }
                std::thread::sleep(Duration::from_micros(250));
            }
        });
        rx.recv().unwrap();
        Collect { log, stop }
    }
    fn snapshot(&self) -> Vec<T> {
        self.log.lock().unwrap().clone()
    }
    /// Wait (bounded) until `pred` holds for the log.
    fn wait(&self, what: &str, pred: impl Fn(&[T]) -> bool) -> Vec<T> {
        let start = Instant::now();
        loop {
            let v = self.snapshot();
            if pred(&v) {
                return v;
            }
            assert!(start.elapsed() < BOUND, "{what}: not within {BOUND:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl<T: Copy + Send + 'static> Drop for Collect<T> {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

fn raise(what: &str, prefix: &str, root: &str) {
    let out = Command::new(hfpc())
        .args([what, "--config", CONFIG])
        .arg("--set")
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .arg("--set")
        .arg(format!("runtime.service_root={root}"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "hfpc {what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["listeners"].as_u64().unwrap() >= 1, "{v}");
}

#[test]
fn a_remote_subscriber_gets_every_joint_state_of_a_lockstep_run_with_no_gap() {
    let _host = busy_host();
    let (robot, remote) = (unique_prefix("brr"), unique_prefix("brm"));
    let (export, import) = bridge_pair(&robot, &remote, &[]);
    let remote_names = ServiceNames::new(REMOTE_ROOT);
    let far = Collect::<JointState>::new(&remote, remote_names.joint_state());
    let near = Collect::<JointState>::new(&robot, ServiceNames::new(ROOT).joint_state());
    let dir = tmp_dir("bridge-run");
    let out = Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "lockstep", "--quiet"])
        .args(["--duration", "0.5", "--set"])
        .arg(format!("runtime.iceoryx2_prefix={robot}"))
        .arg("--out")
        .arg(dir.join("run"))
        .stdout(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // 0.5 s at T = 1 ms: samples 0 … 500.
    let expect: Vec<u64> = (1..=501).collect();
    let here = near.wait("robot side", |v| v.len() >= 501);
    let there = far.wait("remote side", |v| v.len() >= 501);
    let seqs: Vec<u64> = there.iter().map(|m| m.header.seq).collect();
    assert_eq!(seqs, expect, "every joint state, in order, no gap");
    // The JSON form reads back bit-identical: the remote host has the robot's numbers.
    for (a, b) in here.iter().zip(&there) {
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
    // The remote host's tools read the imported root as a deployment.
    let stats = Command::new(hfpc())
        .args(["stats", "--config", CONFIG, "--json", "--once", "--set"])
        .arg(format!("runtime.iceoryx2_prefix={remote}"))
        .arg("--set")
        .arg(format!("runtime.service_root={REMOTE_ROOT}"))
        .output()
        .unwrap();
    assert!(stats.status.success());
    let s: serde_json::Value = serde_json::from_slice(&stats.stdout).unwrap();
    // The final diagnostics of the run (after `hfpc run` stopped the services): every sample
    // answered.
    assert_eq!(s["services"]["controller"]["cycles"], 501, "{s}");
    assert!(s["services"]["plant"].is_object(), "{s}");
    assert!(s["services"]["estimator"].is_object(), "{s}");
    drop((far, near));
    let (mut export, mut import) = (export, import);
    let ex = export.stop();
    let im = import.stop();
    assert_eq!(
        ex["export"]["sent"][format!("{ROOT}/joint_state")],
        501,
        "{ex}"
    );
    assert_eq!(
        im["import"]["published"][remote_names.joint_state()],
        501,
        "{im}"
    );
    assert_eq!(im["import"]["refused"], 0, "{im}");
    let _ = std::fs::remove_dir_all(&dir);
    remove_prefix_files(&robot);
    remove_prefix_files(&remote);
}

/// The three services in lockstep for long enough that the test ends them.
fn long_lockstep(prefix: &str) -> Guard {
    Guard(vec![
        spawn(Role::Estimator, prefix, "lockstep", 600.0, &[]),
        spawn(Role::Controller, prefix, "lockstep", 600.0, &[]),
        spawn(Role::Plant, prefix, "lockstep", 600.0, &[]),
    ])
}

fn stop_all(g: &mut Guard) {
    for c in g.0.iter_mut() {
        if c.try_wait().ok().flatten().is_none() {
            sigterm(c);
            wait_exit(c, Duration::from_secs(10));
        }
    }
}

#[test]
fn a_remote_estop_reaches_zero_volts_and_a_remote_enable_is_refused_by_default() {
    let _host = busy_host();
    let (robot, remote) = (unique_prefix("ber"), unique_prefix("bem"));
    let (mut export, mut import) = bridge_pair(&robot, &remote, &[]);
    let applied = Applied::new(&robot);
    let far =
        Collect::<MotorCommand>::new(&remote, ServiceNames::new(REMOTE_ROOT).applied_voltage());
    let mut services = long_lockstep(&robot);
    // The remote host sees the arm driven before it stops it.
    far.wait("driven, seen remotely", |v| {
        v.iter().filter(|m| is_driving(m)).count() > 50
    });

    let seq_before = applied.last().unwrap().header.seq;
    raise("estop", &remote, REMOTE_ROOT);
    let seen = export.wait_line(|v| v["remote_request"]["request"] == "estop");
    assert_eq!(seen["remote_request"]["forwarded"], true, "{seen}");
    let zero = applied.wait_for(BOUND, seq_before, is_zero);
    far.wait("0 V seen remotely", |v| {
        v.iter()
            .any(|m| m.header.seq >= zero.header.seq && is_zero(m))
    });

    // An enable from the remote host is refused: the plant stays at 0 V.
    raise("enable", &remote, REMOTE_ROOT);
    let refused = export.wait_line(|v| v["remote_request"]["request"] == "enable");
    assert_eq!(refused["remote_request"]["forwarded"], false, "{refused}");
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        applied
            .snapshot()
            .iter()
            .filter(|m| m.header.seq >= zero.header.seq)
            .all(is_zero),
        "0 V from the remote e-stop on, the refused remote enable included"
    );

    stop_all(&mut services);
    drop((applied, far));
    let ex = export.stop();
    assert_eq!(ex["export"]["estops_forwarded"], 1, "{ex}");
    assert_eq!(ex["export"]["enables_forwarded"], 0, "{ex}");
    assert_eq!(ex["export"]["refused"], 1, "{ex}");
    let im = import.stop();
    assert_eq!(im["import"]["estops_sent"], 1, "{im}");
    assert_eq!(im["import"]["enables_sent"], 1, "{im}");
    remove_prefix_files(&robot);
    remove_prefix_files(&remote);
}

#[test]
fn a_bad_bridge_config_names_the_key_and_starts_nothing() {
    for (sets, key) in [
        (
            vec!["bridge.connect=[\"udp/127.0.0.1:7447\"]"],
            "bridge.connect[0]",
        ),
        (vec!["bridge.services=[\"torque\"]"], "bridge.services[0]"),
        (vec![], "bridge.connect"),
        (vec!["bridge.mode=\"router\""], "bridge.mode"),
    ] {
        let mut cmd = Command::new(hfpc());
        cmd.args(["bridge", "export", "--config", CONFIG]);
        for s in &sets {
            cmd.arg("--set").arg(s);
        }
        let out = cmd.output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{sets:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(key), "{sets:?}: {err}");
        assert!(
            out.stdout.is_empty(),
            "nothing started: {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    let out = Command::new(hfpc())
        .args(["bridge", "import", "--config", CONFIG, "--set"])
        .arg("bridge.listen=[\"tcp/127.0.0.1:0\"]")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bridge.remote_root"));
}
