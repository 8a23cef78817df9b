//! Whole-system benchmarks behind `hfpc bench`: the bus round trip, jitter and deadlines, lockstep
//! throughput, and a long real-time run. Every figure is printed next to a baseline measured in
//! the same run, as a ratio, because absolute latencies on a shared 2-core VM are noise (host
//! stalls of tens of ms are normal there; docs/performance.md).
//!
//! - [`bus`]: one plant→controller→plant round trip through hfpc's message path vs a bare
//!   iceoryx2 ping-pong of the same payload sizes and the same event wakeups (two processes
//!   each, interleaved runs).
//! - [`jitter`]: the services' wakeup latency and deadline misses vs a bare absolute-sleep probe
//!   ([`probe`]) with the same scheduling, and their sample→command latency vs a bare
//!   two-process pipeline of the same shape with no control work ([`pipeline`]), in
//!   interleaved runs.
//! - [`completion`]: the main command run N times back to back: completed / faulted runs and
//!   the spread of the paper's metrics.
//! - [`lockstep`]: simulated seconds per wall second of the paper experiment across three
//!   processes (`hfpc run --mode lockstep`) vs the single-process runner of `hfpc simulate`.
//! - [`realtime`]: the long real-time run: controller wakeup latency and misses next to a probe
//!   running at the same time with the same scheduling, CPU and resident memory of every
//!   service, and the tracking metrics in real time against lockstep.
//! - [`bridge`]: N lockstep robots bridged over Zenoh to one monitor vs bare Zenoh
//!   publish → subscribe of the same count and rate.
//!
//! Child processes are this same executable (`hfpc bench peer|probe|pipe`, hidden subcommands) and
//! `hfpc run` / `hfpc simulate`; every run gets its own iceoryx2 prefix.

pub mod bridge;
pub mod bus;
pub mod completion;
pub mod deploy;
pub mod jitter;
pub mod lockstep;
pub mod pipeline;
pub mod probe;
pub mod realtime;

use hfpc_bus::BusError;
use hfpc_rt::report::PercentilesNs;
use hfpc_rt::LatencyHistogram;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Errors of a benchmark; each names what failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// Bad configuration or arguments.
    #[error("{0}")]
    Config(String),
    /// Transport failure.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A child process failed or produced unusable output.
    #[error("{0}")]
    Child(String),
    /// File or process I/O.
    #[error("{0}")]
    Io(String),
}

impl BenchError {
    /// Process exit code (2 configuration, 1 anything else).
    pub fn exit_code(&self) -> u8 {
        match self {
            BenchError::Config(_) => 2,
            _ => 1,
        }
    }
}

/// A finished benchmark: the machine-readable figures and the human table.
#[derive(Debug, Clone)]
pub struct Report {
    /// `--json` output.
    pub json: serde_json::Value,
    /// Human-readable table.
    pub text: String,
}

/// Settings every benchmark takes.
#[derive(Debug, Clone)]
pub struct Common {
    /// Deployment configuration.
    pub config: PathBuf,
    /// `--set` overrides (passed on to every child).
    pub sets: Vec<String>,
    /// Short smoke-test sizes.
    pub quick: bool,
    /// Where the children write (`hfpc run` outputs, logs).
    pub work_dir: PathBuf,
}

impl Common {
    /// Load the configuration with the overrides (refused with the key on error).
    pub fn load(&self, extra: &[String]) -> Result<hfpc_config::Config, BenchError> {
        let mut sets = self.sets.clone();
        sets.extend_from_slice(extra);
        hfpc_config::Config::load(&self.config, &sets)
            .map_err(|e| BenchError::Config(e.to_string()))
    }
}

/// This executable (children are `hfpc bench …`, `hfpc run`, `hfpc simulate`).
pub fn exe() -> Result<PathBuf, BenchError> {
    std::env::current_exe()
        .map_err(|e| BenchError::Io(format!("cannot locate the hfpc executable: {e}")))
}

/// An iceoryx2 prefix no other run uses.
pub fn unique_prefix(tag: &str) -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let t = hfpc_rt::monotonic_ns() % 1_000_000_000;
    format!("hfpcb_{tag}_{}_{n}_{t}_", std::process::id())
}

/// Percentiles of a histogram in the `{p50, p99, p999, max}` form of `summary.json`, plus the
/// count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
pub struct Dist {
    /// Median (ns).
    pub p50: u64,
    /// 99th percentile (ns).
    pub p99: u64,
    /// 99.9th percentile (ns).
    pub p999: u64,
    /// Maximum (ns).
    pub max: u64,
    /// Number of values.
    pub count: u64,
}

impl Dist {
    /// From a histogram.
    pub fn of(h: &LatencyHistogram) -> Dist {
        let p = h.percentiles();
        Dist {
            p50: p.p50_ns,
            p99: p.p99_ns,
            p999: p.p999_ns,
            max: p.max_ns,
            count: p.count,
        }
    }
    /// From `summary.json` percentiles (no count).
    pub fn from_summary(p: &PercentilesNs, count: u64) -> Dist {
        Dist {
            p50: p.p50,
            p99: p.p99,
            p999: p.p999,
            max: p.max,
            count,
        }
    }
}

/// `a / b`, `None` when `b` is 0 (serialised as `null`).
pub fn ratio(a: f64, b: f64) -> Option<f64> {
    (b != 0.0 && a.is_finite() && b.is_finite()).then(|| a / b)
}

/// Median of a non-empty list (mean of the middle two for an even length); 0 for an empty one.
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}

