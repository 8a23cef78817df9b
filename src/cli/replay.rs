//! `hfpc replay`: republish the recorded plant (joint states, force samples) on the bus.
//!
//! ```text
//! hfpc replay run.mcap [--speed X] [--lockstep] [--no-wait] [--config FILE] [--set key=value]...
//! ```
//! Service root and iceoryx2 prefix come from the configuration (`--config`, else the one
//! stored in the recording), so `--set runtime.iceoryx2_prefix=...` replays into another
//! namespace. Start the controller (and estimator) under test first: the replay waits up to
//! `--wait` seconds for a controller unless `--no-wait`. Prints a JSON report. Exit codes:
//! 0 done, 1 failure (e.g. a plant is running: the plant's services allow one publisher),
//! 2 bad input.

use super::plot::recorded_config;
use hfpc_record::replay::{replay, ReplayOptions};
use hfpc_record::Recording;
use hfpc_rt::signals;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Arguments of `hfpc replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Pace factor: 2 replays twice as fast as recorded.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Publish each sample once the command answering the previous one arrived (deterministic).
    #[arg(long)]
    pub lockstep: bool,
    /// Start at once instead of waiting for a controller.
    #[arg(long)]
    pub no_wait: bool,
    /// How long to wait for a controller (s).
    #[arg(long, default_value_t = 30.0)]
    pub wait: f64,
    /// Deployment configuration (default: the one stored in the recording).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a config value (repeatable).
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
}

/// Run `hfpc replay`.
pub fn run(a: &ReplayArgs) -> ExitCode {
    let _ = signals::install();
    hfpc_rt::process::init_logging(hfpc_config::LogFormat::Human);
    if !(a.speed.is_finite() && a.speed > 0.0 && a.wait.is_finite() && a.wait >= 0.0) {
        eprintln!("hfpc replay: --speed must be > 0 and --wait >= 0 (finite)");
        return ExitCode::from(2);
    }
    let rec = match Recording::read(&a.file) {
        Ok(r) => {
            if let Some(t) = &r.torn {
                eprintln!("hfpc replay: warning: {}: {t}", a.file.display());
            }
            r
        }
        Err(e) => {
            eprintln!("hfpc replay: {e}");
            return ExitCode::from(2);
        }
    };
    let cfg = match recorded_config(&rec, a.config.as_deref(), &a.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("hfpc replay: {e}");
            return ExitCode::from(2);
        }
    };
    let opts = ReplayOptions {
        root: cfg.runtime.service_root.clone(),
        prefix: cfg.runtime.iceoryx2_prefix.clone(),
        speed: a.speed,
        wait_for_controller: (!a.no_wait).then(|| Duration::from_secs_f64(a.wait)),
        lockstep: a.lockstep,
        command_timeout: Duration::from_secs(5),
    };
    eprintln!(
        "hfpc replay: {} samples of {} on `{}/*`{}",
        rec.joint_states.len(),
        a.file.display(),
        opts.root,
        if a.lockstep {
            " (lockstep)".to_string()
        } else {
            format!(" at {}x", a.speed)
        }
    );
    match replay(&rec, &opts) {
        Ok(r) => {
            println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("hfpc replay: {e}");
            ExitCode::from(1)
        }
    }
}
