//! `advswarm`: the launcher and lab of the advswarm system.
//!
//! Subcommands: `replay` runs the estimator over a recorded trace (JSON lines).

mod config;
mod replay;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Perception-based multi-robot coordination under adversarial perception.
#[derive(Debug, Parser)]
#[command(name = "advswarm", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run localization + gating + Kalman filter + observability over a recorded trace and print
    /// one JSON object per input line (format: README, "Replay a trace").
    Replay(replay::ReplayArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Replay(args) => replay::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
