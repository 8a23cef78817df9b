//! The three service daemons (`hfpc-plant`, `hfpc-controller`, `hfpc-estimator`): transport
//! and timing around the node cores ([`crate::cores`]). The binaries in `services/` only
//! call [`main_for`].
//!
//! Timing contract and lockstep handshake: `docs/bus.md`.

pub mod controller;
pub mod estimator;
pub mod plant;

pub mod cores;
pub mod driver;
pub mod logging;
pub mod wiring;

use crate::cores::CoreError;
use hfpc_bus::{
    create_node, create_publisher, open_latest, publish, BusError, IoxNode, NodeDiagnostics, Pub,
    Role, ServiceNames, ServiceState, FAULTS_STOPPING, FLAG_LOCKSTEP, FLAG_OUTPUT_STOPPED,
};
use hfpc_config::{Config, ConfigError};
use hfpc_rt::sched::SchedOutcome;
use hfpc_rt::{monotonic_ns, s_to_ns, signals, DeadlineMonitor, NS_PER_S};
use std::path::PathBuf;
use std::process::ExitCode;

/// Exit code: configuration error.
pub const EXIT_CONFIG: u8 = 2;
/// Exit code: another instance of the role is running.
pub const EXIT_ALREADY_RUNNING: u8 = 3;
/// Exit code: a fault was latched during the run (plant watchdog, computation failure).
pub const EXIT_FAULT: u8 = 4;

/// How the services advance time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Simulated time; the plant advances one period only with the command for it.
    Lockstep,
    /// Wall-clock time; the plant is the clock master on absolute CLOCK_MONOTONIC deadlines.
    Realtime,
}

impl Mode {
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
}

/// Command line of every service.
#[derive(Debug, Clone, clap::Parser)]
pub struct ServiceArgs {
    /// Deployment configuration (TOML).
    #[arg(long)]
    pub config: PathBuf,
    /// Override a config key (`dotted.key=value`), repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Lockstep (simulated time, deterministic) or real time.
    #[arg(long, value_enum, default_value = "realtime")]
    pub mode: Mode,
    /// Run length (s); default: experiment.duration_s, else the reference's duration.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Controller only: write the run's telemetry CSV here when the run is over.
    #[arg(long)]
    pub telemetry: Option<PathBuf>,
}

/// Errors that end a service.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// Bad configuration or arguments.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Transport failure (or a second instance: [`BusError::AlreadyRunning`]).
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The node core failed.
    #[error("{source}")]
    Core {
        /// Role name.
        role: &'static str,
        /// Cause.
        source: CoreError,
    },
    /// Another setup error.
    #[error("{0}")]
    Setup(String),
}

impl ServiceError {
    /// Process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            // Cores are built from the config and the robot files before anything starts.
            ServiceError::Config(_) | ServiceError::Core { .. } => EXIT_CONFIG,
            ServiceError::Bus(BusError::AlreadyRunning { .. }) => EXIT_ALREADY_RUNNING,
            _ => 1,
        }
    }
}

/// Run length of the experiment (s): `--duration`, else `experiment.duration_s`, else the
/// reference's own duration (spec §4).
pub fn run_duration_s(cfg: &Config, arg: Option<f64>) -> Result<f64, ServiceError> {
    let d = match arg.or(cfg.experiment.duration_s) {
        Some(d) => d,
        None => crate::wiring::reference_duration_s(cfg).map_err(|e| {
            ServiceError::Config(ConfigError::Key {
                key: "task".into(),
                message: format!("reference duration: {e}"),
            })
        })?,
    };
    if !(d.is_finite() && d > 0.0) {
        return Err(ServiceError::Config(ConfigError::Key {
            key: "experiment.duration_s".into(),
            message: format!("(or --duration) must be > 0 s, got {d}"),
        }));
    }
    Ok(d)
}

/// Number of control periods of a run: round(duration / T).
pub fn run_periods(duration_s: f64, period_s: f64) -> u64 {
    ((duration_s / period_s).round() as u64).max(1)
}

/// What every service has: config, names, node, diagnostics.
pub struct Context {
    /// The configuration.
    pub cfg: Config,
    /// The arguments.
    pub args: ServiceArgs,
    /// Service names under `runtime.service_root`.
    pub names: ServiceNames,
    /// The iceoryx2 node.
    pub node: IoxNode,
    /// The role.
    pub role: Role,
    /// Control period (ns).
    pub period_ns: u64,
    /// Periods of the run.
    pub periods: u64,
    /// Diagnostics publisher.
    pub diag: Diagnostics,
}

