//! `hfpc`: the user-facing command line. Each subcommand group lives in `hfpc::cli::<name>`;
//! this file only dispatches. Bad input → message on stderr, exit code 2.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Adaptive hybrid force-position control of a robot arm with DC motors.
#[derive(Debug, Parser)]
#[command(name = "hfpc", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Robot model: inspect a URDF, evaluate its dynamics.
    Model(hfpc::cli::model::ModelArgs),
    /// Simulated plant: open-loop runs.
    Plant(hfpc::cli::plant::PlantArgs),
    /// Run the paper's experiment in one process (metrics, telemetry, figures).
    Simulate(hfpc::cli::simulate::SimulateArgs),
    /// Run the experiment across the three service processes (plant, controller, estimator).
    Run(hfpc::cli::run::RunArgs),
    /// Live per-service diagnostics of a running deployment.
    Stats(hfpc::cli::stats::StatsArgs),
    /// Record every message of a deployment to MCAP (Foxglove, PlotJuggler).
    Record(hfpc::cli::record::RecordArgs),
    /// Live 3-D view of a deployment in Foxglove (WebSocket server, docs/telemetry.md).
    View(hfpc::cli::view::ViewArgs),
    /// Figures (paper's 2-7 and timing) from an MCAP recording.
    Plot(hfpc::cli::plot::PlotArgs),
    /// Republish a recording's plant messages on the bus.
    Replay(hfpc::cli::replay::ReplayArgs),
    /// Emergency stop: every service of the deployment zeroes its output (latched).
    Estop(hfpc::cli::safety::SafetyArgs),
    /// Re-enable after a fault or an e-stop: every service clears its latched faults.
    Enable(hfpc::cli::safety::SafetyArgs),
    /// The bus across hosts over Zenoh: export (robot host) or import (remote host).
    Bridge(hfpc::cli::bridge::BridgeArgs),
    /// Whole-system benchmarks, each next to a baseline measured in the same run.
    Bench(hfpc::cli::bench::BenchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut out = String::new();
    let result = match &cli.command {
        Command::Model(args) => hfpc::cli::model::run(args, &mut out),
        Command::Plant(args) => hfpc::cli::plant::run(args, &mut out),
        // Exit codes of its own (2 bad config, 1 output/run failure).
        Command::Simulate(args) => return hfpc::cli::simulate::run(args),
        Command::Run(args) => return hfpc::cli::run::run(args),
        Command::Stats(args) => return hfpc::cli::stats::run(args),
        Command::Record(args) => return hfpc::cli::record::run(args),
        Command::View(args) => return hfpc::cli::view::run(args),
        Command::Plot(args) => return hfpc::cli::plot::run(args),
        Command::Replay(args) => return hfpc::cli::replay::run(args),
        Command::Estop(args) => {
            return hfpc::cli::safety::run(args, hfpc_bus::safety::SafetyRequest::Estop)
        }
        Command::Enable(args) => {
            return hfpc::cli::safety::run(args, hfpc_bus::safety::SafetyRequest::Enable)
        }
        Command::Bridge(args) => return hfpc::cli::bridge::run(args),
        Command::Bench(args) => return hfpc::cli::bench::run(args),
    };
    match result {
        Ok(()) => {
            print!("{out}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
