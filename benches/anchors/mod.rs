//! Anchors measured in the same run as hfpc's figures: native Pinocchio (benches/dynamics.rs)
//! and MuJoCo (benches/plant.rs), plus the machine state printed with every run.

#![allow(dead_code)] // each bench uses a subset

pub mod mujoco_anchor;
pub mod pinocchio_anchor;

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

/// The Cargo target directory of this bench binary (`<target>/<profile>/deps/<bench>-<hash>`),
/// where the anchors are built and cached.
pub fn anchor_root() -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| format!("no current_exe: {e}"))?;
    exe.ancestors()
        .nth(3)
        .map(PathBuf::from)
        .ok_or_else(|| format!("{} is not under a Cargo target directory", exe.display()))
}

/// Runs `cmd`; on failure returns `what` with the exit status and the end of its stderr.
pub fn run_logged(cmd: &mut Command, what: &str) -> Result<(), String> {
    let out = cmd
        .output()
        .map_err(|e| format!("{what}: cannot start: {e}"))?;
    if out.status.success() {
        return Ok(());
    }
    let err = String::from_utf8_lossy(&out.stderr);
    let tail: Vec<&str> = err.lines().rev().take(15).collect();
    let tail: Vec<&str> = tail.into_iter().rev().collect();
    Err(format!(
        "{what} failed ({}):\n{}",
        out.status,
        tail.join("\n")
    ))
}

/// One line of machine state: load averages and the number of compiler/linker processes
/// running (other jobs share this machine's cores, so every figure is read next to it).
pub fn machine_state() -> String {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let load: Vec<&str> = load.split_whitespace().take(3).collect();
    let mut compilers = 0;
    if let Ok(dir) = std::fs::read_dir("/proc") {
        for e in dir.flatten() {
            let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
            // "pid (comm) state ...": running compilers, not ones waiting on a lock.
            if let (Some(a), Some(b)) = (stat.find('('), stat.rfind(')')) {
                let comm = &stat[a + 1..b];
                let state = stat[b + 1..].split_whitespace().next().unwrap_or("");
                let is_compiler = matches!(comm, "rustc" | "cc1" | "cc1plus" | "ld" | "ld.lld")
                    || comm.starts_with("rustc");
                if is_compiler && state == "R" {
                    compilers += 1;
                }
            }
        }
    }
    format!(
        "load average {} (1/5/15 min), {} compiler processes running, {} CPUs",
        load.join(" / "),
        compilers,
        std::thread::available_parallelism().map_or(0, |n| n.get())
    )
}

/// A child process answering one line per request line (the anchors' probes): its first line
/// must start with the expected greeting.
pub struct LineServer {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    name: String,
    /// The greeting line the probe printed.
    pub greeting: String,
}

impl LineServer {
    /// Starts `cmd` with piped stdin/stdout and waits for a first line starting with `ready`.
    pub fn spawn(cmd: &mut Command, ready: &str, name: &str) -> Result<Self, String> {
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start {name}: {e}"))?;
        let stdin = child.stdin.take().expect("piped stdin");
        let mut stdout = BufReader::new(child.stdout.take().expect("piped stdout"));
        let mut line = String::new();
        let _ = stdout.read_line(&mut line);
        if !line.starts_with(ready) {
            let _ = child.kill();
            let status = child.wait();
            return Err(format!(
                "{name} did not start (said {:?}, expected {ready:?}; {status:?})",
                line.trim()
            ));
        }
        Ok(Self {
            child,
            stdin,
            stdout,
            name: name.to_string(),
            greeting: line.trim().to_string(),
        })
    }

    /// Sends `what` and parses the answer as the mean time per call (µs) of one batch.
    pub fn batch(&mut self, what: &str, count: usize) -> Result<f64, String> {
        writeln!(self.stdin, "{what} {count}")
            .and_then(|_| self.stdin.flush())
            .map_err(|e| format!("{}: stdin: {e}", self.name))?;
        let mut line = String::new();
        self.stdout
            .read_line(&mut line)
            .map_err(|e| format!("{}: stdout: {e}", self.name))?;
        line.trim()
            .parse()
            .map_err(|_| format!("{} answered {:?} to {what}", self.name, line.trim()))
    }
}

impl Drop for LineServer {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "quit");
        let _ = self.stdin.flush();
        let _ = self.child.wait();
    }
}
