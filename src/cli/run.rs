//! `hfpc run`: the paper's experiment across three processes.
//!
//! ```text
//! hfpc run --config config/paper.toml [--mode lockstep|realtime] [--duration S]
//!          [--set key=value]... --out DIR
//! ```
//! Starts `hfpc-estimator`, `hfpc-controller` and `hfpc-plant` (found next to this executable)
//! in that order, each only once the previous one reports `ready` on its diagnostics service;
//! shows progress while the run lasts; when the plant and the controller report `finished`,
//! stops the three with SIGTERM, then writes `DIR/summary.json` (the keys of `hfpc simulate`
//! plus `mode` and `timing`: per service cycles, period, wakeup latency, execution time,
//! sample→command latency percentiles, deadline misses, stale and refused inputs, status flags;
//! `timing.controller.cycle`: the controller's split of its cycle, also in
//! `DIR/controller_cycle.json`), `DIR/telemetry.csv` (recorded by the controller) and the
//! figures.
//!
//! Exit codes: 0 done, 1 a service failed or timed out, or interrupted (SIGINT/SIGTERM: the
//! summary of the part that ran is written, `"interrupted": true`), 2 bad arguments or configuration,
//! 3 a service of this deployment is already running, 4 a fault was latched during the run.

use hfpc_bus::*;
use hfpc_config::Config;
use hfpc_rt::report::{fault_names, flag_names, CycleProfile, ServiceTiming};
use hfpc_rt::{monotonic_ns, signals};
use hfpc_services::{run_duration_s, Mode, EXIT_ALREADY_RUNNING};
use iceoryx2::prelude::PortFactory as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::Duration;

/// How long the estimator may take, after the plant and the controller are done, to report
/// `finished` (ns): a few periods of its own timer.
const ESTIMATOR_GRACE_NS: u64 = 100_000_000;

/// Arguments of `hfpc run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Deployment configuration (TOML).
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Override a config value, passed on to every service (repeatable).
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
    /// Scenario (`--set scenario.kind=...`, passed on to every service like any override).
    #[arg(long, value_enum)]
    pub scenario: Option<crate::cli::simulate::ScenarioArg>,
    /// lockstep (simulated time, deterministic) | realtime.
    #[arg(long, default_value = "realtime")]
    pub mode: Mode,
    /// Run length (s); default: experiment.duration_s, else the reference's duration.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Time a service may take to report ready (s).
    #[arg(long, default_value_t = 30.0)]
    pub ready_timeout: f64,
    /// Directory of the service executables (default: the directory of `hfpc`).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
    /// Record every message of the run to this MCAP file (as `hfpc record`; report in
    /// `DIR/recording.json`).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Serve the live Foxglove view of the run on this address (default 127.0.0.1:8765;
    /// `hfpc view`, docs/telemetry.md); its report goes to `DIR/viewer.json`.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = hfpc_view::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
    /// With `--foxglove`: wait up to this many seconds for a client to subscribe to the link
    /// frames before starting the services (default: start at once).
    #[arg(long, value_name = "S")]
    pub foxglove_wait: Option<f64>,
    /// Who plays the plant: `hfpc-plant` started here, or an external driver (started
    /// separately, e.g. drivers/mujoco; docs/driver.md) that the launcher waits for.
    #[arg(long, value_enum, default_value = "internal")]
    pub plant: PlantSource,
    /// `--plant external`: time to wait for the driver to report ready (s).
    #[arg(long, default_value_t = 600.0)]
    pub driver_timeout: f64,
}

/// Who plays the plant in `hfpc run`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlantSource {
    /// `hfpc-plant`, started and stopped by the launcher.
    Internal,
    /// A driver process started separately (docs/driver.md); not started or stopped here.
    External,
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad configuration or arguments.
    #[error("{0}")]
    Config(String),
    /// A service failed, exited or timed out.
    #[error("{0}")]
    Service(String),
    /// A service of this deployment is already running.
    #[error("{0}")]
    AlreadyRunning(String),
    /// Bus failure.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// Output failure.
    #[error("{0}")]
    Output(String),
    /// Interrupted by SIGINT/SIGTERM.
    #[error("interrupted")]
    Interrupted,
}

