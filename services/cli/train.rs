//! `socialstar train`: trains Social A* and writes checkpoints, train_log.csv, the reward
//! curve and a final evaluation under `--out`.
//!
//! By default the whole cluster runs in this process over Zenoh: an in-process router on a
//! loopback port, the replay, the learner, `--workers` workers and the evaluator, each with its
//! own session. `--single-process` runs the agent library's loop instead (one thread, exactly
//! reproducible for a seed).

use crate::config::Config;
use crate::policies::load_learned;
use crate::selection::{self, BackgroundValidation};
use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use socialstar_agent::checkpoint;
use socialstar_agent::iarl::Algorithm;
use socialstar_agent::train::{train, LogRow};
use socialstar_report::train_log::TrainLogRow;
use socialstar_sim::env::Env;
use socialstar_sim::eval::{evaluate, Metrics};
use socialstar_sim::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Configuration file (default: the built-in configs/default.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder for checkpoints, train_log.csv, reward_curve.svg and the final evaluation.
    #[arg(long, default_value = "runs/train")]
    out: PathBuf,
    /// Override `agent.train.seed`.
    #[arg(long)]
    seed: Option<u64>,
    /// Override `agent.train.episodes`.
    #[arg(long)]
    episodes: Option<u64>,
    /// Override `agent.train.max_wall_time_s`, in minutes.
    #[arg(long)]
    max_minutes: Option<f64>,
    /// Episodes of the final evaluation on circle_crossing (test seeds 0, 1, …).
    #[arg(long, default_value_t = 500)]
    eval_episodes: usize,
    /// Simulator workers of the in-process cluster [default: the number of cores].
    #[arg(long)]
    workers: Option<usize>,
    /// Run the single-threaded training loop instead of the cluster.
    #[arg(long)]
    single_process: bool,
}

pub fn run(args: TrainArgs) -> Result<()> {
    let mut cfg = Config::load(args.config.as_deref())?;
    if let Some(s) = args.seed {
        cfg.agent.train.seed = s;
    }
    if let Some(e) = args.episodes {
        anyhow::ensure!(e > 0, "--episodes must be ≥ 1");
        cfg.agent.train.episodes = e;
    }
    if let Some(m) = args.max_minutes {
        anyhow::ensure!(m.is_finite() && m > 0.0, "--max-minutes must be > 0, got {m}");
        cfg.agent.train.max_wall_time_s = m * 60.0;
    }
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    if cfg.cluster.learner.algorithm == Algorithm::Ppo {
        if let Some(m) = args.max_minutes {
            cfg.iarl.max_wall_time_s = m * 60.0;
        }
        if let Some(s) = args.seed {
            cfg.iarl.seed = s;
        }
        return train_iarl(&cfg, &args);
    }
    let bar = ProgressBar::new(cfg.agent.train.episodes);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} episodes  {msg}")
            .map(|s| s.progress_chars("=> "))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let mut on_episode = |row: &LogRow| {
        bar.set_position(row.episodes);
        bar.set_message(format!(
            "success {:.2} collision {:.2} loss {:.4} ε {:.2} {:.0} steps/s",
            row.success_rate,
            row.collision_rate,
            row.loss,
            row.epsilon,
            row.env_steps as f64 / started.elapsed().as_secs_f64().max(1e-9)
        ));
    };
    let policy = cfg.agent.network.layout.policy_name();
    let (chosen, validation) = if args.single_process {
        let summary = train(&cfg.agent, &cfg.env, policy, out, crate::config::git_commit(), &mut on_episode)
            .context("training")?;
        eprintln!(
            "trained {} episodes, {} steps, {} updates in {:.0} s",
            summary.episodes, summary.env_steps, summary.updates, summary.wall_time_s
        );
        bar.finish();
        (summary.best_checkpoint.clone().unwrap_or_else(|| summary.final_checkpoint.clone()), None)
    } else {
        let workers = args.workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
        anyhow::ensure!((1..=256).contains(&workers), "--workers must be in 1..=256, got {workers}");
        // The cluster keeps checkpoints along the way (`cluster.learner.keep_every`): choose
        // among them on the validation set, as the single-process loop does.
        let kept = checkpoint::kept_dir(&out.join("checkpoints"));
        let background = BackgroundValidation::start(kept.clone(), &cfg)?;
        let last = crate::train_cluster::run(&cfg, workers, out, &mut on_episode)?;
        bar.finish();
        let (chosen, validation) = selection::choose(&kept, last, &cfg, background.finish())?;
        (chosen, Some(validation))
    };
    let log = out.join("train_log.csv");
    reward_curve(&log, &out.join("reward_curve.svg"))?;
    eprintln!("evaluating {} on circle_crossing", chosen.display());
    let name = cfg.agent.network.layout.policy_name();
    let mut policy = load_learned(name, &chosen, &cfg)?;
    let metrics = final_evaluation(&mut policy, name, &cfg, args.eval_episodes, &out.join("eval"))?;
    let mut record = checkpoint::load_record(&chosen)?;
    fill_from_log(&mut record, &log)?;
    let validation = match validation {
        Some(v) => serde_json::json!(v),
        None => record.evaluation.get("validation").cloned().unwrap_or(serde_json::Value::Null),
    };
    record.evaluation = serde_json::json!({ "circle_crossing": metrics, "validation": validation });
    let (net, _) = checkpoint::load(&chosen, &socialstar_agent::Device::Cpu)?;
    checkpoint::save(&out.join("model.safetensors"), &net, &record)?;
    print_final(&metrics, &out.join("model.safetensors"));
    Ok(())
}