impl Context {
    /// Load and check the configuration (nothing is opened on the bus), with the actuation
    /// delay resolved for `--mode` ([`Config::resolve_mode`]; the same in every process).
    pub fn load(args: &ServiceArgs) -> Result<Config, ServiceError> {
        let mut cfg = Config::load(&args.config, &args.set)?;
        cfg.resolve_mode(args.mode == Mode::Realtime);
        run_duration_s(&cfg, args.duration)?;
        // The whole deployment's config must be valid (the plant's start state too: every
        // service refuses a config that one of them would refuse).
        crate::wiring::preflight(&cfg, true).map_err(|(role, source)| ServiceError::Core {
            role: role.executable(),
            source,
        })?;
        Ok(cfg)
    }

    /// With a loaded config (and the role's core built from it, so a bad config or robot file
    /// starts nothing): clean up dead nodes, create the node and the diagnostics publisher
    /// (which refuses a second instance of the role).
    pub fn new(role: Role, args: ServiceArgs, cfg: Config) -> Result<Context, ServiceError> {
        let names = ServiceNames::new(&cfg.runtime.service_root);
        match hfpc_bus::cleanup_dead_nodes(cfg.runtime.iceoryx2_prefix.as_deref()) {
            Ok(0) => {}
            Ok(n) => tracing::warn!(
                removed = n,
                "removed the stale resources of dead nodes (a process of this deployment was killed)"
            ),
            Err(e) => tracing::warn!("dead-node cleanup failed: {e}"),
        }
        let node = create_node(
            &format!("hfpc-{}", role.name()),
            cfg.runtime.iceoryx2_prefix.as_deref(),
        )?;
        let period_ns = s_to_ns(cfg.controller.period_s);
        let duration = run_duration_s(&cfg, args.duration)?;
        let periods = run_periods(duration, cfg.controller.period_s);
        let diag = Diagnostics::new(&node, &names, role, &cfg, args.mode, period_ns)?;
        Ok(Context {
            cfg,
            args,
            names,
            node,
            role,
            period_ns,
            periods,
            diag,
        })
    }

    /// Scheduling section of this role.
    pub fn sched(&self) -> &hfpc_config::SchedConfig {
        match self.role {
            Role::Plant => &self.cfg.runtime.plant,
            Role::Controller => &self.cfg.runtime.controller,
            Role::Estimator => &self.cfg.runtime.estimator,
        }
    }

    /// Apply the role's scheduling (warns when refused) and record it in the flags.
    pub fn apply_sched(&mut self) -> SchedOutcome {
        let key = format!("runtime.{}", self.role.name());
        let s = hfpc_rt::sched::apply(&self.sched().clone(), self.role.name(), &key);
        self.diag.msg.flags |= s.flags();
        s
    }
}

/// The role's diagnostics publisher (rate `runtime.diagnostics_rate_hz`).
pub struct Diagnostics {
    publisher: Pub<NodeDiagnostics>,
    /// The message being built (state, fault bits, flags are set by the service).
    pub msg: NodeDiagnostics,
    interval_ns: u64,
    next_ns: u64,
}

impl Diagnostics {
    fn new(
        node: &IoxNode,
        names: &ServiceNames,
        role: Role,
        cfg: &Config,
        mode: Mode,
        period_ns: u64,
    ) -> Result<Diagnostics, ServiceError> {
        let service = open_latest::<NodeDiagnostics>(node, &names.diagnostics(role))?;
        let publisher = create_publisher(&service, role)?;
        let mut msg = NodeDiagnostics::new(role as u32);
        msg.pid = std::process::id();
        msg.period_ns = period_ns;
        if mode == Mode::Lockstep {
            msg.flags |= FLAG_LOCKSTEP;
        }
        let interval_ns = (NS_PER_S as f64 / cfg.runtime.diagnostics_rate_hz).round() as u64;
        Ok(Diagnostics {
            publisher,
            msg,
            interval_ns: interval_ns.max(1),
            next_ns: 0,
        })
    }

