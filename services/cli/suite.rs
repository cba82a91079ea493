//! `socialstar suite`: every policy on every scenario family's test layouts
//! (`socialstar_report::suite`), with Social A*'s bars. This module only turns flags into a
//! [`SuiteSpec`]; policies resolve as for `socialstar report`.

use crate::config::Config;
use crate::report::{check_checkpoints, parse_checkpoint, resolve, CheckpointArg, POLICIES};
use anyhow::{bail, Context, Result};
use clap::Args;
use socialstar_report::comparison::PolicyEntry;
use socialstar_report::suite::{self, SuiteSpec};
use socialstar_sim::families::{Family, ALL};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct SuiteArgs {
    /// Weights for a learned policy, POLICY=FILE (repeatable). Without it a learned policy uses
    /// its shipped model, if there is one.
    #[arg(long = "checkpoint", value_name = "POLICY=FILE", value_parser = parse_checkpoint)]
    checkpoints: Vec<CheckpointArg>,
    /// Run only these policies (repeatable; default: every one that can run).
    #[arg(long = "policy", value_name = "NAME")]
    policies: Vec<String>,
    /// Run only these families (repeatable; default: all). `socialstar suite --list` names them.
    #[arg(long = "family", value_name = "NAME")]
    families: Vec<String>,
    /// Test layouts per family: layout i uses seed i of the family's test split.
    #[arg(long, default_value_t = suite::DEFAULT_SEEDS)]
    seeds: usize,
    /// Output folder.
    #[arg(long, default_value = "runs/suite")]
    out: PathBuf,
    /// Threads running layouts (default: one per core). The outputs do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Configuration file (default: the built-in configs/default.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print the families and what each holds, then exit.
    #[arg(long)]
    list: bool,
}

/// The families named by `--family` (all when none), refusing unknown names.
pub fn families(names: &[String]) -> Result<Vec<Family>> {
    if names.is_empty() {
        return Ok(ALL.to_vec());
    }
    names
        .iter()
        .map(|n| {
            Family::by_name(n).with_context(|| {
                let known: Vec<String> = ALL.iter().map(|f| f.name()).collect();
                format!("--family {n}: unknown family (known: {})", known.join(", "))
            })
        })
        .collect()
}

/// Threads from `--threads` (default: one per core).
pub fn threads(given: Option<usize>) -> Result<usize> {
    match given {
        Some(n) if (1..=256).contains(&n) => Ok(n),
        Some(n) => bail!("--threads must be in 1..=256, got {n}"),
        None => Ok(std::thread::available_parallelism().map_or(2, |n| n.get())),
    }
}

pub fn run(args: SuiteArgs) -> Result<()> {
    if args.list {
        for f in ALL {
            println!("{:<16} {}", f.name(), f.description());
        }
        return Ok(());
    }
    let started = Instant::now();
    if args.seeds == 0 || args.seeds > suite::MAX_SEEDS {
        bail!("--seeds must be in 1..={}, got {}", suite::MAX_SEEDS, args.seeds);
    }
    let threads = threads(args.threads)?;
    let families = families(&args.families)?;
    for p in &args.policies {
        if !POLICIES.iter().any(|(n, _)| n == p) {
            let known: Vec<&str> = POLICIES.iter().map(|(n, _)| *n).collect();
            bail!("--policy {p}: unknown policy (known: {})", known.join(", "));
        }
    }
    let cfg = Config::load(args.config.as_deref())?;
    check_checkpoints(&args.checkpoints)?;
    let mut policies = Vec::new();
    for (name, label) in POLICIES {
        if !args.policies.is_empty() && !args.policies.iter().any(|p| p == name) {
            continue;
        }
        let given = args.checkpoints.iter().find(|c| c.policy == name).map(|c| c.path.as_path());
        policies.push(PolicyEntry { name: name.into(), label: label.into(), status: resolve(name, given, &cfg)? });
    }
    let spec = SuiteSpec {
        out: args.out.clone(),
        seeds: args.seeds,
        families,
        threads,
        env: cfg.env,
        policies: &policies,
        command: command_line(&args),
    };
    let outcome = suite::run_suite(&spec).context("running the suite")?;
    for b in &outcome.bars {
        println!(
            "{}: {} {} — {}: {}",
            b.family,
            b.criterion,
            b.threshold,
            b.measured,
            if b.met { "met" } else { "NOT met" }
        );
    }
    let met = outcome.bars.iter().filter(|b| b.met).count();
    println!(
        "suite: {} episodes on {threads} thread{} in {:.1} s; bars met {met} of {}; wrote {} files, read {}",
        outcome.episodes,
        if threads == 1 { "" } else { "s" },
        started.elapsed().as_secs_f64(),
        outcome.bars.len(),
        outcome.files.len(),
        args.out.join("suite.md").display()
    );
    Ok(())
}

/// The command that makes the same suite: no --out and no --threads (neither changes a byte).
fn command_line(args: &SuiteArgs) -> String {
    let mut parts = vec!["socialstar suite".to_string()];
    if let Some(c) = &args.config {
        parts.push(format!("--config {}", c.display()));
    }
    for c in &args.checkpoints {
        parts.push(format!("--checkpoint {}={}", c.policy, c.path.display()));
    }
    for p in &args.policies {
        parts.push(format!("--policy {p}"));
    }
    for f in &args.families {
        parts.push(format!("--family {f}"));
    }
    parts.push(format!("--seeds {}", args.seeds));
    parts.join(" ")
}