/// The last lines on stdout: the final evaluation's rates and the model's path.
fn print_final(metrics: &Metrics, model: &Path) {
    println!(
        "circle_crossing ({} episodes): success {:.3}, collision {:.3}, timeout {:.3}\nmodel: {}",
        metrics.episodes,
        metrics.success_rate,
        metrics.collision_rate,
        metrics.timeout_rate,
        model.display()
    );
}

/// IARL (`cluster.learner.algorithm = "ppo"`): PPO through the cluster (workers in rollout
/// mode, the PPO learner) or in one process, then the final model evaluated on
/// circle_crossing like every other.
fn train_iarl(cfg: &Config, args: &TrainArgs) -> Result<()> {
    let out = &args.out;
    let model = out.join("model.safetensors");
    let mut episodes = None;
    if args.single_process {
        let config_json = serde_json::json!({ "env": cfg.env, "iarl": cfg.iarl });
        let summary = socialstar_agent::iarl::train::train(
            &cfg.iarl,
            &cfg.env,
            cfg.cluster.learner.checkpoint_every,
            out,
            config_json,
            crate::config::git_commit(),
            |line| eprintln!("{line}"),
        )
        .map_err(|e| anyhow::anyhow!(e))
        .context("training IARL")?;
        eprintln!(
            "trained {} updates, {} env steps, {} episodes in {:.0} s",
            summary.updates, summary.env_steps, summary.episodes, summary.wall_time_s
        );
    } else {
        let workers = args.workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
        anyhow::ensure!((1..=256).contains(&workers), "--workers must be in 1..=256, got {workers}");
        let started = Instant::now();
        let mut last = None;
        let latest = crate::train_cluster::run(cfg, workers, out, &mut |row: &LogRow| {
            if row.episodes % 50 == 0 && last != Some(row.episodes) {
                last = Some(row.episodes);
                eprintln!(
                    "{:.0} s: {} episodes, {} env steps, {} updates, success {:.2}, return {:.2}",
                    started.elapsed().as_secs_f64(),
                    row.episodes,
                    row.env_steps,
                    row.updates,
                    row.success_rate,
                    row.mean_return
                );
            }
        })?;
        reward_curve(&out.join("train_log.csv"), &out.join("reward_curve.svg"))?;
        let (net, record) = socialstar_agent::iarl::checkpoint::load(&latest, &socialstar_agent::Device::Cpu)?;
        socialstar_agent::iarl::checkpoint::save(&model, &net, &record)?;
        episodes = socialstar_report::train_log::read(&out.join("train_log.csv"))?.last().map(|r| r.episodes);
    }
    let mut policy = socialstar_agent::registry::load_iarl(&model)?;
    let metrics = final_evaluation(&mut policy, "iarl", cfg, args.eval_episodes, &out.join("eval"))?;
    let (net, mut record) = socialstar_agent::iarl::checkpoint::load(&model, &socialstar_agent::Device::Cpu)?;
    record.evaluation = serde_json::json!({ "circle_crossing": metrics });
    record.episodes = episodes.unwrap_or(record.episodes);
    socialstar_agent::iarl::checkpoint::save(&model, &net, &record)?;
    print_final(&metrics, &model);
    Ok(())
}

