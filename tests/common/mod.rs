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

/// Remove the files iceoryx2 keeps per prefix (its global management segment).
pub fn remove_prefix_files(prefix: &str) {
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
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
    let ci = std::env::var_os("CI").is_some_and(|v| !v.is_empty());
    let probe = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    let missing = match probe {
        Ok(s) if s.success() => None,
        Ok(_) => Some(format!(
            "the Python packages `{modules}` are not all installed ({pip})"
        )),
        Err(_) => Some("python3 is not installed".to_string()),
    };
    if let Some(why) = missing {
        assert!(!ci, "{test}: {why}; CI must install them (.ci/run)");
        eprintln!("SKIP {test}: {why}");
        return false;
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
