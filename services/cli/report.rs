//! `socialstar report`: the paper's evaluation (Tables 2–5, the circle_crossing summary, the
//! figures and index.md) for every policy. This module only turns flags into a
//! [`ReportSpec`]: it resolves each policy through the agent's registry (a `--checkpoint
//! POLICY=FILE`, else the shipped model) and leaves running and writing to
//! `socialstar_report::comparison`.

use crate::config::Config;
use anyhow::{bail, Context, Result};
use clap::Args;
use socialstar_agent::checkpoint;
use socialstar_agent::registry::{self, PolicyError};
use socialstar_report::comparison::{self, ModelInfo, PolicyEntry, PolicyFactory, PolicyStatus, ReportSpec};
use socialstar_sim::policy::BASELINES;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The report's policies in column order: (command-line name, the paper's name).
pub(crate) const POLICIES: [(&str, &str); 6] = [
    ("social-astar", "Social A*"),
    ("sarl-star", "SARL*"),
    ("iarl", "IARL"),
    ("orca", "ORCA"),
    ("sfm", "SFM"),
    ("astar-follow", "A* follow"),
];

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Weights for a learned policy, POLICY=FILE (repeatable; e.g. sarl-star=runs/sarl/model.safetensors).
    /// Without it a learned policy uses its model shipped in configs/models/, if there is one.
    #[arg(long = "checkpoint", value_name = "POLICY=FILE", value_parser = parse_checkpoint)]
    checkpoints: Vec<CheckpointArg>,
    /// Output folder.
    #[arg(long, default_value = "runs/report")]
    out: PathBuf,
    /// First seed: trial i on the paper's scenarios and episode i on circle_crossing use seed S + i.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Episodes on circle_crossing for the summary table (fewer for a quick look).
    #[arg(long, default_value_t = comparison::DEFAULT_CIRCLE_EPISODES)]
    circle_episodes: usize,
    /// Test layouts per scenario family in the report's run of `socialstar suite` (0: skip it).
    #[arg(long, default_value_t = socialstar_report::suite::DEFAULT_SEEDS)]
    suite_seeds: usize,
    /// Episodes per start position of the paper_s1 start sweep (0: skip it).
    #[arg(long, default_value_t = 10)]
    sweep_layouts: usize,
    /// Threads running episodes (default: one per core). The outputs do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Configuration file (default: the built-in configs/default.toml).
    #[arg(long)]
    config: Option<PathBuf>,
}

/// One `--checkpoint POLICY=FILE`.
#[derive(Debug, Clone)]
pub(crate) struct CheckpointArg {
    pub(crate) policy: String,
    pub(crate) path: PathBuf,
}

pub(crate) fn parse_checkpoint(s: &str) -> Result<CheckpointArg, String> {
    match s.split_once('=') {
        Some((policy, path)) if !policy.trim().is_empty() && !path.is_empty() => {
            Ok(CheckpointArg { policy: policy.trim().to_string(), path: PathBuf::from(path) })
        }
        _ => Err(format!("expected POLICY=FILE (e.g. sarl-star=runs/sarl/model.safetensors), got `{s}`")),
    }
}