struct Daemon {
    role: Role,
    /// `None`: an external driver (not our child).
    child: Option<Child>,
    sub: Sub<NodeDiagnostics>,
    service: PubSub<NodeDiagnostics>,
    latest: Option<NodeDiagnostics>,
}

impl Daemon {
    fn poll(&mut self) -> Result<(), RunError> {
        let mut d = None;
        take_latest(&self.sub, &mut d)?;
        if let Some(d) = d {
            // Only this child's messages (a stale history sample of an earlier run differs in pid).
            match &self.child {
                Some(c) if d.pid != c.id() => {}
                _ => self.latest = Some(d),
            }
        }
        Ok(())
    }
    fn state(&self) -> Option<ServiceState> {
        self.latest.map(|d| d.service_state())
    }
    fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }
}

fn terminate(d: &mut Daemon, timeout: Duration) -> Option<std::process::ExitStatus> {
    if let Some(s) = d.exited() {
        return Some(s);
    }
    let pid = d.child.as_ref()?.id();
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGTERM);
    }
    let start = monotonic_ns();
    while monotonic_ns() - start < timeout.as_nanos() as u64 {
        if let Some(s) = d.exited() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    tracing::warn!(role = d.role.name(), "did not stop on SIGTERM; killing it");
    let c = d.child.as_mut()?;
    let _ = c.kill();
    c.wait().ok()
}

fn stop_all(daemons: &mut [Daemon]) -> Vec<(Role, Option<std::process::ExitStatus>)> {
    // The plant first (no more samples), then the controller, then the estimator.
    let mut out = Vec::new();
    for d in daemons.iter_mut().rev() {
        if d.child.is_some() {
            out.push((d.role, terminate(d, Duration::from_secs(3))));
        }
    }
    out
}

fn bin_dir(a: &RunArgs) -> Result<PathBuf, RunError> {
    if let Some(d) = &a.bin_dir {
        return Ok(d.clone());
    }
    let exe = std::env::current_exe()
        .map_err(|e| RunError::Config(format!("cannot locate the hfpc executable: {e}")))?;
    exe.parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| RunError::Config("the hfpc executable has no directory".into()))
}

/// What every child gets.
struct Launch<'a> {
    dir: &'a Path,
    args: &'a RunArgs,
    config: &'a Path,
    duration_s: f64,
    out: &'a Path,
    node: &'a IoxNode,
    names: &'a ServiceNames,
}

fn spawn(role: Role, l: &Launch<'_>) -> Result<Daemon, RunError> {
    let (dir, a, config, duration_s, out, node, names) = (
        l.dir,
        l.args,
        l.config,
        l.duration_s,
        l.out,
        l.node,
        l.names,
    );
    let exe = dir.join(role.executable());
    if !exe.is_file() {
        return Err(RunError::Config(format!(
            "{} not found in {} (build it with `cargo build --bins`, or pass --bin-dir)",
            role.executable(),
            dir.display()
        )));
    }
    let service = open_latest::<NodeDiagnostics>(node, &names.diagnostics(role))?;
    let sub = create_subscriber(&service)?;
    let mut cmd = Command::new(&exe);
    cmd.arg("--config").arg(config);
    for s in &a.set {
        cmd.arg("--set").arg(s);
    }
    cmd.args(["--mode", a.mode.name()]);
    cmd.arg("--duration").arg(format!("{duration_s}"));
    if role == Role::Controller {
        cmd.arg("--telemetry").arg(out.join("telemetry.csv"));
        cmd.arg("--profile").arg(out.join(CYCLE_PROFILE));
    }
    cmd.stdin(Stdio::null());
    // Each service logs to DIR/logs/<service>.log so the terminal shows only the launcher's
    // progress; a failing service's log tail is shown with the error (see `log_tail`).
    let log_path = log_file(out, role);
    let log = std::fs::File::create(&log_path)
        .map_err(|e| RunError::Output(format!("{}: {e}", log_path.display())))?;
    let log_err = log
        .try_clone()
        .map_err(|e| RunError::Output(format!("{}: {e}", log_path.display())))?;
    cmd.stdout(Stdio::from(log)).stderr(Stdio::from(log_err));
    die_with_launcher(&mut cmd);
    let child = cmd
        .spawn()
        .map_err(|e| RunError::Service(format!("cannot start {}: {e}", exe.display())))?;
    Ok(Daemon {
        role,
        child: Some(child),
        sub,
        service,
        latest: None,
    })
}

