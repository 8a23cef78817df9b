//! `hfpc run` as a launcher, with real processes: its services die with it (`kill -9` of the
//! launcher: they leave their loops with the drives at 0 V and exit, no orphan remains), and
//! Ctrl-C writes the summary and figures of the part that ran, marked interrupted.

mod common;

use common::*;
use hfpc_bus::*;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const BOUND: Duration = Duration::from_secs(30);

/// `hfpc run` in real time in `prefix`, for `duration_s`, output in `out`.
fn launch(prefix: &str, out: &std::path::Path, duration_s: f64) -> Child {
    Command::new(hfpc())
        .args(["run", "--config", CONFIG, "--mode", "realtime", "--quiet"])
        .arg("--duration")
        .arg(duration_s.to_string())
        .arg("--out")
        .arg(out)
        .arg("--set")
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .args(NOT_ABOUT_SAFETY)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Every `<root>/applied_voltage` message, collected by a thread with a recorder's buffer.
struct Applied {
    log: Arc<Mutex<Vec<MotorCommand>>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Applied {
    fn new(prefix: &str) -> Applied {
        let log = Arc::new(Mutex::new(Vec::<MotorCommand>::new()));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (l, st, prefix) = (log.clone(), stop.clone(), prefix.to_string());
        let (tx, rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let node = create_node("hfpc-test-applied", Some(&prefix)).unwrap();
            let names = ServiceNames::new(ROOT);
            let service = open_latest::<MotorCommand>(&node, &names.applied_voltage()).unwrap();
            let sub = create_subscriber_with_buffer(&service, RECORDER_BUFFER_DEPTH).unwrap();
            tx.send(()).unwrap();
            while !st.load(std::sync::atomic::Ordering::Relaxed) {
                while let Some(m) = take_next(&sub).unwrap() {
                    l.lock().unwrap().push(m);
                }
                std::thread::sleep(Duration::from_micros(250));
            }
        });
        rx.recv().unwrap();
        Applied {
            log,
            stop,
            thread: Some(thread),
        }
    }
    fn snapshot(&self) -> Vec<MotorCommand> {
        self.log.lock().unwrap().clone()
    }
}

impl Drop for Applied {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// True while `pid` is a live process (a zombie counts as gone: it runs nothing).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => {
            let state = s.rsplit(')').next().unwrap_or("").trim_start();
            !state.starts_with('Z') && !state.starts_with('X')
        }
        Err(_) => false,
    }
}

/// The pids of the three services, from their diagnostics, once the plant runs and drives.
fn wait_running(w: &mut Watcher, applied: &Applied) -> Vec<u32> {
    w.wait_for(Role::Plant, BOUND, |d| {
        d.service_state() == ServiceState::Running
    });
    w.wait_for(Role::Controller, BOUND, |d| d.cycles > 100);
    let start = Instant::now();
    while !applied
        .snapshot()
        .iter()
        .any(|m| m.enable == 1 && m.voltage_v[..3].iter().any(|&u| u != 0.0))
    {
        assert!(start.elapsed() < BOUND, "the plant never drove");
        std::thread::sleep(Duration::from_millis(5));
    }
    w.poll();
    Role::ALL
        .iter()
        .map(|&r| w.get(r).expect("every service reported").pid)
        .collect()
}

#[test]
fn kill9_of_the_launcher_stops_every_service_at_zero_volts() {
    let _host = realtime_host();
    let prefix = unique_prefix("lkill");
    let out = tmp_dir("lkill");
    let mut w = Watcher::new(&prefix);
    let applied = Applied::new(&prefix);
    let launcher = launch(&prefix, &out.join("run"), 60.0);
    let mut guard = Guard(vec![launcher]);
    let pids = wait_running(&mut w, &applied);
    assert!(pids.iter().all(|&p| alive(p)), "{pids:?}");

    signal(&guard.0[0], libc::SIGKILL);
    let _ = guard.0[0].wait();
    let killed = Instant::now();
    while pids.iter().any(|&p| alive(p)) {
        assert!(
            killed.elapsed() < Duration::from_secs(10),
            "orphans after kill -9 of hfpc run: {:?}",
            pids.iter().filter(|&&p| alive(p)).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    println!(
        "services gone {:.1} ms after kill -9 of the launcher",
        killed.elapsed().as_secs_f64() * 1e3
    );
    std::thread::sleep(Duration::from_millis(20));
    let log = applied.snapshot();
    let last = *log.last().expect("applied voltages were published");
    assert_eq!(last.enable, 0, "drives left enabled: {last:?}");
    assert!(last.voltage_v.iter().all(|&u| u == 0.0), "{last:?}");
    assert_eq!(
        last.header.seq,
        log[log.len() - 2].header.seq + 1,
        "the release follows the last sample"
    );
    // Each service stopped through its SIGTERM path (state `stopping`), not killed.
    w.poll();
    for r in Role::ALL {
        let d = w.get(r).unwrap();
        assert_eq!(d.service_state(), ServiceState::Stopping, "{r:?}: {d:?}");
    }
    drop(w);
    drop(applied);
    assert_only_global_mgmt_left(&prefix);
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn ctrl_c_on_the_launcher_writes_the_summary_of_the_part_that_ran() {
    let _host = realtime_host();
    let prefix = unique_prefix("lint");
    let out = tmp_dir("lint");
    let dir = out.join("run");
    let mut w = Watcher::new(&prefix);
    let applied = Applied::new(&prefix);
    let mut guard = Guard(vec![launch(&prefix, &dir, 60.0)]);
    let pids = wait_running(&mut w, &applied);
    signal(&guard.0[0], libc::SIGINT);
    let status = wait_exit(&mut guard.0[0], BOUND);
    let mut stderr = String::new();
    use std::io::Read as _;
    let _ = guard.0[0]
        .stderr
        .take()
        .map(|mut e| e.read_to_string(&mut stderr));
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(pids.iter().all(|&p| !alive(p)), "{pids:?}");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["interrupted"], true, "{summary}");
    assert_eq!(summary["completed"], false, "{summary}");
    let samples = summary["samples"].as_u64().unwrap();
    // The controller had answered more than 100 samples when the signal came.
    assert!(samples > 100, "{summary}");
    for fig in ["positions.png", "force.png", "voltages.png", "overview.png"] {
        let len = std::fs::metadata(dir.join(fig))
            .map(|m| m.len())
            .unwrap_or(0);
        assert!(len > 1000, "{fig}: {len} bytes");
    }
    let rows = std::fs::read_to_string(dir.join("telemetry.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows as u64, samples + 1, "header + one row per sample");
    for r in Role::ALL {
        let d = w.get(r).unwrap();
        assert_ne!(d.service_state(), ServiceState::Fault, "{r:?}");
    }
    drop(w);
    drop(applied);
    assert_only_global_mgmt_left(&prefix);
    remove_prefix_files(&prefix);
    let _ = std::fs::remove_dir_all(&out);
}
