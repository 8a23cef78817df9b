//! `hfpc view`: the live 3-D view of a running deployment in Foxglove.
//!
//! ```text
//! hfpc view --config config/paper.toml [--addr 127.0.0.1:8765] [--mode realtime|lockstep]
//!           [--duration S] [--set key=value]...
//! ```
//! Serves the Foxglove WebSocket protocol (open `ws://ADDR` in Foxglove, or load
//! `config/foxglove/hfpc-layout.json`): every bus channel of `runtime.service_root` as JSON +
//! JSON Schema, plus the well-known `<root>/foxglove/{transforms,scene,robot_description}`
//! (docs/telemetry.md, "Viewer"). Runs until `--duration` or SIGINT/SIGTERM, then prints what
//! it forwarded as JSON. `hfpc run --foxglove [ADDR]` runs the same viewer inside the
//! launcher. Exit codes: 0 done, 1 the server or the bus failed, 2 bad arguments or
//! configuration.

use hfpc_config::Config;
use hfpc_record::Derived;
use hfpc_rt::{monotonic_ns, signals};
use hfpc_services::Mode;
use hfpc_view::{LogClock, RecordedScene, SceneRates, SceneStream, Viewer, ViewerOptions};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Arguments of `hfpc view`.
#[derive(Debug, Clone, clap::Args)]
pub struct ViewArgs {
    /// Deployment configuration (TOML): service root, prefix, robot, task.
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Override a config value (repeatable).
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
    /// Address to listen on, HOST:PORT (port 0: any free port, printed).
    #[arg(long, default_value = hfpc_view::DEFAULT_ADDR)]
    pub addr: String,
    /// The deployment's mode: the log times are on the simulated clock in lockstep, on the
    /// wall clock in real time.
    #[arg(long, default_value = "realtime")]
    pub mode: Mode,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
}

fn clock(mode: Mode) -> LogClock {
    match mode {
        Mode::Lockstep => LogClock::Simulated,
        Mode::Realtime => LogClock::Wall,
    }
}

/// The scene of a deployment config (robot, task), for the viewer or a recording.
pub fn scene(cfg: &Config) -> Result<SceneStream, String> {
    SceneStream::from_config(cfg, SceneRates::default()).map_err(|e| e.to_string())
}

/// The Foxglove well-known channels a recording of `cfg` carries.
pub fn recorded_scene(cfg: &Config) -> Result<Box<dyn Derived>, String> {
    Ok(Box::new(RecordedScene::new(
        &cfg.runtime.service_root,
        scene(cfg)?,
    )))
}

/// Start a viewer of `cfg` on `addr` for a deployment in `mode`.
pub fn start(cfg: &Config, addr: &str, mode: Mode) -> Result<Viewer, String> {
    let opts = ViewerOptions::new(
        &cfg.runtime.service_root,
        cfg.runtime.iceoryx2_prefix.as_deref(),
        clock(mode),
    )
    .with_addr(addr)
    .map_err(|e| e.to_string())?;
    let host = opts.host.clone();
    let v = Viewer::start(opts, scene(cfg)?).map_err(|e| e.to_string())?;
    // One line on stdout that scripts (and the tests) read the port from.
    println!("hfpc view: Foxglove WebSocket on ws://{host}:{}", v.port());
    Ok(v)
}

/// Run `hfpc view`.
pub fn run(a: &ViewArgs) -> ExitCode {
    let _ = signals::install();
    hfpc_rt::process::init_logging(hfpc_config::LogFormat::Human);
    let cfg = match Config::load(&a.config, &a.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("hfpc view: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0) {
            eprintln!("hfpc view: --duration must be a finite number of seconds > 0, got {d}");
            return ExitCode::from(2);
        }
    }
    if let Err(e) = scene(&cfg) {
        eprintln!("hfpc view: {e}");
        return ExitCode::from(2);
    }
    if let Err(e) = ViewerOptions::new("", None, clock(a.mode)).with_addr(&a.addr) {
        eprintln!("hfpc view: --addr: {e}");
        return ExitCode::from(2);
    }
    let viewer = match start(&cfg, &a.addr, a.mode) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("hfpc view: {e}");
            return ExitCode::from(1);
        }
    };
    let begin = monotonic_ns();
    while !signals::termination_requested() {
        if let Some(d) = a.duration {
            if (monotonic_ns() - begin) as f64 * 1e-9 >= d {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    match viewer.stop() {
        Ok(report) => {
            println!(
                "{}",
                serde_json::to_string_pretty(&report).unwrap_or_default()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("hfpc view: {e}");
            ExitCode::from(1)
        }
    }
}

/// `hfpc run --foxglove`: stop the viewer after the services; its report goes to
/// `out/viewer.json`.
pub fn finish_for_run(viewer: Viewer, out: &std::path::Path) -> Result<(), String> {
    let report = viewer.stop().map_err(|e| e.to_string())?;
    let path = out.join("viewer.json");
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    std::fs::write(&path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))
}

/// `hfpc run --foxglove [ADDR] [--foxglove-wait S]`: start the viewer before the services
/// (so it sees every message) and, with a wait, hold the start until a client subscribed to
/// the link frames.
pub fn start_for_run(
    addr: Option<&str>,
    wait_s: Option<f64>,
    mode: Mode,
    cfg: &Config,
) -> Result<Option<Viewer>, String> {
    let Some(addr) = addr else {
        return Ok(None);
    };
    if let Some(w) = wait_s {
        if !(w.is_finite() && w > 0.0) {
            return Err(format!(
                "--foxglove-wait must be a finite number of seconds > 0, got {w}"
            ));
        }
    }
    let v = start(cfg, addr, mode).map_err(|e| format!("--foxglove: {e}"))?;
    if let Some(w) = wait_s {
        if !v.wait_for_subscriber(Duration::from_secs_f64(w)) {
            return Err(format!(
                "--foxglove-wait: no client subscribed to the link frames within {w} s"
            ));
        }
    }
    Ok(Some(v))
}
