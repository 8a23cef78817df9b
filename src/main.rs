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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut out = String::new();
    let result = match &cli.command {
        Command::Model(args) => hfpc::cli::model::run(args, &mut out),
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
