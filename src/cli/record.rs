//! `hfpc record`: every message of a deployment into one MCAP file.
//!
//! ```text
//! hfpc record --config config/paper.toml --out run.mcap [--duration S] [--set key=value]... [--json]
//! ```
//! Subscribes to every service under `runtime.service_root` (in `runtime.iceoryx2_prefix`),
//! records until `--duration` has elapsed or SIGINT/SIGTERM, then prints the per-channel
//! counts and sequence gaps (a table, or JSON with `--json`) and stores them in the file's
//! `hfpc.recording.summary` metadata. Exit codes: 0 done, 1 recording failed, 2 bad
//! arguments or configuration.

use hfpc_config::Config;
use hfpc_record::{config_metadata, Recorder, RecorderOptions};
use hfpc_rt::{monotonic_ns, signals};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Arguments of `hfpc record`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// Deployment configuration (TOML): service root and iceoryx2 prefix.
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Override a config value (repeatable).
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
    /// Output MCAP file.
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The recorder options of a deployment config, with its `hfpc.config` metadata.
pub fn recorder_options(
    cfg: &Config,
    config: &std::path::Path,
    set: &[String],
    extra: &[(&str, String)],
) -> Result<RecorderOptions, String> {
    let mut opts = RecorderOptions::new(
        &cfg.runtime.service_root,
        cfg.runtime.iceoryx2_prefix.as_deref(),
    );
    opts.metadata
        .push(config_metadata(config, set, extra).map_err(|e| e.to_string())?);
    Ok(opts)
}

/// Run `hfpc record`.
pub fn run(a: &RecordArgs) -> ExitCode {
    let _ = signals::install();
    hfpc_rt::process::init_logging(hfpc_config::LogFormat::Human);
    let cfg = match Config::load(&a.config, &a.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("hfpc record: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0) {
            eprintln!("hfpc record: --duration must be a finite number of seconds > 0, got {d}");
            return ExitCode::from(2);
        }
    }
    let opts = match recorder_options(&cfg, &a.config, &a.set, &[]) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("hfpc record: {e}");
            return ExitCode::from(2);
        }
    };
    let scene = match crate::cli::view::recorded_scene(&cfg) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("hfpc record: {e}");
            return ExitCode::from(2);
        }
    };
    let recorder = match Recorder::start_with(opts, &a.out, Some(scene)) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("hfpc record: {e}");
            return ExitCode::from(1);
        }
    };
    eprintln!(
        "hfpc record: recording `{}/*` into {} ({})",
        cfg.runtime.service_root,
        a.out.display(),
        match a.duration {
            Some(d) => format!("{d} s"),
            None => "until SIGINT/SIGTERM".into(),
        }
    );
    let start = monotonic_ns();
    while !signals::termination_requested() {
        if let Some(d) = a.duration {
            if (monotonic_ns() - start) as f64 * 1e-9 >= d {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    match recorder.stop() {
        Ok(report) => {
            if a.json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&report).unwrap_or_default()
                );
            } else {
                print!("{}", report.table());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("hfpc record: {e}");
            ExitCode::from(1)
        }
    }
}

/// `hfpc run --record FILE`: start the recorder of the run (before the services) of the config
/// file `config` with the overrides `set`, in `mode`, for `duration_s`.
pub fn start_for_run(
    cfg: &Config,
    (config, set): (&std::path::Path, &[String]),
    mode: hfpc_services::Mode,
    duration_s: f64,
    file: &std::path::Path,
) -> Result<Recorder, String> {
    let extra = [
        ("mode", mode.name().to_string()),
        ("run_duration_s", format!("{duration_s}")),
    ];
    let opts = recorder_options(cfg, config, set, &extra)?;
    let scene = crate::cli::view::recorded_scene(cfg)?;
    Recorder::start_with(opts, file, Some(scene)).map_err(|e| e.to_string())
}

/// `hfpc run --record FILE`: finish the recording after the services stopped; the report goes
/// to `out/recording.json` (and a table on stderr unless `quiet`).
pub fn finish_for_run(
    recorder: Recorder,
    out: &std::path::Path,
    quiet: bool,
) -> Result<(), String> {
    let report = recorder.stop().map_err(|e| e.to_string())?;
    let path = out.join("recording.json");
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    std::fs::write(&path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
    if !quiet {
        eprint!("{}", report.table());
    }
    Ok(())
}