/// A service started here stops when the launcher dies, however it dies (`kill -9` included):
/// the kernel sends it SIGTERM (`PR_SET_PDEATHSIG`), on which every service leaves its loop
/// with the drives disabled (0 V) and exits 0. Services started by systemd (`deploy/`) are not
/// children of a launcher and stay independent.
fn die_with_launcher(cmd: &mut Command) {
    use std::os::unix::process::CommandExt as _;
    let launcher = std::process::id() as libc::pid_t;
    // SAFETY: between fork and exec only async-signal-safe calls (prctl, getppid).
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGTERM as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            // The launcher may have died between fork and prctl: then the signal never comes.
            if libc::getppid() != launcher {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}

/// Log file of one service in the output directory.
fn log_file(out: &Path, role: Role) -> PathBuf {
    out.join("logs").join(format!("{}.log", role.executable()))
}

/// The last lines of a service's log, indented, for error messages.
fn log_tail(out: &Path, role: Role, lines: usize) -> String {
    let path = log_file(out, role);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return String::new();
    };
    let all: Vec<&str> = text.lines().collect();
    let tail = &all[all.len().saturating_sub(lines)..];
    if tail.is_empty() {
        return String::new();
    }
    format!(
        "\n  last lines of {}:\n    {}",
        path.display(),
        tail.join("\n    ")
    )
}

fn check_alive(d: &mut Daemon) -> Result<(), RunError> {
    if d.child.is_none()
        && d.latest.is_some()
        && d.service.dynamic_config().number_of_publishers() == 0
    {
        return Err(RunError::Service(format!(
            "the external {} driver went away (no publisher on its diagnostics service)",
            d.role.name()
        )));
    }
    if let Some(s) = d.exited() {
        if s.code() == Some(EXIT_ALREADY_RUNNING as i32) {
            return Err(RunError::AlreadyRunning(format!(
                "{} refused to start: another instance of this deployment is running",
                d.role.executable()
            )));
        }
        return Err(RunError::Service(format!(
            "{} exited early ({s})",
            d.role.executable()
        )));
    }
    Ok(())
}

