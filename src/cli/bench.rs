//! `hfpc bench`: whole-system benchmarks, each figure next to a baseline measured in
//! the same run, as a ratio (see [`hfpc_bench`] and docs/performance.md).
//!
//! ```text
//! hfpc bench bus      [--round-trips N] [--runs R] [--period-us P]   round trip vs bare iceoryx2
//! hfpc bench jitter   [--duration S] [--runs R] [--pipeline-offset-us O] [--pipeline-spin-us S]
//!                     [--no-event-pipeline]                          services vs probe and bare pipeline
//! hfpc bench completion [--runs 50]                                  the main command N times back to back
//! hfpc bench lockstep [--duration S] [--runs R]                      3 processes vs 1 process
//! hfpc bench realtime [--duration 60]                                long real-time run
//! hfpc bench viewer   [--duration 40] [--window 2]                   controller with/without a Foxglove viewer
//! common: --config FILE, --set KEY=VALUE..., --quick, --json, --out DIR
//! ```
//! Exit codes: 0 done (whatever the figures), 1 a run failed, 2 bad arguments or configuration.

use hfpc_bench::{self as bench, BenchError, Common, Report};
use hfpc_bus::Role;
use std::path::PathBuf;
use std::process::ExitCode;

/// Options of every benchmark.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Deployment configuration (TOML).
    #[arg(long, default_value = "config/paper.toml")]
    pub config: PathBuf,
    /// Override a config value, passed on to every child (repeatable), e.g.
    /// `--set runtime.controller.fifo_priority=80`.
    #[arg(long = "set", value_name = "DOTTED.KEY=VALUE")]
    pub set: Vec<String>,
    /// Smoke-test sizes (seconds, not minutes; the figures mean little).
    #[arg(long)]
    pub quick: bool,
    /// Print the figures as one JSON document instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Keep the children's outputs (summaries, telemetry, logs) here; default: a temporary
    /// directory that is removed afterwards.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `hfpc bench bus`.
#[derive(Debug, Clone, clap::Args)]
pub struct BusArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Timed round trips per variant (split over the runs).
    #[arg(long, default_value_t = 20_000)]
    round_trips: u64,
    /// Runs (a fresh pair of peer processes each).
    #[arg(long, default_value_t = 4)]
    runs: u32,
    /// Round trips per block: the two variants alternate block by block.
    #[arg(long, default_value_t = 50)]
    block: u64,
    /// Warm-up round trips per variant and run (not timed).
    #[arg(long, default_value_t = 200)]
    warmup: u64,
    /// One round trip per period (µs) on an absolute grid; 0 = back to back.
    #[arg(long, default_value_t = 0)]
    period_us: u64,
}

/// `hfpc bench jitter`.
#[derive(Debug, Clone, clap::Args)]
pub struct JitterArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Length of each run (s).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Runs of each kind (probe, bare pipeline, services).
    #[arg(long, default_value_t = 3)]
    runs: u32,
    /// The bare pipeline's controller-shaped process wakes this long after t_k (µs).
    #[arg(long, default_value_t = bench::pipeline::DEFAULT_OFFSET_NS / 1000)]
    pipeline_offset_us: u64,
    /// … and spins at most this long for a sample not there yet (µs).
    #[arg(long, default_value_t = bench::pipeline::DEFAULT_SPIN_NS / 1000)]
    pipeline_spin_us: u64,
    /// Leave out the event-driven variant of the bare pipeline.
    #[arg(long)]
    no_event_pipeline: bool,
}

/// `hfpc bench completion`.
#[derive(Debug, Clone, clap::Args)]
pub struct CompletionArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Consecutive runs of the main command.
    #[arg(long, default_value_t = 50)]
    runs: u32,
    /// Run length (s); default: the reference's own, as `hfpc run` without `--duration`.
    #[arg(long)]
    duration: Option<f64>,
}

/// `hfpc bench pipe` (internal: one end of a bare-pipeline run).
#[derive(Debug, Clone, clap::Args)]
pub struct PipeArgs {
    #[arg(long)]
    config: PathBuf,
    #[arg(long = "set")]
    set: Vec<String>,
    /// a | b.
    #[arg(long)]
    end: bench::pipeline::End,
    /// time-triggered | event-driven.
    #[arg(long)]
    shape: bench::pipeline::Shape,
    #[arg(long)]
    prefix: String,
    #[arg(long)]
    duration: f64,
    #[arg(long)]
    offset_ns: u64,
    #[arg(long)]
    spin_ns: u64,
}

