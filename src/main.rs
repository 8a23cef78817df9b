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
