//! Helpers of the multi-process tests: a unique iceoryx2 prefix per test, the service binaries,
//! a diagnostics watcher with bounded waits, and clean-up.
#![allow(dead_code)]

use hfpc_bus::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

pub const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/paper.toml");
pub const ROOT: &str = "hfpc/paper4dof";

/// A prefix no other test (or run) uses.
pub fn unique_prefix(tag: &str) -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    format!("hfpc_{tag}_{}_{t}_", std::process::id())
}

pub fn exe(role: Role) -> &'static str {
    match role {
        Role::Plant => env!("CARGO_BIN_EXE_hfpc-plant"),
        Role::Controller => env!("CARGO_BIN_EXE_hfpc-controller"),
        Role::Estimator => env!("CARGO_BIN_EXE_hfpc-estimator"),
    }
}

pub fn hfpc() -> &'static str {
    env!("CARGO_BIN_EXE_hfpc")
}

/// A hold on the host's CPUs, shared between the test binaries of this target directory
/// (an `flock(2)` on one file under it, so it also orders tests of different binaries and of
/// parallel `cargo test` runs). A real-time deployment holds it exclusively: on a 2-core host
/// a CPU-heavy neighbour (a lockstep run, a simulation, another deployment) delays its periods
/// by milliseconds and trips the watchdog or the stale-input stop the test does not provoke.
/// CPU-heavy tests hold it shared: they run beside each other, never beside a real-time one.
pub struct HostLock(std::fs::File);

