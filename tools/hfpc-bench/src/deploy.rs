//! One deployment run for the benchmarks: `hfpc run` as a child process in its own iceoryx2
//! prefix, watched from here through the services' diagnostics, so that the benchmark knows
//! the services' pids (CPU from `/proc/<pid>/stat`), the instants the plant started cycling and
//! finished (each stamped by the plant when it published the state change), and can start a
//! reference probe at the instant the run starts.

use super::probe::{self, ProbeResult};
use super::{exe, read_json, unique_prefix, BenchError};
use hfpc_bus::*;
use hfpc_rt::monotonic_ns;
use hfpc_services::Mode;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// What to run.
#[derive(Debug, Clone)]
pub struct DeploySpec {
    /// Configuration file.
    pub config: PathBuf,
    /// Overrides (the prefix is added here).
    pub sets: Vec<String>,
    /// Lockstep or real time.
    pub mode: Mode,
    /// Run length (s); `None`: the reference's own length (the main command as a user runs it).
    pub duration_s: Option<f64>,
    /// Output directory of `hfpc run` (created).
    pub out: PathBuf,
    /// Start a reference probe (with the controller's scheduling) when the plant starts.
    pub probe: bool,
    /// Real time: relax the watchdog and the stale-input stop ([`RELAXED_LIMITS`]) so that a
    /// host stall cannot end a timing measurement; `false` for runs about completion.
    pub relax_limits: bool,
}

/// CPU time of the processes over the run (from `/proc/<pid>/stat`, utime + stime).
#[derive(Debug, Clone, Serialize)]
pub struct CpuUse {
    /// Wall time between the two readings (s).
    pub wall_s: f64,
    /// Share of one core per service (0.25 = 25 % of one core).
    pub per_service: BTreeMap<&'static str, f64>,
    /// Sum over the three services.
    pub services_total: f64,
    /// The `hfpc run` launcher (not a service; shown for completeness).
    pub launcher: f64,
    /// Clock ticks per second of the readings (their resolution).
    pub clock_ticks_per_s: i64,
}

/// Resident memory of one service over the cycling phase (`/proc/<pid>/status` VmRSS, read
/// every [`RSS_EVERY_NS`]).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RssSeries {
    /// Readings.
    pub samples: usize,
    /// First reading (kB).
    pub start_kb: u64,
    /// Last reading (kB).
    pub end_kb: u64,
    /// Largest reading (kB).
    pub max_kb: u64,
    /// Least-squares slope of RSS over time (kB/s): 0 for a flat memory.
    pub slope_kb_per_s: f64,
    /// Time between the first and the last reading (s).
    pub span_s: f64,
}

/// RSS readings interval (ns).
pub const RSS_EVERY_NS: u64 = 1_000_000_000;

/// VmRSS of a process (kB; `None` when it is gone).
pub fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

impl RssSeries {
    /// Summary of readings (t s, kB); `None` when there are none.
    pub fn of(readings: &[(f64, u64)]) -> Option<RssSeries> {
        let (first, last) = (readings.first()?, readings.last()?);
        let n = readings.len() as f64;
        let mt = readings.iter().map(|r| r.0).sum::<f64>() / n;
        let mk = readings.iter().map(|r| r.1 as f64).sum::<f64>() / n;
        let sxx: f64 = readings.iter().map(|r| (r.0 - mt).powi(2)).sum();
        let sxy: f64 = readings
            .iter()
            .map(|r| (r.0 - mt) * (r.1 as f64 - mk))
            .sum();
        Some(RssSeries {
            samples: readings.len(),
            start_kb: first.1,
            end_kb: last.1,
            max_kb: readings.iter().map(|r| r.1).max().unwrap_or(0),
            slope_kb_per_s: if sxx > 0.0 { sxy / sxx } else { 0.0 },
            span_s: last.0 - first.0,
        })
    }
}

/// A finished deployment run.
#[derive(Debug, Clone)]
pub struct DeployResult {
    /// `summary.json` of the run.
    pub summary: serde_json::Value,
    /// Wall time of the `hfpc run` command, start to exit (s).
    pub wall_s: f64,
    /// Plant `running` → plant and controller `finished` (s), from the plant's stamps.
    pub cycling_s: Option<f64>,
    /// CPU of the services over the cycling phase.
    pub cpu: Option<CpuUse>,
    /// Resident memory of every service over the cycling phase.
    pub rss: BTreeMap<&'static str, RssSeries>,
    /// The probe run during the cycling phase (when asked for).
    pub probe: Option<ProbeResult>,
    /// The run faulted (`hfpc run` exit 4, with its summary): the faults it names. A faulted
    /// run is a result of the benchmark, counted and reported, not a reason to stop.
    pub fault: Option<String>,
}

fn clk_tck() -> i64 {
    // SAFETY: sysconf has no preconditions.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 {
        t as i64
    } else {
        100
    }
}