/// Misses per 10⁵ cycles; NaN (JSON `null`, never "meets goal") when nothing ran.
pub fn per_1e5(misses: u64, cycles: u64) -> f64 {
    if cycles == 0 {
        f64::NAN
    } else {
        1e5 * misses as f64 / cycles as f64
    }
}

/// Format ns as µs with one decimal.
pub fn us(ns: f64) -> String {
    format!("{:.1} µs", ns * 1e-3)
}

/// Format an optional ratio.
pub fn fmt_ratio(r: Option<f64>) -> String {
    r.map(|r| format!("{r:.2}×"))
        .unwrap_or_else(|| "n/a".into())
}

/// The state of the machine around a benchmark (the figures only mean something with it).
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// Online CPUs.
    pub cpus: usize,
    /// Kernel release and version string (`PREEMPT_DYNAMIC`, `PREEMPT_RT` …).
    pub kernel: String,
    /// `/proc/loadavg` (1, 5, 15 min) when the benchmark started.
    pub loadavg_start: [f64; 3],
    /// … and when it ended.
    pub loadavg_end: [f64; 3],
    /// Compiler processes (`rustc`, `cc`, `ld`) running when the benchmark started: other builds
    /// share the cores.
    pub compilers_running_start: usize,
    /// … and when it ended.
    pub compilers_running_end: usize,
    /// `release` or `debug` (dev-profile figures are not the product's).
    pub build: &'static str,
    /// Running as root (SCHED_FIFO and mlockall permitted).
    pub root: bool,
}

fn loadavg() -> [f64; 3] {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut it = s
        .split_whitespace()
        .map(|x| x.parse::<f64>().unwrap_or(f64::NAN));
    [
        it.next().unwrap_or(f64::NAN),
        it.next().unwrap_or(f64::NAN),
        it.next().unwrap_or(f64::NAN),
    ]
}

fn compilers_running() -> usize {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return 0;
    };
    dir.filter_map(|e| e.ok())
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .bytes()
                .all(|b| b.is_ascii_digit())
        })
        .filter_map(|e| std::fs::read_to_string(e.path().join("comm")).ok())
        .filter(|c| {
            let c = c.trim();
            c == "rustc" || c == "cc" || c == "cc1" || c == "ld" || c.starts_with("ld.")
        })
        .count()
}

impl Machine {
    /// Snapshot at the start of a benchmark.
    pub fn start() -> Machine {
        let rel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
        let ver = std::fs::read_to_string("/proc/sys/kernel/version").unwrap_or_default();
        let la = loadavg();
        let comp = compilers_running();
        Machine {
            cpus: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(0),
            kernel: format!("{} {}", rel.trim(), ver.trim()),
            loadavg_start: la,
            loadavg_end: la,
            compilers_running_start: comp,
            compilers_running_end: comp,
            build: if cfg!(debug_assertions) {
                "debug"
            } else {
                "release"
            },
            // SAFETY: geteuid has no preconditions.
            root: unsafe { libc::geteuid() } == 0,
        }
    }
    /// Record the end state.
    pub fn finish(&mut self) {
        self.loadavg_end = loadavg();
        self.compilers_running_end = compilers_running();
    }
    /// One line for the human table.
    pub fn line(&self) -> String {
        format!(
            "machine: {} CPUs, {} build{}, load {:.2}/{:.2}/{:.2} at start and {:.2}/{:.2}/{:.2} at end, \
             compilers running {} → {}; kernel {}",
            self.cpus,
            self.build,
            if self.root { ", root" } else { "" },
            self.loadavg_start[0],
            self.loadavg_start[1],
            self.loadavg_start[2],
            self.loadavg_end[0],
            self.loadavg_end[1],
            self.loadavg_end[2],
            self.compilers_running_start,
            self.compilers_running_end,
            self.kernel
        )
    }
}

/// The scheduling a section asks for, for the reports.
pub fn sched_json(s: &hfpc_config::SchedConfig) -> serde_json::Value {
    serde_json::json!({
        "policy": if s.fifo_priority.is_some() { "SCHED_FIFO" } else { "SCHED_OTHER" },
        "fifo_priority": s.fifo_priority,
        "cpu": s.cpu,
        "mlockall": s.mlockall,
        "idle_exit_latency_max_s": s.idle_exit_latency_max_s,
    })
}

/// Logging of the benchmark children: warnings only (refused scheduling is reported).
pub fn init_child_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Read a JSON document written by a child.
pub fn read_json(path: &Path) -> Result<serde_json::Value, BenchError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| BenchError::Child(format!("{}: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| BenchError::Child(format!("{}: {e}", path.display())))
}

/// Parse the last line of a child's stdout as JSON.
pub fn parse_child_json(what: &str, stdout: &[u8]) -> Result<serde_json::Value, BenchError> {
    let text = String::from_utf8_lossy(stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .ok_or_else(|| BenchError::Child(format!("{what} printed nothing")))?;
    serde_json::from_str(line).map_err(|e| BenchError::Child(format!("{what}: bad output: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_ratio_and_rates() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
        assert_eq!(ratio(3.0, 2.0), Some(1.5));
        assert_eq!(ratio(3.0, 0.0), None);
        assert_eq!(per_1e5(3, 300_000), 1.0);
        assert!(
            per_1e5(3, 0).is_nan(),
            "no cycles is no rate, not a perfect one"
        );
    }

    #[test]
    fn prefixes_are_unique() {
        assert_ne!(unique_prefix("a"), unique_prefix("a"));
    }
}