/// Evaluates a trained policy on circle_crossing's test seeds and writes metrics.json and the
/// trajectories of the first 5 episodes there.
fn final_evaluation(
    policy: &mut dyn socialstar_sim::policy::Policy,
    name: &str,
    cfg: &Config,
    episodes: usize,
    dir: &Path,
) -> Result<Metrics> {
    let scenario = Scenario::load("circle_crossing")?;
    let mut env = Env::new(scenario.clone(), cfg.env)?;
    let records = evaluate(&mut env, policy, episodes, 0, 5)?;
    let metrics = Metrics::summarize("circle_crossing", name, 0, &records);
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::write(dir.join("metrics.json"), serde_json::to_string_pretty(&metrics)? + "\n")?;
    let runs: Vec<(String, &socialstar_sim::eval::Trajectory)> = records
        .iter()
        .filter_map(|r| r.trajectory.as_ref().map(|t| (format!("seed {}: {:?}", r.seed, r.outcome).to_lowercase(), t)))
        .collect();
    socialstar_report::trajectories_svg(
        &dir.join("trajectories.svg"),
        &format!("{name} on circle_crossing"),
        &scenario,
        &runs,
    )?;
    Ok(metrics)
}

/// The paper's Fig. 4 from train_log.csv: mean return and success rate over episodes.
pub fn reward_curve(log: &Path, svg: &Path) -> Result<()> {
    let rows = socialstar_report::train_log::read(log)?;
    let series = |f: fn(&TrainLogRow) -> f64| rows.iter().map(|r| (r.episodes as f64, f(r))).collect::<Vec<_>>();
    socialstar_report::curve_svg(
        svg,
        "Training reward (mean discounted return, last 100 episodes)",
        "episode",
        "return",
        &[("mean return".to_string(), series(|r| r.mean_return))],
    )?;
    socialstar_report::curve_svg(
        &svg.with_file_name("success_curve.svg"),
        "Training success rate (last 100 episodes)",
        "episode",
        "success rate",
        &[("success rate".to_string(), series(|r| r.success_rate))],
    )?;
    Ok(())
}

/// The learner does not see episodes, so a cluster checkpoint's record says 0: take the count
/// (and the orchestrator's env-step count and wall time) from the first log row at or past the
/// checkpoint's update count.
fn fill_from_log(record: &mut checkpoint::CheckpointRecord, log: &Path) -> Result<()> {
    if record.episodes > 0 {
        return Ok(());
    }
    let rows = socialstar_report::train_log::read(log)?;
    if let Some(row) = rows.iter().find(|r| r.updates >= record.updates).or(rows.last()) {
        record.episodes = row.episodes;
        record.env_steps = record.env_steps.max(row.env_steps);
        record.wall_time_s = record.wall_time_s.max(row.wall_s);
    }
    Ok(())
}