    /// Publish now.
    pub fn publish(&mut self, mon: &DeadlineMonitor, sim_time_s: f64) -> Result<(), BusError> {
        let now = monotonic_ns();
        mon.fill(&mut self.msg);
        self.msg.header.seq += 1;
        self.msg.header.stamp_ns = now;
        self.msg.header.sent_ns = now;
        self.msg.header.sim_time_s = sim_time_s;
        publish(&self.publisher, self.msg)?;
        self.next_ns = now + self.interval_ns;
        Ok(())
    }

    /// Publish if the interval has elapsed.
    pub fn tick(&mut self, mon: &DeadlineMonitor, sim_time_s: f64) -> Result<(), BusError> {
        if monotonic_ns() >= self.next_ns {
            self.publish(mon, sim_time_s)?;
        }
        Ok(())
    }

    /// Latch fault `bit` (a `FAULT_*`): set it, count it, stamp it, log `why` (error) and
    /// publish at the next tick. Returns true when the bit was not set before.
    pub fn latch(&mut self, bit: u32, why: &str) -> bool {
        if self.msg.fault_bits & bit != 0 {
            return false;
        }
        self.msg.fault_bits |= bit;
        self.msg.faults_latched += 1;
        self.msg.last_fault = bit;
        self.msg.last_fault_ns = monotonic_ns();
        if self.msg.fault_bits & FAULTS_STOPPING != 0 {
            self.msg.flags |= FLAG_OUTPUT_STOPPED;
        }
        tracing::error!(
            role = ?Role::from_u32(self.msg.role),
            fault = hfpc_rt::report::fault_name(bit),
            "fault latched: {why}"
        );
        self.next_ns = 0;
        true
    }

    /// True while a fault that stops the output is latched.
    pub fn stopped(&self) -> bool {
        self.msg.fault_bits & FAULTS_STOPPING != 0
    }

    /// Re-enable (`hfpc enable`): clear every latched fault bit; returns the cleared bits.
    pub fn enable(&mut self) -> u32 {
        let cleared = self.msg.fault_bits;
        self.msg.fault_bits = 0;
        self.msg.flags &= !FLAG_OUTPUT_STOPPED;
        self.msg.enables += 1;
        tracing::warn!(
            role = ?Role::from_u32(self.msg.role),
            cleared = ?hfpc_rt::report::fault_names(cleared),
            "re-enabled: latched faults cleared"
        );
        self.next_ns = 0;
        cleared
    }

    /// Change the state and publish at once.
    pub fn set_state(
        &mut self,
        state: ServiceState,
        mon: &DeadlineMonitor,
        sim_time_s: f64,
    ) -> Result<(), BusError> {
        if self.msg.state != state as u32 {
            self.msg.state = state as u32;
            tracing::info!(role = ?Role::from_u32(self.msg.role), state = state.name(), "state");
        }
        self.publish(mon, sim_time_s)
    }
}

/// Entry point of a service binary: parse, set up logging and signals, run the role's loop,
/// map errors to exit codes (0 also after SIGINT/SIGTERM).
pub fn main_for(role: Role) -> ExitCode {
    main_with(role, move |args| match role {
        Role::Plant => plant::run(args),
        Role::Controller => controller::run(args),
        Role::Estimator => estimator::run(args),
    })
}

/// [`main_for`] with the role's loop given (a custom plant driver: `run` =
/// `|args| crate::driver::serve(args, factory)`).
pub fn main_with(
    role: Role,
    run: impl FnOnce(ServiceArgs) -> Result<u8, ServiceError>,
) -> ExitCode {
    use clap::Parser;
    let args = ServiceArgs::parse();
    // Logging needs the config's format; read it best-effort first, errors are reported below.
    let fmt = Config::load(&args.config, &args.set)
        .map(|c| c.runtime.log_format)
        .unwrap_or_default();
    crate::logging::init(fmt);
    if let Err(e) = signals::install() {
        tracing::error!(role = role.name(), "{e}");
        return ExitCode::from(1);
    }
    let r = run(args);
    match r {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            tracing::error!(role = role.name(), "{e}");
            eprintln!("{}: error: {e}", role.executable());
            ExitCode::from(e.exit_code())
        }
    }
}

/// Map a core error into a service error.
pub(crate) fn core_err(role: Role) -> impl Fn(CoreError) -> ServiceError {
    move |source| ServiceError::Core {
        role: role.executable(),
        source,
    }
}
