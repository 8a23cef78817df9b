//! The three service daemons (`hfpc-plant`, `hfpc-controller`, `hfpc-estimator`): transport
//! and timing around the node cores ([`crate::cores`]). The binaries in `services/` only
//! call their module's `main` ([`plant::main`], [`controller::main`], [`estimator::main`]).
//!
//! Timing contract and lockstep handshake: `docs/bus.md`.

pub mod controller;
pub mod estimator;
pub mod plant;

pub mod cores;
pub mod plausible;
pub mod telemetry_stream;
pub mod throttle;
pub mod wiring;

use crate::cores::CoreError;
use hfpc_bus::{BusError, Diagnostics, IoxNode, Role, ServiceNames};
use hfpc_config::{Config, ConfigError};
use hfpc_rt::s_to_ns;
use hfpc_rt::sched::SchedOutcome;

pub use hfpc_rt::process::{
    Mode, ServiceArgs, ServiceFailure, EXIT_ALREADY_RUNNING, EXIT_CONFIG, EXIT_FAULT,
};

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
    /// The plant driver runtime failed.
    #[error(transparent)]
    Driver(#[from] hfpc_driver::ServeError),
    /// Another setup error.
    #[error("{0}")]
    Setup(String),
}

impl ServiceFailure for ServiceError {
    fn exit_code(&self) -> u8 {
        match self {
            ServiceError::Driver(e) => e.exit_code(),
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
        let node = hfpc_bus::service_node(role, cfg.runtime.iceoryx2_prefix.as_deref())?;
        let period_ns = s_to_ns(cfg.controller.period_s);
        let duration = run_duration_s(&cfg, args.duration)?;
        let periods = run_periods(duration, cfg.controller.period_s);
        let diag = Diagnostics::new(
            &node,
            &names,
            role,
            args.mode == Mode::Lockstep,
            period_ns,
            cfg.runtime.diagnostics_rate_hz,
        )?;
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

    /// Apply the role's scheduling (warns when refused) and record it in the flags. Real time
    /// only: lockstep runs in simulated time, where SCHED_FIFO gains nothing and would take
    /// the CPUs from everything else on the host while the three services hand off periods.
    pub fn apply_sched(&mut self) -> SchedOutcome {
        if self.args.mode == Mode::Lockstep {
            return SchedOutcome::default();
        }
        let key = format!("runtime.{}", self.role.name());
        let s = hfpc_rt::sched::apply(&self.sched().clone(), self.role.name(), &key);
        self.diag.msg.flags |= s.flags();
        s
    }
}

/// Entry point of the service binary of `role`: parse the command line, set up logging and
/// signals, `run` the role's loop, map errors to exit codes (0 also after SIGINT/SIGTERM).
pub fn service_main(
    role: Role,
    run: fn(ServiceArgs) -> Result<u8, ServiceError>,
) -> std::process::ExitCode {
    hfpc_rt::process::service_main(
        role.executable(),
        |args| {
            Config::load(&args.config, &args.set)
                .map(|c| c.runtime.log_format)
                .unwrap_or_default()
        },
        run,
    )
}

/// Map a core error into a service error.
pub(crate) fn core_err(role: Role) -> impl Fn(CoreError) -> ServiceError {
    move |source| ServiceError::Core {
        role: role.executable(),
        source,
    }
}
