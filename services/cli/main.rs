//! The `socialstar` command line: parses flags into typed configuration and calls the
//! libraries. Errors are printed with their full context chain and exit non-zero.

mod cluster;
mod config;
mod eval;
mod policies;
mod query;
mod report;
mod router;
mod selection;
mod service_args;
mod suite;
mod train;
mod train_cluster;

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
    /// Ask a running evaluator over Zenoh and print its JSON reply.
    Query(query::QueryArgs),
    /// The paper's evaluation for every policy: Tables 2–5, figures and index.md.
    Report(report::ReportArgs),
    /// Every policy on every scenario family's test layouts, with Social A*'s bars.
    Suite(suite::SuiteArgs),
    #[command(flatten)]
    Service(cluster::Service),
}

fn main() -> ExitCode {
    socialstar_runtime::init_tracing();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train(args) => train::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Query(args) => query::run(args),
        Command::Report(args) => report::run(args),
        Command::Suite(args) => suite::run(args),
        Command::Service(s) => cluster::run(s),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