/// `hfpc bench lockstep`.
#[derive(Debug, Clone, clap::Args)]
pub struct LockstepArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Simulated length (s); default: the paper experiment's.
    #[arg(long)]
    duration: Option<f64>,
    /// Runs of each kind.
    #[arg(long, default_value_t = 3)]
    runs: u32,
}

/// `hfpc bench realtime`.
#[derive(Debug, Clone, clap::Args)]
pub struct RealtimeArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Length of the run (s).
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Keep `task.laps` as configured (by default it is raised so that the triangle is traced
    /// for the whole run).
    #[arg(long)]
    no_fill_laps: bool,
}

/// `hfpc bench peer` (internal: one end of a bus-benchmark run).
#[derive(Debug, Clone, clap::Args)]
pub struct PeerArgs {
    #[arg(long)]
    config: PathBuf,
    #[arg(long = "set")]
    set: Vec<String>,
    /// plant | controller.
    #[arg(long)]
    side: bench::bus::Side,
    #[arg(long)]
    prefix: String,
    #[arg(long)]
    block: u64,
    #[arg(long)]
    rounds: u64,
    #[arg(long)]
    warmup: u64,
    #[arg(long, default_value_t = 0)]
    period_ns: u64,
}

/// Role whose scheduling the probe takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ProbeRole {
    /// `runtime.plant`.
    Plant,
    /// `runtime.controller`.
    Controller,
    /// `runtime.estimator`.
    Estimator,
}

/// `hfpc bench probe` (internal: the reference absolute-sleep loop).
#[derive(Debug, Clone, clap::Args)]
pub struct ProbeArgs {
    #[arg(long)]
    config: PathBuf,
    #[arg(long = "set")]
    set: Vec<String>,
    #[arg(long, value_enum, default_value = "controller")]
    role: ProbeRole,
    #[arg(long)]
    duration: f64,
}

/// The benchmarks.
/// `hfpc bench viewer`.
#[derive(Debug, Clone, clap::Args)]
pub struct ViewerArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Length of the real-time run (s).
    #[arg(long, default_value_t = 40.0)]
    duration: f64,
    /// Length of each window (s); the arms alternate A B B A.
    #[arg(long, default_value_t = 2.0)]
    window: f64,
    /// Left out at the start of each window (s).
    #[arg(long, default_value_t = 0.25)]
    settle: f64,
}

/// `hfpc bench bridge`.
#[derive(Debug, Clone, clap::Args)]
pub struct BridgeArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Robot counts (comma-separated).
    #[arg(long, default_value = "1,4,16", value_delimiter = ',')]
    robots: Vec<usize>,
    /// Simulated seconds of each robot's lockstep run.
    #[arg(long, default_value_t = 1.0)]
    duration: f64,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum BenchCommand {
    /// N lockstep robots bridged over Zenoh to one monitor vs bare Zenoh (N = 1, 4, 16).
    Bridge(BridgeArgs),
    /// Bus overhead: hfpc round trip vs bare iceoryx2 ping-pong (goal ≤ 1.3×).
    Bus(BusArgs),
    /// Jitter and deadlines: services vs absolute-sleep probe, interleaved (goal ≤ 1.2× at p99).
    Jitter(JitterArgs),
    /// Lockstep throughput: 3 processes vs 1 process (goal ≥ 0.5×).
    Lockstep(LockstepArgs),
    /// Long real-time run: controller vs concurrent probe, CPU, tracking vs lockstep.
    Realtime(RealtimeArgs),
    /// The controller's sample→command latency with and without a connected Foxglove viewer,
    /// one real-time run, interleaved windows.
    Viewer(ViewerArgs),
    /// Internal: one end of a bus-benchmark run.
    #[command(hide = true)]
    Peer(PeerArgs),
    /// The main command N times back to back: completed / faulted runs, spread of the metrics.
    Completion(CompletionArgs),
    /// Internal: the reference probe.
    #[command(hide = true)]
    Probe(ProbeArgs),
    /// Internal: one end of the bare pipeline.
    #[command(hide = true)]
    Pipe(PipeArgs),
}

/// Arguments of `hfpc bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: BenchCommand,
}

fn check_duration(d: f64) -> Result<f64, BenchError> {
    if d.is_finite() && d > 0.0 {
        Ok(d)
    } else {
        Err(BenchError::Config(format!(
            "--duration must be a positive number of seconds, got {d}"
        )))
    }
}