fn wait_ready(d: &mut Daemon, timeout_s: f64) -> Result<(), RunError> {
    let start = monotonic_ns();
    loop {
        d.poll()?;
        if d.state().is_some() {
            return Ok(());
        }
        check_alive(d)?;
        if signals::termination_requested() {
            return Err(RunError::Interrupted);
        }
        if (monotonic_ns() - start) as f64 * 1e-9 > timeout_s {
            return Err(RunError::Service(format!(
                "{} did not report ready within {timeout_s} s",
                d.role.executable()
            )));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// `--plant external`: subscribe to the plant's diagnostics and wait until a driver reports
/// `ready` (or `running`); a driver still in `finished`/`fault` from an earlier run is refused.
fn wait_external(role: Role, l: &Launch<'_>) -> Result<Daemon, RunError> {
    let a = l.args;
    let service = open_latest::<NodeDiagnostics>(l.node, &l.names.diagnostics(role))?;
    let sub = create_subscriber(&service)?;
    let mut d = Daemon {
        role,
        child: None,
        sub,
        service,
        latest: None,
    };
    if !a.quiet {
        let mut sets = String::new();
        for s in &a.set {
            sets.push_str(&format!(" --set '{s}'"));
        }
        eprintln!(
            "hfpc run: waiting up to {:.0} s for an external plant driver on `{}`, e.g.\n  \
             python3 drivers/mujoco/hfpc_mujoco_driver.py --config {} --mode {} --duration {}{sets}",
            a.driver_timeout,
            l.names.diagnostics(role),
            l.config.display(),
            a.mode.name(),
            l.duration_s
        );
    }
    let start = monotonic_ns();
    loop {
        d.poll()?;
        match d.state() {
            Some(ServiceState::Ready | ServiceState::Running) => return Ok(d),
            Some(s @ (ServiceState::Finished | ServiceState::Fault)) => {
                let pid = d.latest.map(|x| x.pid).unwrap_or(0);
                return Err(RunError::AlreadyRunning(format!(
                    "a plant driver (pid {pid}) from an earlier run is still up in state `{}`; \
                     stop it and start a new one",
                    s.name()
                )));
            }
            _ => {}
        }
        if signals::termination_requested() {
            return Err(RunError::Interrupted);
        }
        if (monotonic_ns() - start) as f64 * 1e-9 > a.driver_timeout {
            return Err(RunError::Service(format!(
                "no plant driver reported ready on `{}` within {} s",
                l.names.diagnostics(role),
                a.driver_timeout
            )));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Run `hfpc run`.
pub fn run(a: &RunArgs) -> ExitCode {
    let _ = signals::install();
    hfpc_rt::process::init_logging(hfpc_config::LogFormat::Human);
    let mut a = a.clone();
    if let Some(s) = a.scenario {
        a.set.push(s.set());
    }
    let a = &a;
    match run_inner(a) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("hfpc run: {e}");
            ExitCode::from(match e {
                RunError::Config(_) => 2,
                RunError::AlreadyRunning(_) => 3,
                _ => 1,
            })
        }
    }
}

fn run_inner(a: &RunArgs) -> Result<u8, RunError> {
    let mut cfg = Config::load(&a.config, &a.set).map_err(|e| RunError::Config(e.to_string()))?;
    // The services resolve the actuation delay for their `--mode` the same way.
    cfg.resolve_mode(a.mode == Mode::Realtime);
    let duration_s =
        run_duration_s(&cfg, a.duration).map_err(|e| RunError::Config(e.to_string()))?;
    // Nothing starts on a bad configuration or robot file: build every core here first.
    preflight(&cfg, a.plant)?;
    hfpc_experiment::prepare_output_dir(&a.out).map_err(|e| RunError::Output(e.to_string()))?;
    let config = std::fs::canonicalize(&a.config)
        .map_err(|e| RunError::Config(format!("{}: {e}", a.config.display())))?;
    let out = std::fs::canonicalize(&a.out)
        .map_err(|e| RunError::Output(format!("{}: {e}", a.out.display())))?;
    std::fs::create_dir_all(out.join("logs"))
        .map_err(|e| RunError::Output(format!("{}: {e}", out.join("logs").display())))?;
    let telemetry = out.join("telemetry.csv");
    let _ = std::fs::remove_file(&telemetry);
    let _ = std::fs::remove_file(out.join(CYCLE_PROFILE));
    let dir = bin_dir(a)?;
    let names = ServiceNames::new(&cfg.runtime.service_root);
    let node = create_node(
        &format!("hfpc-run-{}", std::process::id()),
        cfg.runtime.iceoryx2_prefix.as_deref(),
    )?;

    // The recorder subscribes before any service starts, so it gets every message.
    let recorder = match &a.record {
        Some(file) => Some(
            crate::cli::record::start_for_run(&cfg, (&a.config, &a.set), a.mode, duration_s, file)
                .map_err(RunError::Output)?,
        ),
        None => None,
    };
    let viewer =
        crate::cli::view::start_for_run(a.foxglove.as_deref(), a.foxglove_wait, a.mode, &cfg)
            .map_err(RunError::Config)?;
    let launch = Launch {
        dir: &dir,
        args: a,
        config: &config,
        duration_s,
        out: &out,
        node: &node,
        names: &names,
    };
    let mut daemons: Vec<Daemon> = Vec::new();
    let result = (|| -> Result<(), RunError> {
        for role in [Role::Estimator, Role::Controller, Role::Plant] {
            if role == Role::Plant && a.plant == PlantSource::External {
                daemons.push(wait_external(role, &launch)?);
                if !a.quiet {
                    eprintln!("hfpc run: external plant driver ready");
                }
                continue;
            }
            let mut d = spawn(role, &launch)?;
            let r = wait_ready(&mut d, a.ready_timeout);
            daemons.push(d);
            r?;
            if !a.quiet {
                eprintln!("hfpc run: {} ready", role.executable());
            }
        }
        supervise(&mut daemons, a, duration_s)
    })();
    for d in daemons.iter_mut() {
        let _ = d.poll();
    }
    let finals: Vec<(Role, Option<NodeDiagnostics>)> =
        daemons.iter().map(|d| (d.role, d.latest)).collect();
    let exits = stop_all(&mut daemons);
    if let Some(v) = viewer {
        crate::cli::view::finish_for_run(v, &out).map_err(RunError::Output)?;
    }
    // A recording that failed (a full disk) costs the recording, not the run: the file is
    // readable up to its last complete chunk and the run's own outputs are still written.
    if let Some(r) = recorder {
        if let Err(e) = crate::cli::record::finish_for_run(r, &out, a.quiet) {
            eprintln!(
                "hfpc run: the recording failed ({e}); the run went on, the file is readable up \
                 to its last complete chunk"
            );
        }
    }
    // Ctrl-C (or SIGTERM) mid-run: the services stopped cleanly and the controller wrote the
    // telemetry of the part that ran; its summary and figures are written, marked interrupted.
    let interrupted = matches!(result, Err(RunError::Interrupted));
    if let Err(e) = result.or_else(|e| match e {
        RunError::Interrupted => Ok(()),
        other => Err(other),
    }) {
        let tails: String = exits
            .iter()
            .map(|(role, _)| log_tail(&out, *role, 8))
            .collect();
        return Err(match e {
            RunError::Service(m) => RunError::Service(format!("{m}{tails}")),
            other => other,
        });
    }
    let mut unclean = Vec::new();
    for (role, status) in &exits {
        match status {
            Some(s) if s.success() => {}
            Some(s) if s.code() == Some(hfpc_services::EXIT_FAULT as i32) => {}
            other => unclean.push(format!("{} ({other:?})", role.executable())),
        }
    }
    if !unclean.is_empty() {
        return Err(RunError::Service(format!(
            "services did not exit cleanly: {}",
            unclean.join(", ")
        )));
    }
    let faulted = finals
        .iter()
        .any(|(_, d)| d.map(|d| d.fault_bits & FAULTS_FATAL != 0).unwrap_or(false));
    let mut timing = timing_json(&finals);
    // The controller's own split of its cycle, written when its run was over.
    if let Some(cycle) = std::fs::read(out.join(CYCLE_PROFILE))
        .ok()
        .and_then(|b| serde_json::from_slice::<CycleProfile>(&b).ok())
    {
        if let Some(c) = timing.get_mut("controller").and_then(|c| c.as_object_mut()) {
            c.insert("cycle".into(), serde_json::json!(cycle));
        }
    }
    let fault = finals
        .iter()
        .filter_map(|(role, d)| {
            let bits = d.map(|d| d.fault_bits & FAULTS_FATAL)?;
            (bits != 0).then(|| format!("{}: {}", role.name(), fault_names(bits).join(", ")))
        })
        .collect::<Vec<_>>();
    let fault = (!fault.is_empty()).then(|| fault.join("; "));
    let written = (telemetry.is_file() || !interrupted).then(|| {
        let end = crate::cli::run_summary::End { fault, interrupted };
        crate::cli::run_summary::write(&cfg, a.duration, a.mode, &out, &telemetry, timing, end)
    });
    let report = match written {
        Some(r) => r.map_err(RunError::Output)?,
        // Interrupted before the controller ran: there is nothing to summarise.
        None => return Err(RunError::Interrupted),
    };
    if !a.quiet {
        println!("{report}");
        println!(
            "wrote summary.json, telemetry.csv, controller_cycle.json, figures and logs/ to {}",
            out.display()
        );
    }
    if interrupted {
        eprintln!(
            "hfpc run: interrupted; summary.json (\"interrupted\": true) and the figures cover \
             the part that ran"
        );
        return Err(RunError::Interrupted);
    }
    Ok(if faulted {
        hfpc_services::EXIT_FAULT
    } else {
        0
    })
}

/// Build the cores of the services from the configuration (model, reference, start state,
/// controller, estimator), as the services will: a bad value or robot file is reported here,
/// naming the key, before any process starts.
fn preflight(cfg: &Config, plant: PlantSource) -> Result<(), RunError> {
    hfpc_services::wiring::preflight(cfg, plant == PlantSource::Internal).map_err(|(role, e)| {
        RunError::Config(format!("{} would refuse it: {e}", role.executable()))
    })
}

/// The controller's cycle profile in the output directory (`hfpc-controller --profile`).
const CYCLE_PROFILE: &str = "controller_cycle.json";

fn timing_json(finals: &[(Role, Option<NodeDiagnostics>)]) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for (role, d) in finals {
        let v = match d {
            Some(d) => {
                let mut v =
                    serde_json::to_value(ServiceTiming::from(d)).unwrap_or(serde_json::Value::Null);
                if let serde_json::Value::Object(o) = &mut v {
                    o.insert("state".into(), d.service_state().name().into());
                    o.insert(
                        "faults".into(),
                        serde_json::json!(fault_names(d.fault_bits)),
                    );
                    o.insert("faults_latched".into(), d.faults_latched.into());
                    o.insert("flags".into(), serde_json::json!(flag_names(d.flags)));
                }
                v
            }
            None => serde_json::Value::Null,
        };
        m.insert(role.name().to_string(), v);
    }
    serde_json::Value::Object(m)
}

/// Wait for the end of the run, showing progress.
fn supervise(daemons: &mut [Daemon], a: &RunArgs, duration_s: f64) -> Result<(), RunError> {
    let start = monotonic_ns();
    // Real time: the run's length plus start-up margin; lockstep: generous (slow machines).
    let limit_s = match a.mode {
        Mode::Realtime => duration_s + 30.0,
        Mode::Lockstep => 120.0 + 60.0 * duration_s,
    };
    let mut last_print = 0_u64;
    // When the plant and the controller had both reported `finished` (or a fault).
    let mut ended_at: Option<u64> = None;
    use std::io::IsTerminal as _;
    let tty = std::io::stderr().is_terminal();
    let print_every_ns = if tty { 250_000_000 } else { 2_000_000_000 };
    loop {
        for d in daemons.iter_mut() {
            d.poll()?;
            check_alive(d)?;
        }
        let done = |r: Role| {
            daemons.iter().any(|d| {
                d.role == r
                    && matches!(
                        d.state(),
                        Some(ServiceState::Finished | ServiceState::Fault)
                    )
            })
        };
        // The estimator answers the last signals at its own offset within the period (real
        // time) or on their event: it gets a short grace to report `finished` too before all
        // are stopped (no signals follow a last command that missed its latch, so it may not).
        let estimator_done = done(Role::Estimator)
            || !daemons.iter().any(|d| d.role == Role::Estimator)
            || ended_at.is_some_and(|t| monotonic_ns().saturating_sub(t) > ESTIMATOR_GRACE_NS);
        if done(Role::Plant) && done(Role::Controller) && ended_at.is_none() {
            ended_at = Some(monotonic_ns());
        }
        if ended_at.is_some() && estimator_done {
            if !a.quiet && tty {
                eprintln!();
            }
            return Ok(());
        }
        if signals::termination_requested() {
            return Err(RunError::Interrupted);
        }
        let now = monotonic_ns();
        if (now - start) as f64 * 1e-9 > limit_s {
            return Err(RunError::Service(format!(
                "the run did not finish within {limit_s:.0} s"
            )));
        }
        if !a.quiet && now - last_print > print_every_ns {
            last_print = now;
            let mut line = String::new();
            for d in daemons.iter() {
                if let Some(x) = d.latest {
                    line.push_str(&format!(
                        " {} {} t={:.2}s cyc={} miss={}",
                        d.role.name(),
                        x.service_state().name(),
                        x.header.sim_time_s,
                        x.cycles,
                        x.deadline_misses
                    ));
                }
            }
            if tty {
                eprint!("\rhfpc run [{}] {duration_s:.2} s:{line}   ", a.mode.name());
                let _ = std::io::stderr().flush();
            } else {
                eprintln!("hfpc run [{}] {duration_s:.2} s:{line}", a.mode.name());
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
