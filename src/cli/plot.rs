//! `hfpc plot`: the paper's figures 2–7 and the timing figure from an MCAP recording.
//!
//! ```text
//! hfpc plot run.mcap --out DIR [--config FILE] [--set key=value]...
//! ```
//! Rebuilds the run's telemetry table from the recorded messages ([`crate::recording::table`]),
//! with the deployment configuration stored in the recording (`hfpc.config`; `--config`
//! overrides it), and writes into DIR: `telemetry.csv`, `summary.json` (spec §9 metrics of
//! the recording, plus `recording`: the table's completeness and the recorder's gap counts),
//! the figures of `hfpc simulate` (`path_3d.png`, `positions.png`, `tracking_error.png`,
//! `params.png`, `force.png`, `currents.png`, `voltages.png`, `overview.png`) and
//! `timing.png`. Exit codes: 0 done, 1 output failure, 2 bad input.

use crate::recording::table::{summary_of, telemetry_from_recording};
use crate::recording::timing::{message_latencies, write_timing_plot};
use hfpc_config::Config;
use hfpc_record::{Recording, META_SUMMARY};
use hfpc_services::run_duration_s;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `hfpc plot`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlotArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Deployment configuration (default: the one stored in the recording).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a config value (repeatable).
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
}

/// The configuration of a recording: `config` if given, else the one recorded in it
/// (`hfpc.config`, relative paths resolved against the recorded file's directory), with the
/// recorded overrides and then `set` applied.
pub fn recorded_config(
    rec: &Recording,
    config: Option<&Path>,
    set: &[String],
) -> Result<Config, String> {
    if let Some(c) = config {
        return Config::load(c, set).map_err(|e| e.to_string());
    }
    let (text, path, mut overrides) = rec.config_source().map_err(|e| e.to_string())?;
    overrides.extend(set.iter().cloned());
    let base = path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    Config::from_toml_str(&text, &path, base, &overrides)
        .map_err(|e| format!("configuration recorded in {}: {e}", rec.path.display()))
}

/// The run's planned duration: recorded (`run_duration_s` of `hfpc.config`) or the config's.
fn duration_s(rec: &Recording, cfg: &Config) -> Result<f64, String> {
    if let Some(d) = rec
        .metadata
        .get(hfpc_record::META_CONFIG)
        .and_then(|m| m.get("run_duration_s"))
        .and_then(|s| s.parse::<f64>().ok())
    {
        return Ok(d);
    }
    run_duration_s(cfg, None).map_err(|e| e.to_string())
}

fn plot(a: &PlotArgs) -> Result<Vec<PathBuf>, (u8, String)> {
    let bad = |e: String| (2_u8, e);
    let out_err = |e: String| (1_u8, e);
    let rec = Recording::read(&a.file).map_err(|e| bad(e.to_string()))?;
    if let Some(t) = &rec.torn {
        eprintln!("hfpc plot: warning: {}: {t}", a.file.display());
    }
    let cfg = recorded_config(&rec, a.config.as_deref(), &a.set).map_err(bad)?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| out_err(format!("output directory {}: {e}", a.out.display())))?;
    let mut files = Vec::new();
    let (tel, table) = telemetry_from_recording(&rec, &cfg).map_err(|e| bad(e.to_string()))?;
    let csv = a.out.join("telemetry.csv");
    tel.write_csv(&csv).map_err(|e| out_err(e.to_string()))?;
    files.push(csv);
    let summary = summary_of(&tel, &cfg, duration_s(&rec, &cfg).map_err(bad)?)
        .map_err(|e| bad(e.to_string()))?;
    let mut v = serde_json::to_value(&summary).map_err(|e| out_err(e.to_string()))?;
    let recorder: serde_json::Map<String, serde_json::Value> = rec
        .metadata
        .get(META_SUMMARY)
        .map(|m| {
            m.iter()
                .map(|(k, s)| {
                    let val =
                        serde_json::from_str(s).unwrap_or(serde_json::Value::String(s.clone()));
                    (k.clone(), val)
                })
                .collect()
        })
        .unwrap_or_default();
    let lat = message_latencies(&rec);
    if let serde_json::Value::Object(o) = &mut v {
        o.insert(
            "recording".into(),
            serde_json::json!({
                "file": rec.path.display().to_string(),
                "table": table,
                "recorder": recorder,
                "sample_to_command_cycles": lat.sample_to_command_ns.len(),
                "torn": rec.torn.as_ref().map(|t| serde_json::json!({
                    "readable_bytes": t.readable_bytes,
                    "lost_bytes": t.lost_bytes,
                    "reason": t.reason,
                })),
            }),
        );
    }
    let path = a.out.join("summary.json");
    let text = serde_json::to_string_pretty(&v).map_err(|e| out_err(e.to_string()))?;
    std::fs::write(&path, text + "\n").map_err(|e| out_err(format!("{}: {e}", path.display())))?;
    files.push(path);
    if !tel.is_empty() {
        files.extend(
            hfpc_plots::write_run_plots(&tel, &summary, &a.out)
                .map_err(|e| out_err(e.to_string()))?,
        );
    }
    match write_timing_plot(&rec, &a.out) {
        Ok(p) => files.push(p),
        Err(hfpc_plots::PlotError::Empty) => {
            eprintln!("hfpc plot: no diagnostics or commands recorded: no timing figure");
        }
        Err(e) => return Err(out_err(e.to_string())),
    }
    if table.rows_without_force + table.rows_without_command + table.duplicate_samples > 0 {
        eprintln!(
            "hfpc plot: {} rows; {} samples without force, {} without command, {} duplicates",
            table.rows,
            table.rows_without_force,
            table.rows_without_command,
            table.duplicate_samples
        );
    }
    Ok(files)
}

/// Run `hfpc plot`.
pub fn run(a: &PlotArgs) -> ExitCode {
    match plot(a) {
        Ok(files) => {
            for f in files {
                println!("{}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err((code, e)) => {
            eprintln!("hfpc plot: {e}");
            ExitCode::from(code)
        }
    }
}
