//! The `socialstar` command line: parses flags into typed configuration and calls the
//! libraries. Errors are printed with their full context chain and exit non-zero.

mod config;
mod eval;
mod policies;
mod train;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Crowd-aware robot navigation (Social A*): simulate, train, evaluate.
#[derive(Debug, Parser)]
#[command(name = "socialstar", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train Social A*: checkpoints, train_log.csv, reward curve and a final evaluation.
    Train(train::TrainArgs),
    /// Run a policy on a scenario; write metrics.json and trajectories.svg.
    Eval(eval::EvalArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train(args) => train::run(args),
        Command::Eval(args) => eval::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