/// utime + stime of a process in clock ticks (`None` when it is gone).
pub fn cpu_ticks(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces) in parentheses.
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // rest[0] is field 3 (state); utime = field 14, stime = field 15.
    let utime: u64 = f.get(11)?.parse().ok()?;
    let stime: u64 = f.get(12)?.parse().ok()?;
    Some(utime + stime)
}

/// (instant ns, (role, pid, ticks) per service, launcher ticks).
type CpuReading = (u64, Vec<(Role, u32, u64)>, u64);

struct Watch {
    role: Role,
    sub: Sub<NodeDiagnostics>,
    latest: Option<NodeDiagnostics>,
}

fn done(d: &Option<NodeDiagnostics>) -> Option<u64> {
    d.filter(|d| {
        matches!(
            d.service_state(),
            ServiceState::Finished | ServiceState::Fault
        )
    })
    .map(|d| d.header.sent_ns)
}

/// The safety limits a real-time benchmark run relaxes (before the user's `--set`, which win):
/// a benchmark measures timing, and a host stall of tens of ms (normal on a shared VM) that trips
/// the 20-command watchdog or the 50 ms stale-input stop would end the run without a report, so
/// only stall-free runs would ever be published. Stalls still show in the figures (missed
/// commands, stale inputs, latency maxima); the limits used are in the report.
pub const RELAXED_LIMITS: [&str; 2] = [
    "runtime.watchdog_missed_commands=1000000",
    "safety.max_input_age_s=10",
];

