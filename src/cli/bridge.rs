//! `hfpc bridge`: the bus across hosts over Zenoh (docs/deploy.md, "Across hosts").
//!
//! ```text
//! hfpc bridge export [--config config/paper.toml] [--set key=value]... [--duration S]
//! hfpc bridge import [--config remote.toml]       [--set key=value]... [--duration S]
//! ```
//! `export` (robot host) publishes the `[bridge] services` of `runtime.service_root` on Zenoh
//! keys `hfpc/<root>/<service>` and takes only `hfpc/<root>/safety` back: an e-stop always, an
//! enable only with `bridge.allow_remote_commands`. `import` (remote host) republishes the
//! robot's `bridge.remote_root` on the local bus under this config's `runtime.service_root`,
//! where `hfpc stats`, `hfpc record` and `hfpc view` read it, and sends `hfpc estop` /
//! `hfpc enable` raised there to the robot. Prints one JSON line when ready, one per request
//! from the wire (export), and its report as JSON on SIGINT/SIGTERM or after `--duration`.
//! Exit codes: 0, 1 Zenoh or bus failure, 2 bad configuration (nothing started).

use hfpc_bridge::{open_session, BridgeOptions, Exporter, Importer, Mode};
use hfpc_config::{BridgeMode, Config};
use hfpc_rt::{monotonic_ns, signals};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Which half of the bridge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Side {
    /// Robot host: the bus out to Zenoh, the safety service in.
    Export,
    /// Remote host: Zenoh onto the local bus under another root.
    Import,
}

/// Arguments of `hfpc bridge`.
#[derive(Debug, Clone, clap::Args)]
pub struct BridgeArgs {
    /// `export` (robot host) or `import` (remote host).
    #[arg(value_enum)]
    pub side: Side,
    /// Deployment configuration (TOML): `[runtime]` root and prefix, `[bridge]`.
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Override a config value (repeatable), e.g. `bridge.connect=["tcp/10.0.0.2:7447"]`.
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// The bridge options of a deployment config; the error names the key.
pub fn options(cfg: &Config) -> Result<BridgeOptions, String> {
    let b = &cfg.bridge;
    let opts = BridgeOptions {
        mode: match b.mode {
            BridgeMode::Peer => Mode::Peer,
            BridgeMode::Client => Mode::Client,
        },
        listen: b.listen.clone(),
        connect: b.connect.clone(),
        scouting: b.scouting,
        services: BridgeOptions::parse_services(&b.services).map_err(|e| e.to_string())?,
        allow_remote_commands: b.allow_remote_commands,
        zenoh_config: b.zenoh_config.as_deref().map(|p| cfg.resolve(p)),
    };
    opts.validate().map_err(|e| e.to_string())?;
    Ok(opts)
}

enum Running {
    Export(Exporter),
    Import(Importer),
}

/// Run `hfpc bridge`.
pub fn run(a: &BridgeArgs) -> ExitCode {
    let _ = signals::install();
    hfpc_rt::process::init_logging(hfpc_config::LogFormat::Human);
    let fail = |code: u8, e: &dyn std::fmt::Display| {
        eprintln!("hfpc bridge: {e}");
        ExitCode::from(code)
    };
    let cfg = match Config::load(&a.config, &a.set) {
        Ok(c) => c,
        Err(e) => return fail(2, &e),
    };
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0) {
            return fail(
                2,
                &format!("--duration must be a finite number of seconds > 0, got {d}"),
            );
        }
    }
    let opts = match options(&cfg) {
        Ok(o) => o,
        Err(e) => return fail(2, &e),
    };
    let root = cfg.runtime.service_root.as_str();
    let prefix = cfg.runtime.iceoryx2_prefix.as_deref();
    let remote_root = match (a.side, cfg.bridge.remote_root.as_deref()) {
        (Side::Import, None) => {
            return fail(
                2,
                &"bridge.remote_root: the import side needs the robot's runtime.service_root",
            )
        }
        (Side::Import, Some(r)) if r.trim_matches('/') == root.trim_matches('/') => {
            return fail(
                2,
                &format!(
                    "bridge.remote_root: `{r}` is this host's runtime.service_root too; \
                     import under another root"
                ),
            )
        }
        (_, r) => r.unwrap_or_default().to_string(),
    };
    let session = match open_session(&opts) {
        Ok(s) => s,
        Err(e @ hfpc_bridge::BridgeError::Option { .. }) => return fail(2, &e),
        Err(e) => return fail(1, &e),
    };
    let started = match a.side {
        Side::Export => Exporter::start(&session, root, prefix, &opts).map(Running::Export),
        Side::Import => {
            Importer::start(&session, &remote_root, root, prefix, &opts).map(Running::Import)
        }
    };
    let running = match started {
        Ok(r) => r,
        Err(e @ hfpc_bridge::BridgeError::Option { .. }) => return fail(2, &e),
        Err(e) => return fail(1, &e),
    };
    let side = match a.side {
        Side::Export => "export",
        Side::Import => "import",
    };
    println!(
        "{}",
        serde_json::json!({
            "bridge": side, "ready": true, "root": root, "remote_root": remote_root,
            "zenoh_id": session.zid().to_string(),
            "services": opts.services.iter().map(|c| c.name()).collect::<Vec<_>>(),
        })
    );
    let begin = monotonic_ns();
    let mut printed = 0;
    let mut alive = true;
    while !signals::termination_requested() && alive {
        if let Some(d) = a.duration {
            if (monotonic_ns() - begin) as f64 * 1e-9 >= d {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
        match &running {
            Running::Export(x) => {
                let r = x.report();
                for q in r.requests.iter().skip(printed) {
                    println!("{}", serde_json::json!({ "remote_request": q }));
                }
                printed = r.requests.len();
                alive = x.is_running();
            }
            Running::Import(x) => alive = x.is_running(),
        }
    }
    let report = match running {
        Running::Export(x) => x.stop().map(|r| serde_json::json!({ "export": r })),
        Running::Import(x) => x.stop().map(|r| serde_json::json!({ "import": r })),
    };
    let closed = zenoh::Wait::wait(session.close());
    match (report, closed) {
        (Ok(r), _) => {
            println!("{r}");
            ExitCode::SUCCESS
        }
        (Err(e), _) => fail(1, &e),
    }
}