fn common(a: &CommonArgs) -> Result<(Common, bool), BenchError> {
    let (work_dir, temporary) = match &a.out {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("hfpc-bench-{}", std::process::id())),
            true,
        ),
    };
    std::fs::create_dir_all(&work_dir)
        .map_err(|e| BenchError::Io(format!("{}: {e}", work_dir.display())))?;
    let c = Common {
        config: std::fs::canonicalize(&a.config)
            .map_err(|e| BenchError::Config(format!("{}: {e}", a.config.display())))?,
        sets: a.set.clone(),
        quick: a.quick,
        work_dir,
    };
    // Refuse a bad configuration before starting anything.
    c.load(&[])?;
    Ok((c, temporary))
}

fn run_bench(cmd: &BenchCommand) -> Result<(Report, CommonArgs, Common, bool), BenchError> {
    Ok(match cmd {
        BenchCommand::Bus(a) => {
            let (c, tmp) = common(&a.common)?;
            let spec = if a.common.quick {
                bench::bus::BusSpec {
                    round_trips: 400,
                    runs: 2,
                    block: 50,
                    warmup: 50,
                    period_ns: a.period_us * 1000,
                }
            } else {
                bench::bus::BusSpec {
                    round_trips: a.round_trips.max(1),
                    runs: a.runs.max(1),
                    block: a.block.max(1),
                    warmup: a.warmup,
                    period_ns: a.period_us * 1000,
                }
            };
            (bench::bus::run(&c, &spec)?, a.common.clone(), c, tmp)
        }
        BenchCommand::Jitter(a) => {
            let (c, tmp) = common(&a.common)?;
            let (duration_s, runs) = if a.common.quick {
                (0.3, 1)
            } else {
                (check_duration(a.duration)?, a.runs.max(1))
            };
            let spec = bench::jitter::JitterSpec {
                duration_s,
                runs,
                pipeline_offset_ns: a.pipeline_offset_us.saturating_mul(1000),
                pipeline_spin_ns: a.pipeline_spin_us.saturating_mul(1000),
                pipeline_event: !a.no_event_pipeline,
            };
            (bench::jitter::run(&c, &spec)?, a.common.clone(), c, tmp)
        }
        BenchCommand::Lockstep(a) => {
            let (c, tmp) = common(&a.common)?;
            let spec = if a.common.quick {
                bench::lockstep::LockstepSpec {
                    duration_s: Some(0.2),
                    runs: 1,
                }
            } else {
                bench::lockstep::LockstepSpec {
                    duration_s: a.duration.map(check_duration).transpose()?,
                    runs: a.runs.max(1),
                }
            };
            (bench::lockstep::run(&c, &spec)?, a.common.clone(), c, tmp)
        }
        BenchCommand::Realtime(a) => {
            let (c, tmp) = common(&a.common)?;
            let spec = bench::realtime::RealtimeSpec {
                duration_s: if a.common.quick {
                    0.3
                } else {
                    check_duration(a.duration)?
                },
                fill_laps: !a.no_fill_laps,
            };
            (bench::realtime::run(&c, &spec)?, a.common.clone(), c, tmp)
        }
        BenchCommand::Viewer(a) => {
            let (c, tmp) = common(&a.common)?;
            let spec = if a.common.quick {
                crate::cli::bench_viewer::ViewerSpec {
                    duration_s: 3.0,
                    window_s: 0.5,
                    settle_s: 0.1,
                }
            } else {
                let window_s = check_duration(a.window)?;
                if !(a.settle.is_finite() && a.settle >= 0.0 && a.settle < window_s) {
                    return Err(BenchError::Config(format!(
                        "--settle must be in [0, --window), got {}",
                        a.settle
                    )));
                }
                crate::cli::bench_viewer::ViewerSpec {
                    duration_s: check_duration(a.duration)?,
                    window_s,
                    settle_s: a.settle,
                }
            };
            (
                crate::cli::bench_viewer::run(&c, &spec)?,
                a.common.clone(),
                c,
                tmp,
            )
        }
        BenchCommand::Completion(a) => {
            let (c, tmp) = common(&a.common)?;
            let spec = if a.common.quick {
                bench::completion::CompletionSpec {
                    runs: 2,
                    duration_s: Some(0.5),
                }
            } else {
                bench::completion::CompletionSpec {
                    runs: a.runs.max(1),
                    duration_s: a.duration.map(check_duration).transpose()?,
                }
            };
            (bench::completion::run(&c, &spec)?, a.common.clone(), c, tmp)
        }
        BenchCommand::Bridge(a) => {
            let (c, tmp) = common(&a.common)?;
            let spec = bench::bridge::BridgeSpec {
                robots: if a.common.quick {
                    vec![1, 2]
                } else {
                    a.robots.iter().copied().filter(|&n| n > 0).collect()
                },
                duration_s: if a.common.quick {
                    0.1
                } else {
                    check_duration(a.duration)?
                },
            };
            (bench::bridge::run(&c, &spec)?, a.common.clone(), c, tmp)
        }
        BenchCommand::Peer(_) | BenchCommand::Probe(_) | BenchCommand::Pipe(_) => {
            unreachable!("children are dispatched before")
        }
    })
}

