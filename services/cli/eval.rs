//! `socialstar eval`: one policy on one scenario; writes metrics.json and trajectories.svg.

use crate::config::Config;
use anyhow::{bail, Context, Result};
use clap::Args;
use socialstar_sim::env::{Env, Outcome};
use socialstar_sim::eval::{evaluate, run_episode, Metrics};
use socialstar_sim::families::{Split, Spread};
use socialstar_sim::scenario::Scenario;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A scenario file, or a shipped scenario's name (paper_s1 … paper_s4, circle_crossing, …).
    #[arg(long, required_unless_present = "family", conflicts_with = "family")]
    scenario: Option<String>,
    /// A scenario family of `socialstar suite` instead (`socialstar suite --list`): episode i
    /// runs test layout S + i with seed S + i, exactly as the suite does.
    #[arg(long)]
    family: Option<String>,
    /// social-astar, sarl-star, iarl, orca, sfm or astar-follow.
    #[arg(long)]
    policy: String,
    /// Weights of a learned policy (default: the shipped model).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Number of episodes; episode i uses seed S + i.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// First episode seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder (default: runs/eval/<scenario>-<policy>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Configuration file (default: the built-in configs/default.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// How many episodes to draw in trajectories.svg.
    #[arg(long, default_value_t = 5)]
    draw: usize,
}

pub fn run(args: EvalArgs) -> Result<()> {
    if args.episodes == 0 || args.episodes > 100_000 {
        bail!("--episodes must be in 1..=100000, got {}", args.episodes);
    }
    let cfg = Config::load(args.config.as_deref())?;
    let mut policy = crate::policies::by_name(&args.policy, args.checkpoint.as_deref(), &cfg)?;
    let (scenario, records) = match (&args.scenario, &args.family) {
        (Some(path), _) => {
            let scenario = Scenario::load(path).context("loading the scenario")?;
            let mut env = Env::new(scenario.clone(), cfg.env).context("building the environment")?;
            let records = evaluate(&mut env, policy.as_mut(), args.episodes, args.seed, args.draw)?;
            (scenario, records)
        }
        (None, Some(family)) => {
            let family = crate::suite::families(std::slice::from_ref(family))?[0];
            let mut records = Vec::with_capacity(args.episodes);
            let mut first = None;
            for i in 0..args.episodes as u64 {
                let index = args.seed.wrapping_add(i);
                let scenario = family
                    .scenario(Split::Test, index, Spread::Test)
                    .with_context(|| format!("drawing layout {index} of {}", family.name()))?;
                let mut env = Env::new(scenario.clone(), cfg.env).context("building the environment")?;
                // Only the first layout is drawn: the others have other walls.
                records.push(run_episode(&mut env, policy.as_mut(), index, i == 0 && args.draw > 0)?);
                first.get_or_insert(scenario);
            }
            (first.context("no episode")?, records)
        }
        (None, None) => bail!("give --scenario or --family"),
    };
    let name = scenario.spec.name.clone();
    let out = args.out.unwrap_or_else(|| PathBuf::from(format!("runs/eval/{}-{}", path_safe(&name), args.policy)));
    let metrics = Metrics::summarize(&name, &args.policy, args.seed, &records);
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let metrics_path = out.join("metrics.json");
    let json = serde_json::to_string_pretty(&metrics)?;
    std::fs::write(&metrics_path, json + "\n").with_context(|| format!("cannot write {}", metrics_path.display()))?;
    let runs: Vec<(String, &socialstar_sim::eval::Trajectory)> = records
        .iter()
        .filter_map(|r| {
            let label = match r.outcome {
                Outcome::Success => format!("seed {}: success {:.1} s", r.seed, r.nav_time_s.unwrap_or(0.0)),
                o => format!("seed {}: {}", r.seed, serde_json::to_value(o).ok()?.as_str()?),
            };
            r.trajectory.as_ref().map(|t| (label, t))
        })
        .collect();
    let svg = out.join("trajectories.svg");
    let title = format!("{} on {name}", args.policy);
    socialstar_report::trajectories_svg(&svg, &title, &scenario, &runs)?;
    let nav = metrics.nav_time_s.map_or("n/a".to_string(), |m| format!("{:.2} s", m.mean));
    let dist = metrics.min_distance_m.map_or("n/a".to_string(), |m| format!("{:.2} m", m.mean));
    println!(
        "{} on {name}: {} episodes, success {:.3}, collision {:.3}, timeout {:.3}, nav time {nav}, min distance {dist}\nwrote {} and {}",
        args.policy,
        metrics.episodes,
        metrics.success_rate,
        metrics.collision_rate,
        metrics.timeout_rate,
        metrics_path.display(),
        svg.display()
    );
    Ok(())
}

/// `name` as one folder name: a scenario file's `name` may hold `/`, `..` or anything, and the
/// default output folder must stay under runs/eval/.
fn path_safe(name: &str) -> String {
    let safe: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') { c } else { '_' }).collect();
    if safe.chars().all(|c| c == '.') {
        "scenario".into()
    } else {
        safe
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_scenario_name_cannot_leave_the_output_folder() {
        assert_eq!(super::path_safe("paper_s1"), "paper_s1");
        assert_eq!(super::path_safe("../../etc/x y"), ".._.._etc_x_y");
        assert_eq!(super::path_safe(".."), "scenario");
        assert_eq!(super::path_safe(""), "scenario");
    }
}