/// Run `hfpc run` once and watch it.
pub fn run(spec: &DeploySpec) -> Result<DeployResult, BenchError> {
    let mut sets: Vec<String> = Vec::new();
    if spec.mode == Mode::Realtime && spec.relax_limits {
        sets.extend(RELAXED_LIMITS.iter().map(|s| s.to_string()));
    }
    sets.extend(spec.sets.iter().cloned());
    let cfg = hfpc_config::Config::load(&spec.config, &sets)
        .map_err(|e| BenchError::Config(e.to_string()))?;
    let probe_s = hfpc_services::run_duration_s(&cfg, spec.duration_s)
        .map_err(|e| BenchError::Config(e.to_string()))?;
    let prefix = unique_prefix(spec.mode.name());
    sets.push(format!("runtime.iceoryx2_prefix={prefix}"));
    std::fs::create_dir_all(&spec.out)
        .map_err(|e| BenchError::Io(format!("{}: {e}", spec.out.display())))?;
    let log_path = spec.out.join("run.log");
    let log = std::fs::File::create(&log_path)
        .map_err(|e| BenchError::Io(format!("{}: {e}", log_path.display())))?;

    let names = ServiceNames::new(&cfg.runtime.service_root);
    let node = create_node(
        &format!("hfpc-bench-{}", std::process::id()),
        Some(prefix.as_str()),
    )?;
    let mut watches = Vec::new();
    for role in Role::ALL {
        let service = open_latest::<NodeDiagnostics>(&node, &names.diagnostics(role))?;
        watches.push(Watch {
            role,
            sub: create_subscriber(&service)?,
            latest: None,
        });
    }

    let mut cmd = Command::new(exe()?);
    cmd.arg("run").arg("--config").arg(&spec.config);
    for s in &sets {
        cmd.arg("--set").arg(s);
    }
    cmd.args(["--mode", spec.mode.name(), "--quiet"]);
    if let Some(d) = spec.duration_s {
        cmd.arg("--duration").arg(format!("{d}"));
    }
    cmd.arg("--out")
        .arg(&spec.out)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::from(log));
    let t_start = monotonic_ns();
    let mut child = cmd
        .spawn()
        .map_err(|e| BenchError::Child(format!("cannot start hfpc run: {e}")))?;
    let launcher_pid = child.id();

    let mut running_ns: Option<u64> = None;
    let mut finished_ns: Option<u64> = None;
    let mut cpu_start: Option<CpuReading> = None;
    let mut cpu_end: Option<CpuReading> = None;
    let mut probe_child = None;
    let mut rss: BTreeMap<&'static str, Vec<(f64, u64)>> = BTreeMap::new();
    let mut next_rss_ns = 0_u64;
    let snapshot = |ws: &[Watch]| -> Vec<(Role, u32, u64)> {
        ws.iter()
            .filter_map(|w| {
                let pid = w.latest?.pid;
                Some((w.role, pid, cpu_ticks(pid)?))
            })
            .collect()
    };
    let status = loop {
        for w in watches.iter_mut() {
            let mut d = None;
            take_latest(&w.sub, &mut d)?;
            if d.is_some() {
                w.latest = d;
            }
        }
        let plant = watches[0].latest;
        if running_ns.is_none() {
            if let Some(p) = plant.filter(|p| p.service_state() == ServiceState::Running) {
                running_ns = Some(p.header.sent_ns);
                if spec.probe {
                    probe_child = Some(probe::spawn(
                        &spec.config,
                        &sets,
                        Role::Controller,
                        probe_s,
                    )?);
                }
                cpu_start = Some((
                    monotonic_ns(),
                    snapshot(&watches),
                    cpu_ticks(launcher_pid).unwrap_or(0),
                ));
            }
        }
        if finished_ns.is_none() {
            if let (Some(a), Some(b)) = (done(&watches[0].latest), done(&watches[1].latest)) {
                finished_ns = Some(a.max(b));
                cpu_end = Some((
                    monotonic_ns(),
                    snapshot(&watches),
                    cpu_ticks(launcher_pid).unwrap_or(0),
                ));
            }
        }
        if let (Some(t_run), None) = (running_ns, finished_ns) {
            let now = monotonic_ns();
            if now >= next_rss_ns {
                next_rss_ns = now + RSS_EVERY_NS;
                for w in &watches {
                    if let Some(kb) = w.latest.and_then(|d| rss_kb(d.pid)) {
                        rss.entry(w.role.name())
                            .or_default()
                            .push((now.saturating_sub(t_run) as f64 * 1e-9, kb));
                    }
                }
            }
        }
        match child.try_wait() {
            Ok(Some(s)) => break s,
            Ok(None) => {}
            Err(e) => return Err(BenchError::Child(format!("hfpc run: {e}"))),
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let wall_s = (monotonic_ns() - t_start) as f64 * 1e-9;
    let probe = match probe_child {
        Some(p) => Some(probe::collect(p)?),
        None => None,
    };
    let summary_path = spec.out.join("summary.json");
    // Exit 4 = a fault latched; the run still wrote its summary (hfpc run).
    let faulted = status.code() == Some(4) && summary_path.exists();
    if !status.success() && !faulted {
        let tail = std::fs::read_to_string(&log_path).unwrap_or_default();
        let tail: Vec<&str> = tail.lines().rev().take(8).collect();
        return Err(BenchError::Child(format!(
            "hfpc run --mode {} failed ({status}); last lines of {}:\n{}",
            spec.mode.name(),
            log_path.display(),
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        )));
    }
    let summary = read_json(&summary_path)?;
    let fault = faulted.then(|| {
        summary["fault"]
            .as_str()
            .map_or_else(|| format!("{status}"), str::to_string)
    });
    let cycling_s = match (running_ns, finished_ns) {
        (Some(a), Some(b)) if b > a => Some((b - a) as f64 * 1e-9),
        _ => None,
    };
    let cpu = match (cpu_start, cpu_end) {
        (Some((t0, s0, l0)), Some((t1, s1, l1))) if t1 > t0 => {
            let tck = clk_tck();
            let wall = (t1 - t0) as f64 * 1e-9;
            let share = |ticks: u64| ticks as f64 / tck as f64 / wall;
            let mut per = BTreeMap::new();
            for (role, pid, end) in &s1 {
                if let Some((_, _, start)) = s0.iter().find(|(r, p, _)| r == role && p == pid) {
                    per.insert(role.name(), share(end.saturating_sub(*start)));
                }
            }
            let total: f64 = per.values().sum();
            Some(CpuUse {
                wall_s: wall,
                per_service: per,
                services_total: total,
                launcher: share(l1.saturating_sub(l0)),
                clock_ticks_per_s: tck,
            })
        }
        _ => None,
    };
    let rss = rss
        .iter()
        .filter_map(|(k, v)| Some((*k, RssSeries::of(v)?)))
        .collect();
    Ok(DeployResult {
        rss,
        summary,
        wall_s,
        cycling_s,
        cpu,
        probe,
        fault,
    })
}

/// A fresh sub-directory of the benchmark's work directory.
pub fn out_dir(work: &Path, tag: &str) -> PathBuf {
    work.join(unique_prefix(tag).trim_end_matches('_'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_ticks_of_this_process_and_of_no_process() {
        assert!(cpu_ticks(std::process::id()).is_some());
        assert_eq!(cpu_ticks(u32::MAX), None);
    }

    #[test]
    fn rss_of_this_process_and_its_slope() {
        assert!(rss_kb(std::process::id()).is_some_and(|kb| kb > 0));
        assert_eq!(rss_kb(u32::MAX), None);
        let flat = RssSeries::of(&[(0.0, 100), (1.0, 100), (2.0, 100)]).unwrap();
        assert_eq!(flat.slope_kb_per_s, 0.0);
        // 270 kB/s, the growth of a controller keeping its telemetry in memory.
        let grow: Vec<(f64, u64)> = (0..10).map(|i| (i as f64, 1000 + 270 * i)).collect();
        let g = RssSeries::of(&grow).unwrap();
        assert!((g.slope_kb_per_s - 270.0).abs() < 1e-9, "{g:?}");
        assert_eq!(
            (g.start_kb, g.end_kb, g.max_kb, g.samples),
            (1000, 3430, 3430, 10)
        );
        assert_eq!(RssSeries::of(&[]), None);
    }
}
