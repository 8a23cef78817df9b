//! What every hfpc service process shares, the plant driver included: its command line, how
//! time advances ([`Mode`]), logging, and the mapping of its outcome onto an exit code.
//!
//! The command line is parsed by hand: five flags (`--config`, `--set`, `--mode`,
//! `--duration`, `--telemetry`), parsed once at start, and every driver binary links this
//! crate — an argument-parser dependency would cost more than it saves.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::process::ExitCode;

/// Exit code: bad arguments or configuration (nothing was started).
pub const EXIT_CONFIG: u8 = 2;
/// Exit code: another instance of the role is running.
pub const EXIT_ALREADY_RUNNING: u8 = 3;
/// Exit code: a fault was latched during the run (watchdog, protection, computation failure).
pub const EXIT_FAULT: u8 = 4;

/// How the services advance time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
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

impl std::str::FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Mode, String> {
        match s {
            "lockstep" => Ok(Mode::Lockstep),
            "realtime" => Ok(Mode::Realtime),
            _ => Err(format!("`{s}` is not a mode (lockstep | realtime)")),
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Log output format.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Human,
    /// One JSON object per line.
    Json,
}

/// Install the global tracing subscriber: `format` lines on stderr, filtered by `RUST_LOG`
/// (default `info`). A second call is a no-op.
pub fn init_logging(format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Human => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
}

/// Command line of every service and driver process.
#[derive(Debug, Clone, PartialEq)]
pub struct ServiceArgs {
    /// Configuration (TOML): the deployment's, or a driver's own settings file.
    pub config: PathBuf,
    /// Overrides `dotted.key=value`, in order.
    pub set: Vec<String>,
    /// Lockstep (simulated time, deterministic) or real time (the default).
    pub mode: Mode,
    /// Run length (s); default: the configuration's.
    pub duration: Option<f64>,
    /// Controller only: write the run's telemetry CSV here when the run is over.
    pub telemetry: Option<PathBuf>,
    /// Controller only: write where its cycle's time went ([`crate::report::CycleProfile`],
    /// JSON) here when the run is over.
    pub profile: Option<PathBuf>,
}

/// A command line that cannot be used (the message names the flag).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ArgsError(pub String);

/// Usage text of [`ServiceArgs`].
pub const USAGE: &str = "--config FILE [--set dotted.key=value]... [--mode lockstep|realtime] \
                         [--duration S] [--telemetry FILE.csv] [--profile FILE.json]";

impl ServiceArgs {
    /// Parse `args` (without the program name). `--help` is an error carrying the usage.
    pub fn parse_from<I, S>(args: I) -> Result<ServiceArgs, ArgsError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut it = args.into_iter().map(Into::into);
        let mut config = None;
        let mut a = ServiceArgs {
            config: PathBuf::new(),
            set: Vec::new(),
            mode: Mode::Realtime,
            duration: None,
            telemetry: None,
            profile: None,
        };
        while let Some(arg) = it.next() {
            let (flag, inline) = match arg.split_once('=') {
                Some((f, v)) if f.starts_with("--") => (f.to_string(), Some(v.to_string())),
                _ => (arg.clone(), None),
            };
            if flag == "--help" || flag == "-h" {
                return Err(ArgsError(format!("usage: {USAGE}")));
            }
            let mut value = || {
                inline
                    .clone()
                    .or_else(|| it.next())
                    .ok_or_else(|| ArgsError(format!("{flag} needs a value")))
            };
            match flag.as_str() {
                "--config" => config = Some(PathBuf::from(value()?)),
                "--set" => a.set.push(value()?),
                "--mode" => {
                    a.mode = value()?
                        .parse()
                        .map_err(|e| ArgsError(format!("--mode: {e}")))?
                }
                "--duration" => {
                    let v = value()?;
                    a.duration = Some(v.parse().map_err(|_| {
                        ArgsError(format!("--duration: `{v}` is not a number of seconds"))
                    })?);
                }
                "--telemetry" => a.telemetry = Some(PathBuf::from(value()?)),
                "--profile" => a.profile = Some(PathBuf::from(value()?)),
                _ => {
                    return Err(ArgsError(format!(
                        "unknown argument `{arg}`; usage: {USAGE}"
                    )))
                }
            }
        }
        a.config =
            config.ok_or_else(|| ArgsError(format!("--config is required; usage: {USAGE}")))?;
        Ok(a)
    }
}

/// An error that ends a service, with the exit code it maps to.
pub trait ServiceFailure: std::fmt::Display {
    /// Process exit code.
    fn exit_code(&self) -> u8;
}

/// Entry point of a service binary: parse the command line, install logging (in the format
/// `log_format` finds for the arguments, best effort) and the SIGINT/SIGTERM handler, run, and
/// map the outcome onto the exit code (0 also after SIGINT/SIGTERM).
pub fn service_main<E: ServiceFailure>(
    executable: &'static str,
    log_format: impl FnOnce(&ServiceArgs) -> LogFormat,
    run: impl FnOnce(ServiceArgs) -> Result<u8, E>,
) -> ExitCode {
    let args = match ServiceArgs::parse_from(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{executable}: {e}");
            return ExitCode::from(EXIT_CONFIG);
        }
    };
    init_logging(log_format(&args));
    if let Err(e) = crate::signals::install() {
        tracing::error!(executable, "{e}");
        return ExitCode::from(1);
    }
    match run(args) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            tracing::error!(executable, "{e}");
            eprintln!("{executable}: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_flag_in_both_spellings() {
        let a = ServiceArgs::parse_from([
            "--config",
            "c.toml",
            "--set=a.b=1",
            "--set",
            "x=y",
            "--mode=lockstep",
            "--duration",
            "0.5",
            "--telemetry",
            "t.csv",
            "--profile=p.json",
        ])
        .unwrap();
        assert_eq!(a.config, PathBuf::from("c.toml"));
        assert_eq!(a.set, vec!["a.b=1".to_string(), "x=y".to_string()]);
        assert_eq!(a.mode, Mode::Lockstep);
        assert_eq!(a.duration, Some(0.5));
        assert_eq!(a.telemetry, Some(PathBuf::from("t.csv")));
        assert_eq!(a.profile, Some(PathBuf::from("p.json")));
        let d = ServiceArgs::parse_from(["--config", "c.toml"]).unwrap();
        assert_eq!((d.mode, d.duration), (Mode::Realtime, None));
    }

    #[test]
    fn refuses_what_it_cannot_use_and_names_the_flag() {
        let e = |v: &[&str]| ServiceArgs::parse_from(v.iter().copied()).unwrap_err().0;
        assert!(e(&[]).contains("--config is required"));
        assert!(e(&["--config"]).contains("--config needs a value"));
        assert!(e(&["--config", "c", "--mode", "fast"]).contains("--mode"));
        assert!(e(&["--config", "c", "--duration", "soon"]).contains("--duration"));
        assert!(e(&["--config", "c", "--colour"]).contains("unknown argument `--colour`"));
        assert!(e(&["--help"]).starts_with("usage:"));
    }
}