pub fn run(args: ReportArgs) -> Result<()> {
    let started = Instant::now();
    let max = comparison::MAX_CIRCLE_EPISODES;
    if args.circle_episodes == 0 || args.circle_episodes > max {
        bail!("--circle-episodes must be in 1..={max}, got {}", args.circle_episodes);
    }
    let threads = crate::suite::threads(args.threads)?;
    if args.suite_seeds > socialstar_report::suite::MAX_SEEDS {
        bail!("--suite-seeds must be at most {}, got {}", socialstar_report::suite::MAX_SEEDS, args.suite_seeds);
    }
    if args.sweep_layouts > 1000 {
        bail!("--sweep-layouts must be at most 1000, got {}", args.sweep_layouts);
    }
    let cfg = Config::load(args.config.as_deref())?;
    check_checkpoints(&args.checkpoints)?;
    let mut policies = Vec::new();
    for (name, label) in POLICIES {
        let given = args.checkpoints.iter().find(|c| c.policy == name).map(|c| c.path.as_path());
        policies.push(PolicyEntry { name: name.into(), label: label.into(), status: resolve(name, given, &cfg)? });
    }
    let spec = ReportSpec {
        out: args.out.clone(),
        seed: args.seed,
        circle_episodes: args.circle_episodes,
        threads,
        env: cfg.env,
        policies,
        suite_seeds: args.suite_seeds,
        sweep_layouts: args.sweep_layouts,
        command: command_line(&args),
    };
    let outcome = comparison::write_report(&spec).context("writing the report")?;
    for w in &outcome.warnings {
        eprintln!("warning: {w}");
    }
    for q in &outcome.quality {
        let result = match q.met {
            Some(true) => "met",
            Some(false) => "NOT met",
            None => "(reference)",
        };
        println!("{}: {} {} — {}: {result}", q.scenario, q.criterion, q.threshold, q.measured);
    }
    println!("{}", outcome.verdict.replace("**", ""));
    println!(
        "report: {} episodes on {threads} thread{} in {:.1} s; wrote {} files, read {}",
        outcome.episodes,
        if threads == 1 { "" } else { "s" },
        started.elapsed().as_secs_f64(),
        outcome.files.len(),
        args.out.join("index.md").display()
    );
    Ok(())
}

/// Refuses a `--checkpoint` for an unknown, reserved or non-learned policy, twice the same
/// policy, or a file that is not there — before any episode runs.
pub(crate) fn check_checkpoints(checkpoints: &[CheckpointArg]) -> Result<()> {
    for (i, c) in checkpoints.iter().enumerate() {
        if checkpoints[..i].iter().any(|d| d.policy == c.policy) {
            bail!("--checkpoint given twice for `{}`", c.policy);
        }
        if BASELINES.contains(&c.policy.as_str()) {
            bail!(
                "--checkpoint {}={}: `{}` is not learned and takes no checkpoint",
                c.policy,
                c.path.display(),
                c.policy
            );
        }
        registry::check_name(&c.policy).with_context(|| format!("--checkpoint {}={}", c.policy, c.path.display()))?;
        if !c.path.is_file() {
            bail!("--checkpoint {}={}: no such file {}", c.policy, c.path.display(), c.path.display());
        }
    }
    Ok(())
}

