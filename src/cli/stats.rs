//! `hfpc stats`: live per-service table of the diagnostics (rate, latency percentiles,
//! misses, state), refreshing like `top`; `--json --once` prints one JSON document for scripts.
//!
//! ```text
//! hfpc stats [--config config/paper.toml] [--set key=value]... [--json] [--once] [--interval S]
//! ```
//! Reads `<root>/diagnostics/{plant,controller,estimator}` in the config's iceoryx2 prefix;
//! never creates a service. A service that is not running shows as `absent` (JSON: null).
//! Exit codes: 0, 1 bus failure, 2 bad configuration.

use hfpc_bus::*;
use hfpc_config::Config;
use hfpc_rt::report::ServiceRow;
use hfpc_rt::{monotonic_ns, signals};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Arguments of `hfpc stats`.
#[derive(Debug, Clone, clap::Args)]
pub struct StatsArgs {
    /// Deployment configuration (TOML): service root and iceoryx2 prefix.
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Override a config value (repeatable).
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
    /// JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Print once and exit (waits up to three diagnostics periods for the messages).
    #[arg(long)]
    pub once: bool,
    /// Refresh interval (s).
    #[arg(long, default_value_t = 1.0)]
    pub interval: f64,
}

struct Watch {
    role: Role,
    sub: Option<Sub<NodeDiagnostics>>,
    _service: Option<PubSub<NodeDiagnostics>>,
    first: Option<NodeDiagnostics>,
    earlier: Option<NodeDiagnostics>,
    latest: Option<NodeDiagnostics>,
}

fn open_watch(node: &IoxNode, names: &ServiceNames, w: &mut Watch) -> Result<(), BusError> {
    if w.sub.is_none() {
        if let Some(s) = open_latest_existing::<NodeDiagnostics>(node, &names.diagnostics(w.role))?
        {
            w.sub = Some(create_subscriber(&s)?);
            w._service = Some(s);
        }
    }
    Ok(())
}

fn poll(w: &mut Watch) -> Result<(), BusError> {
    if let Some(sub) = &w.sub {
        let mut latest = None;
        take_latest(sub, &mut latest)?;
        if let Some(d) = latest {
            if w.first.is_none() {
                w.first = Some(d);
            }
            if w.latest.map(|l| l.header.seq) != Some(d.header.seq) {
                w.earlier = w.latest;
                w.latest = Some(d);
            }
        }
    }
    Ok(())
}

/// JSON document of the current rows.
fn document(root: &str, watches: &[Watch]) -> serde_json::Value {
    let mut services = serde_json::Map::new();
    for w in watches {
        let row = w.latest.as_ref().map(|d| {
            let reference = w.earlier.as_ref().or(w.first.as_ref());
            ServiceRow::new(d, reference.filter(|r| r.header.seq != d.header.seq))
        });
        services.insert(
            w.role.name().to_string(),
            serde_json::to_value(row).unwrap_or(serde_json::Value::Null),
        );
    }
    serde_json::json!({ "service_root": root, "services": services })
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1e3)
}

fn table(root: &str, watches: &[Watch]) -> String {
    let mut s = format!(
        "hfpc stats — {root}   (latencies in µs: p50/p99/p99.9/max)\n\
         {:<11} {:<9} {:>7} {:>9} {:>8} {:>28} {:>28} {:>28} {:>7} {:>6} {:>6} {:>6}  flags/faults\n",
        "service",
        "state",
        "pid",
        "cycles",
        "rate Hz",
        "wakeup",
        "exec",
        "sample→cmd",
        "misses",
        "stale",
        "refused",
        "stalls"
    );
    for w in watches {
        match &w.latest {
            None => s.push_str(&format!("{:<11} absent\n", w.role.name())),
            Some(d) => {
                let r = ServiceRow::new(
                    d,
                    w.earlier
                        .as_ref()
                        .or(w.first.as_ref())
                        .filter(|e| e.header.seq != d.header.seq),
                );
                let p = |x: &hfpc_rt::report::PercentilesNs| {
                    format!("{}/{}/{}/{}", us(x.p50), us(x.p99), us(x.p999), us(x.max))
                };
                let mut tags: Vec<String> = r.flags.iter().map(|f| f.to_string()).collect();
                tags.extend(r.faults.iter().map(|f| format!("FAULT:{f}")));
                if r.faults_latched > 0 {
                    tags.push(format!(
                        "latched={} last={} enables={}",
                        r.faults_latched, r.last_fault, r.enables
                    ));
                }
                s.push_str(&format!(
                    "{:<11} {:<9} {:>7} {:>9} {:>8} {:>28} {:>28} {:>28} {:>7} {:>6} {:>6} {:>6}  {}\n",
                    r.role,
                    r.state,
                    r.pid,
                    r.timing.cycles,
                    r.rate_hz
                        .map(|x| format!("{x:.1}"))
                        .unwrap_or_else(|| "-".into()),
                    p(&r.timing.wakeup_latency_ns),
                    p(&r.timing.exec_time_ns),
                    p(&r.timing.sample_to_command_ns),
                    r.timing.deadline_misses,
                    r.timing.stale_inputs,
                    r.timing.refused_inputs,
                    r.timing.host_stalls,
                    tags.join(",")
                ));
            }
        }
    }
    s
}

/// Run `hfpc stats`.
pub fn run(a: &StatsArgs) -> ExitCode {
    let cfg = match Config::load(&a.config, &a.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("hfpc stats: {e}");
            return ExitCode::from(2);
        }
    };
    if !(a.interval.is_finite() && a.interval > 0.0) {
        eprintln!("hfpc stats: --interval must be > 0 s, got {}", a.interval);
        return ExitCode::from(2);
    }
    match watch(&cfg, a) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hfpc stats: {e}");
            ExitCode::from(1)
        }
    }
}

fn watch(cfg: &Config, a: &StatsArgs) -> Result<(), BusError> {
    let _ = signals::install();
    let names = ServiceNames::new(&cfg.runtime.service_root);
    let node = create_node(
        &format!("hfpc-stats-{}", std::process::id()),
        cfg.runtime.iceoryx2_prefix.as_deref(),
    )?;
    let mut watches: Vec<Watch> = Role::ALL
        .iter()
        .map(|&role| Watch {
            role,
            sub: None,
            _service: None,
            first: None,
            earlier: None,
            latest: None,
        })
        .collect();
    // Long enough for three diagnostics messages of every running service.
    let settle_ns = (3.0e9 / cfg.runtime.diagnostics_rate_hz) as u64 + 50_000_000;
    let interval_ns = (a.interval * 1e9) as u64;
    let start = monotonic_ns();
    let mut next_print = if a.once {
        start + settle_ns
    } else {
        start + settle_ns.min(interval_ns)
    };
    loop {
        for w in watches.iter_mut() {
            open_watch(&node, &names, w)?;
            poll(w)?;
        }
        let now = monotonic_ns();
        if now >= next_print {
            if a.json {
                println!("{}", document(names.root(), &watches));
            } else {
                if !a.once {
                    print!("\x1b[2J\x1b[H");
                }
                print!("{}", table(names.root(), &watches));
            }
            if a.once {
                return Ok(());
            }
            for w in watches.iter_mut() {
                // Rates over the next interval.
                w.first = w.latest;
            }
            next_print = now + interval_ns;
        }
        if signals::termination_requested() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