fn child(cmd: &BenchCommand) -> Option<Result<(), BenchError>> {
    let load = |config: &PathBuf, set: &[String]| {
        hfpc_config::Config::load(config, set).map_err(|e| BenchError::Config(e.to_string()))
    };
    match cmd {
        BenchCommand::Peer(a) => Some(load(&a.config, &a.set).and_then(|cfg| {
            bench::bus::child_main(
                &cfg,
                &bench::bus::PeerSpec {
                    side: a.side,
                    prefix: a.prefix.clone(),
                    block: a.block,
                    rounds: a.rounds,
                    warmup: a.warmup,
                    period_ns: a.period_ns,
                },
            )
        })),
        BenchCommand::Probe(a) => Some(load(&a.config, &a.set).and_then(|cfg| {
            let role = match a.role {
                ProbeRole::Plant => Role::Plant,
                ProbeRole::Controller => Role::Controller,
                ProbeRole::Estimator => Role::Estimator,
            };
            check_duration(a.duration).and_then(|d| bench::probe::child_main(&cfg, role, d))
        })),
        BenchCommand::Pipe(a) => Some(load(&a.config, &a.set).and_then(|cfg| {
            check_duration(a.duration).and_then(|d| {
                bench::pipeline::child_main(
                    &cfg,
                    &bench::pipeline::PipeChildSpec {
                        end: a.end,
                        shape: a.shape,
                        prefix: a.prefix.clone(),
                        duration_s: d,
                        offset_ns: a.offset_ns,
                        spin_ns: a.spin_ns,
                    },
                )
            })
        })),
        _ => None,
    }
}

/// The iceoryx2 prefix and owner pid of a bench file name: `hfpcb_<tag>_<pid>_<n>_<t>_…`
/// (`hfpc_bench::unique_prefix`).
fn bench_prefix(file_name: &str) -> Option<(String, u32)> {
    let fields: Vec<&str> = file_name.split('_').collect();
    // The tag may hold '_': the pid is the first number after it, n and t follow.
    let at = (2..fields.len()).find(|&i| fields[i].parse::<u32>().is_ok())?;
    let pid = fields[at].parse().ok()?;
    let end = at + 3;
    (fields.len() > end && fields[at + 1..end].iter().all(|f| f.parse::<u64>().is_ok()))
        .then(|| format!("{}_", fields[..end].join("_")))
        .map(|p| (p, pid))
}

/// Release the bench domains whose run is over: those of a dead bench process (a crash), or
/// of `finished` (this process, after its runs). Each run has its own prefix, so nothing else
/// uses them (`hfpc_bus::release_domain`).
fn release_bench_domains(finished: Option<u32>) {
    for prefix in hfpc_bus::abandoned_domains("hfpcb_", bench_prefix, finished) {
        match hfpc_bus::release_domain(&prefix) {
            Ok(r) if r.live_nodes > 0 => {
                tracing::warn!(
                    prefix,
                    live = r.live_nodes,
                    "bench domain still in use; kept"
                )
            }
            Ok(_) => {}
            Err(e) => tracing::warn!(prefix, "bench domain not released: {e}"),
        }
    }
}

/// Run `hfpc bench`.
pub fn run(args: &BenchArgs) -> ExitCode {
    if let Some(r) = child(&args.command) {
        return match r {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("hfpc bench: {e}");
                ExitCode::from(e.exit_code())
            }
        };
    }
    // A bench run that crashed left its domains behind: release them before this one starts,
    // and this run's own once it is over.
    release_bench_domains(None);
    let result = run_bench(&args.command);
    release_bench_domains(Some(std::process::id()));
    match result {
        Ok((report, a, c, temporary)) => {
            if a.json {
                match serde_json::to_string_pretty(&report.json) {
                    Ok(s) => println!("{s}"),
                    Err(e) => {
                        eprintln!("hfpc bench: {e}");
                        return ExitCode::from(1);
                    }
                }
            } else {
                print!("{}", report.text);
            }
            if temporary {
                let _ = std::fs::remove_dir_all(&c.work_dir);
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("hfpc bench: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
