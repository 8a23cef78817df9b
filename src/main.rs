//! `hfpc`: the user-facing command line (dispatch only; each subcommand lives in src/cli/).
use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Adaptive hybrid force-position control of a robot arm with DC motors.
#[derive(Debug, Parser)]
#[command(name = "hfpc", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Run the paper's experiment in one process (metrics, telemetry, figures).
    Simulate(hfpc::cli::simulate::SimulateArgs),
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Cmd::Simulate(a) => hfpc::cli::simulate::run(&a),
    }
}
