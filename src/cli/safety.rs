//! `hfpc estop` and `hfpc enable`: raise an e-stop, or re-enable, on a running deployment
//! (docs/safety.md).
//!
//! ```text
//! hfpc estop  [--config config/paper.toml] [--set key=value]...
//! hfpc enable [--config config/paper.toml] [--set key=value]...
//! ```
//! Notifies `<root>/safety` in the config's iceoryx2 prefix: every service (plant or driver,
//! controller, estimator) zeroes its output and latches `estop` (or, for `enable`, clears its
//! latched faults and resumes). Prints the `CLOCK_MONOTONIC` instant of the notification and
//! how many services were listening. Exit codes: 0, 1 bus failure, 2 bad configuration.

use hfpc_bus::safety::{raise, SafetyRequest};
use hfpc_bus::ServiceNames;
use hfpc_config::Config;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `hfpc estop` / `hfpc enable`.
#[derive(Debug, Clone, clap::Args)]
pub struct SafetyArgs {
    /// Deployment configuration (TOML): service root and iceoryx2 prefix.
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Override a config value (repeatable).
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
}

/// Raise `request` and report it.
pub fn run(a: &SafetyArgs, request: SafetyRequest) -> ExitCode {
    let name = match request {
        SafetyRequest::Estop => "estop",
        SafetyRequest::Enable => "enable",
    };
    let cfg = match Config::load(&a.config, &a.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("hfpc {name}: {e}");
            return ExitCode::from(2);
        }
    };
    let names = ServiceNames::new(&cfg.runtime.service_root);
    match raise(&names, cfg.runtime.iceoryx2_prefix.as_deref(), request) {
        Ok((at_ns, listeners)) => {
            println!(
                "{{\"request\": \"{name}\", \"service\": \"{}\", \"sent_ns\": {at_ns}, \"listeners\": {listeners}}}",
                names.safety()
            );
            if listeners == 0 {
                eprintln!(
                    "hfpc {name}: warning: no service is listening on `{}`",
                    names.safety()
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("hfpc {name}: {e}");
            ExitCode::from(1)
        }
    }
}