/// Whether `name` runs, and with which model.
pub(crate) fn resolve(name: &str, given: Option<&Path>, cfg: &Config) -> Result<PolicyStatus> {
    if BASELINES.contains(&name) {
        return Ok(PolicyStatus::Available { factory: factory(name, None, cfg), model: None });
    }
    let (path, shown) = match given {
        Some(p) => (p.to_path_buf(), p.display().to_string()),
        None => match registry::shipped_model(name) {
            Some(p) => (p, format!("configs/models/{name}.safetensors (shipped)")),
            None => {
                return Ok(PolicyStatus::Unavailable {
                    cell: "not available".into(),
                    reason: "not available (no model shipped)".into(),
                })
            }
        },
    };
    match registry::check_name(name) {
        Ok(()) => {}
        // A model lies in configs/models/ but this build cannot run it (its policy code is not
        // in yet): say so rather than fail the whole report. A --checkpoint for it was refused
        // earlier.
        Err(PolicyError::NotBuilt(_)) => {
            return Ok(PolicyStatus::Unavailable {
                cell: "not available".into(),
                reason: format!("not available (a model is shipped, but this version does not build `{name}`)"),
            })
        }
        Err(e) => return Err(e.into()),
    }
    let make = factory(name, Some(path.clone()), cfg);
    // Load it once here, so that a bad model is an error naming the file before any episode.
    make().map_err(|e| anyhow::anyhow!("{e}")).with_context(|| format!("loading the model of `{name}`"))?;
    // A zero in the record means "not recorded" (the cluster counts steps, not episodes).
    // Read as plain JSON: every learned policy's record has these keys, whatever its network.
    let record: Option<serde_json::Value> =
        std::fs::read_to_string(checkpoint::record_path(&path)).ok().and_then(|text| serde_json::from_str(&text).ok());
    let summary = record.map(|r| {
        let count = |key: &str| r.get(key).and_then(|v| v.as_u64()).unwrap_or(0);
        let mut parts = vec![format!("policy `{}`", r.get("policy").and_then(|p| p.as_str()).unwrap_or(name))];
        if count("env_steps") > 0 {
            parts.push(format!("{} env steps", count("env_steps")));
        }
        if count("episodes") > 0 {
            parts.push(format!("{} episodes", count("episodes")));
        }
        parts.push(format!("training seed {}", count("seed")));
        parts.join(", ")
    });
    let train_log = socialstar_report::train_log::beside(&path).map(|log| {
        let shown_log = match given {
            Some(_) => log.display().to_string(),
            None => {
                format!("configs/models/{}", log.file_name().map_or_else(String::new, |f| f.to_string_lossy().into()))
            }
        };
        (log, shown_log)
    });
    Ok(PolicyStatus::Available { factory: make, model: Some(ModelInfo { shown, train_log, summary }) })
}

/// A factory building `name` (with `checkpoint` for a learned one) under this run's config.
fn factory(name: &str, checkpoint: Option<PathBuf>, cfg: &Config) -> PolicyFactory {
    let (name, env, opts) = (name.to_string(), cfg.env, registry::PolicyOptions::of(&cfg.agent));
    Box::new(move || registry::by_name(&name, checkpoint.as_deref(), &env, opts).map_err(|e| e.to_string()))
}

/// The command that makes the same report, for index.md: no --out and no --threads (neither
/// changes a byte of the output).
fn command_line(args: &ReportArgs) -> String {
    let mut parts = vec!["socialstar report".to_string()];
    if let Some(c) = &args.config {
        parts.push(format!("--config {}", c.display()));
    }
    for c in &args.checkpoints {
        parts.push(format!("--checkpoint {}={}", c.policy, c.path.display()));
    }
    parts.push(format!("--seed {}", args.seed));
    parts.push(format!("--circle-episodes {}", args.circle_episodes));
    parts.push(format!("--suite-seeds {}", args.suite_seeds));
    parts.push(format!("--sweep-layouts {}", args.sweep_layouts));
    parts.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoint_flags_parse_or_say_what_is_expected() {
        let c = parse_checkpoint("sarl-star=a=b.safetensors").unwrap();
        assert_eq!((c.policy.as_str(), c.path.as_path()), ("sarl-star", Path::new("a=b.safetensors")));
        for bad in ["foo", "=x", "foo=", ""] {
            let e = parse_checkpoint(bad).unwrap_err();
            assert!(e.contains("expected POLICY=FILE"), "{e}");
        }
    }

    #[test]
    fn bad_checkpoints_are_refused_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("m.safetensors");
        std::fs::write(&file, b"x").unwrap();
        let arg = |p: &str, f: &Path| CheckpointArg { policy: p.into(), path: f.to_path_buf() };
        let cases = [
            (vec![arg("foo", &file)], "unknown policy `foo`"),
            (vec![arg("orca", &file)], "not learned"),
            (vec![arg("social-astar", &dir.path().join("none.safetensors"))], "no such file"),
            (vec![arg("social-astar", &file), arg("social-astar", &file)], "given twice"),
        ];
        for (args, needle) in cases {
            let e = format!("{:#}", check_checkpoints(&args).unwrap_err());
            assert!(e.contains(needle), "{e}");
        }
    }
}