/// The lock file, under the target directory (shared by every test binary built into it).
fn lock_file() -> std::fs::File {
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("hfpc-realtime-tests.lock");
    std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn host_lock(exclusive: bool) -> HostLock {
    use std::os::fd::AsRawFd;
    let file = lock_file();
    let op = if exclusive {
        libc::LOCK_EX
    } else {
        libc::LOCK_SH
    };
    loop {
        // SAFETY: flock(2) on a descriptor this function owns; released when the file closes.
        let r = unsafe { libc::flock(file.as_raw_fd(), op) };
        if r == 0 {
            return HostLock(file);
        }
        let e = std::io::Error::last_os_error();
        assert_eq!(e.kind(), std::io::ErrorKind::Interrupted, "flock: {e}");
    }
}

/// Held by every test that runs services in real time (alone on the host).
pub fn realtime_host() -> HostLock {
    host_lock(true)
}

/// The real-time hold if it is free now (for the test of the lock itself).
pub fn try_realtime_host() -> Option<HostLock> {
    use std::os::fd::AsRawFd;
    let file = lock_file();
    // SAFETY: flock(2) on a descriptor this function owns.
    let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    (r == 0).then_some(HostLock(file))
}

/// Held by every CPU-heavy test of a binary that also holds real-time tests.
pub fn busy_host() -> HostLock {
    host_lock(false)
}

/// Overrides for a real-time test that is not about the safety limits: a host stall of this
/// shared 2-core machine (tens of ms happen on a shared VM) must not trip the plant's watchdog,
/// the controller's stale-input stop or its tracking and contact stops, which tests/faults.rs
/// exercises on purpose. (`safety.plant_timeout_s` is left alone: it only flags the plant
/// absent and stops commanding until samples return, which is not a latched fault.)
pub const NOT_ABOUT_SAFETY: [&str; 8] = [
    "--set",
    "runtime.watchdog_missed_commands=100000",
    "--set",
    "safety.max_input_age_s=5",
    "--set",
    "safety.max_tracking_error_m=inf",
    "--set",
    "safety.max_contact_loss_s=inf",
];

/// A test that needs `tool` (not installed here) cannot establish what it claims: under CI
/// (`CI` set, as `.ci/run` does after installing every tool) that is a failure; elsewhere the
/// test says so on stderr and on stdout (shown by `--nocapture`) and returns.
pub fn tool_missing(tool: &str, install: &str) {
    let msg = format!("{tool} is not available ({install})");
    if std::env::var_os("CI").is_some_and(|v| !v.is_empty()) {
        panic!("CI is set and {msg}: this test cannot run");
    }
    println!("SKIP: {msg}");
    eprintln!("SKIP: {msg}");
}

pub fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(unique_prefix(tag));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Start a service daemon in `prefix`.
pub fn spawn(role: Role, prefix: &str, mode: &str, duration_s: f64, extra: &[&str]) -> Child {
    Command::new(exe(role))
        .args(["--config", CONFIG, "--mode", mode])
        .arg("--duration")
        .arg(duration_s.to_string())
        .arg("--set")
        .arg(format!("runtime.iceoryx2_prefix={prefix}"))
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

pub fn sigterm(c: &Child) {
    // SAFETY: kill(2) on our own child.
    unsafe {
        libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
    }
}

pub fn signal(c: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child.
    unsafe {
        libc::kill(c.id() as libc::pid_t, sig);
    }
}

/// Wait for a child with a bound; kills it and fails when exceeded.
pub fn wait_exit(c: &mut Child, bound: Duration) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(s) = c.try_wait().unwrap() {
            return s;
        }
        if start.elapsed() > bound {
            let _ = c.kill();
            let _ = c.wait();
            panic!("process {} did not exit within {bound:?}", c.id());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Kills children left over when a test fails.
pub struct Guard(pub Vec<Child>);

impl Drop for Guard {
    fn drop(&mut self) {
        for c in self.0.iter_mut() {
            if c.try_wait().ok().flatten().is_none() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

/// Diagnostics of the three roles, read from the bus.
pub struct Watcher {
    _node: IoxNode,
    subs: Vec<(Role, PubSub<NodeDiagnostics>, Sub<NodeDiagnostics>)>,
    pub latest: Vec<(Role, Option<NodeDiagnostics>)>,
}

impl Watcher {
    pub fn new(prefix: &str) -> Watcher {
        let node = create_node("hfpc-test-watcher", Some(prefix)).unwrap();
        let names = ServiceNames::new(ROOT);
        let subs = Role::ALL
            .iter()
            .map(|&r| {
                let s = open_latest::<NodeDiagnostics>(&node, &names.diagnostics(r)).unwrap();
                let sub = create_subscriber(&s).unwrap();
                (r, s, sub)
            })
            .collect();
        Watcher {
            _node: node,
            subs,
            latest: Role::ALL.iter().map(|&r| (r, None)).collect(),
        }
    }

    pub fn poll(&mut self) {
        for (i, (_, _, sub)) in self.subs.iter().enumerate() {
            let mut d = None;
            take_latest(sub, &mut d).unwrap();
            if d.is_some() {
                self.latest[i].1 = d;
            }
        }
    }

    pub fn get(&self, role: Role) -> Option<NodeDiagnostics> {
        self.latest
            .iter()
            .find(|(r, _)| *r == role)
            .and_then(|(_, d)| *d)
    }

    /// Poll until `pred` holds for `role` (bounded).
    pub fn wait_for(
        &mut self,
        role: Role,
        bound: Duration,
        pred: impl Fn(&NodeDiagnostics) -> bool,
    ) -> NodeDiagnostics {
        let start = Instant::now();
        loop {
            self.poll();
            if let Some(d) = self.get(role) {
                if pred(&d) {
                    return d;
                }
            }
            assert!(
                start.elapsed() < bound,
                "{role:?} did not reach the expected state within {bound:?}: {:?}",
                self.get(role)
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Names of the services and nodes that exist in `prefix`.
pub fn leftovers(prefix: &str) -> (Vec<String>, usize) {
    use iceoryx2::prelude::*;
    let cfg = iceoryx_config(Some(prefix)).unwrap();
    let mut services = Vec::new();
    ipc::Service::list(&cfg, |s| {
        services.push(s.static_details.name().to_string());
        CallbackProgression::Continue
    })
    .unwrap();
    let mut nodes = 0;
    Node::<ipc::Service>::list(&cfg, |_| {
        nodes += 1;
        CallbackProgression::Continue
    })
    .unwrap();
    (services, nodes)
}

/// Directories where iceoryx2 keeps its files (shared memory and its runtime directory).
const IOX_DIRS: [&str; 2] = ["/dev/shm", "/tmp/iceoryx2"];

/// The files iceoryx2 holds for `prefix` (any node, service or management segment of it).
pub fn prefix_files(prefix: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for dir in IOX_DIRS {
        find_matching(Path::new(dir), prefix, &mut found);
    }
    found
}

fn find_matching(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if e.file_name().to_string_lossy().starts_with(prefix) {
            found.push(p.clone());
        }
        if p.is_dir() {
            find_matching(&p, prefix, found);
        }
    }
}

/// After every process of `prefix` has ended, iceoryx2 0.10 leaves exactly one file behind: the
/// prefix's global management segment (`…global_mgmt` in /dev/shm, removed by
/// [`remove_prefix_files`]). Any other file is a node or service a process did not release.
pub fn assert_only_global_mgmt_left(prefix: &str) {
    let files = prefix_files(prefix);
    let others: Vec<_> = files
        .iter()
        .filter(|f| !f.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(others.is_empty(), "left behind in {prefix}: {others:?}");
    assert!(files.len() <= 1, "left behind in {prefix}: {files:?}");
}

/// Remove the files iceoryx2 keeps per prefix (its global management segment).
pub fn remove_prefix_files(prefix: &str) {
    for dir in IOX_DIRS {
        remove_matching(Path::new(dir), prefix);
    }
}

fn remove_matching(dir: &Path, prefix: &str) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            remove_matching(&p, prefix);
        } else if e.file_name().to_string_lossy().starts_with(prefix) {
            let _ = std::fs::remove_file(&p);
        }
    }
}

/// Compare two JSON values; numbers to a relative/absolute tolerance. Returns the differences.
pub fn json_diff(
    a: &serde_json::Value,
    b: &serde_json::Value,
    tol: f64,
    path: &str,
) -> Vec<String> {
    use serde_json::Value::*;
    match (a, b) {
        (Object(x), Object(y)) => {
            let mut d = Vec::new();
            for (k, v) in y {
                match x.get(k) {
                    Some(u) => d.extend(json_diff(u, v, tol, &format!("{path}.{k}"))),
                    None => d.push(format!("{path}.{k} missing")),
                }
            }
            d
        }
        (Array(x), Array(y)) => {
            if x.len() != y.len() {
                return vec![format!("{path}: length {} vs {}", x.len(), y.len())];
            }
            x.iter()
                .zip(y)
                .enumerate()
                .flat_map(|(i, (u, v))| json_diff(u, v, tol, &format!("{path}[{i}]")))
                .collect()
        }
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            if (x - y).abs() <= tol * y.abs().max(1.0) {
                vec![]
            } else {
                vec![format!("{path}: {x} vs {y}")]
            }
        }
        _ => {
            if a == b {
                vec![]
            } else {
                vec![format!("{path}: {a} vs {b}")]
            }
        }
    }
}

/// The command that installs the contract's Python package (run from the repository root).
pub const PIP_CONTRACT: &str = "python3 -m pip install ./python";

/// Whether python3 can import every module of `modules` (comma-separated, as in `import`).
///
/// A test that needs Python skips (with the reason and the pip line) when a package is
/// missing, except under CI (`CI` set), where a missing package fails the test: CI installs
/// them all (`.ci/run`), so a skip there would hide a broken setup. An installed
/// `hfpc_contract` older than the repository's generated mirror fails everywhere.
pub fn python_has(test: &str, modules: &str, pip: &str) -> bool {
    let probe = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    match probe {
        Ok(s) if s.success() => {}
        Ok(_) => {
            tool_missing(&format!("{test}: the Python packages `{modules}`"), pip);
            return false;
        }
        Err(_) => {
            tool_missing(&format!("{test}: python3"), "apt-get install -y python3");
            return false;
        }
    }
    if modules.split(',').any(|m| m.trim() == "hfpc_contract") {
        assert_contract_is_current(test);
    }
    true
}

/// The installed `hfpc_contract` carries the repository's generated mirror.
fn assert_contract_is_current(test: &str) {
    let out = Command::new("python3")
        .args([
            "-c",
            "import hfpc_contract.messages as m; print(m.__file__)",
        ])
        .output()
        .expect("python3 ran a moment ago");
    let installed = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let repo = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/python/hfpc_contract/messages.py"
    );
    let same = match (std::fs::read(&installed), std::fs::read(repo)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    assert!(
        same,
        "{test}: the installed hfpc_contract ({installed}) is not the repository's \
         ({repo}); reinstall it: {PIP_CONTRACT}"
    );
}

/// Records the plant's `<root>/applied_voltage` samples in a thread, every one of them (a
/// recorder's buffer: a stall of this thread up to that many periods loses none).
pub struct Applied {
    log: std::sync::Arc<std::sync::Mutex<Vec<MotorCommand>>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Applied {
    pub fn new(prefix: &str) -> Applied {
        let log = std::sync::Arc::new(std::sync::Mutex::new(Vec::<MotorCommand>::new()));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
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
                    let mut v = l.lock().unwrap();
                    if v.last().map(|x| x.header.seq) != Some(m.header.seq) {
                        v.push(m);
                    }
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
    pub fn snapshot(&self) -> Vec<MotorCommand> {
        self.log.lock().unwrap().clone()
    }
    pub fn last(&self) -> Option<MotorCommand> {
        self.log.lock().unwrap().last().copied()
    }
    /// The first recorded sample after `after_seq` that satisfies `pred` (bounded wait).
    pub fn wait_for(
        &self,
        bound: Duration,
        after_seq: u64,
        pred: impl Fn(&MotorCommand) -> bool,
    ) -> MotorCommand {
        let start = Instant::now();
        loop {
            if let Some(m) = self
                .log
                .lock()
                .unwrap()
                .iter()
                .find(|m| m.header.seq > after_seq && pred(m))
            {
                return *m;
            }
            assert!(
                start.elapsed() < bound,
                "applied voltage: condition not reached within {bound:?}: {:?}",
                self.last()
            );
            std::thread::sleep(Duration::from_millis(1));
        }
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

pub fn is_zero(m: &MotorCommand) -> bool {
    m.enable == 0 && m.voltage_v.iter().all(|&u| u == 0.0)
}

pub fn is_driving(m: &MotorCommand) -> bool {
    m.enable == 1 && m.answers_seq > 0 && m.voltage_v[..3].iter().any(|&u| u != 0.0)
}
