//! The whole training cluster in one process over Zenoh, for `socialstar train`.

use crate::config::Config;
use anyhow::{Context, Result};
use socialstar_agent::iarl::Algorithm;
use socialstar_agent::train::{EpisodeWindow, LogRow};
use socialstar_proto::{self as proto, keys, EpisodeSummary};
use socialstar_runtime::{prometheus::Registry, shutdown_channel, Mode, ZenohArgs};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const RUN: &str = "train";

/// Episode counts and the training log, fed by the episode summaries.
struct Progress {
    window: EpisodeWindow,
    episodes: u64,
    env_steps: u64,
}

/// The Zenoh flags of a service of the in-process cluster: a client of its loopback router, so
/// that nothing but the router listens, and only on loopback (a peer would listen on every
/// interface).
fn member_zenoh(router: &str) -> ZenohArgs {
    ZenohArgs {
        connect: vec![router.to_owned()],
        mode: Some(Mode::Client),
        no_multicast_scouting: true,
        ..ZenohArgs::default()
    }
}

/// Runs the cluster until `agent.train.episodes` episodes (or the wall-time limit; for PPO,
/// `[iarl]`'s step and time budget); returns the learner's final checkpoint.
pub fn run(cfg: &Config, workers: usize, out: &Path, on_row: &mut dyn FnMut(&LogRow)) -> Result<PathBuf> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().context("starting tokio")?;
    runtime.block_on(cluster(cfg, workers, out, on_row))
}

async fn cluster(cfg: &Config, workers: usize, out: &Path, on_row: &mut dyn FnMut(&LogRow)) -> Result<PathBuf> {
    let started = Instant::now();
    let (trigger, shutdown) = shutdown_channel();
    let _signals = trigger.trigger_on_signal();
    let router_args = crate::router::router_zenoh(&ZenohArgs {
        listen: vec!["tcp/127.0.0.1:0".into()],
        no_multicast_scouting: true,
        ..ZenohArgs::default()
    });
    let router = socialstar_runtime::open_session(&router_args).await?;
    let endpoint = socialstar_runtime::listening_endpoints(&router)
        .await
        .into_iter()
        .next()
        .context("the in-process router listens nowhere")?;
    let peer = member_zenoh(&endpoint);
    tracing::info!(%endpoint, workers, "in-process cluster");
    // The orchestrator: episode summaries drive the progress bar, the log and the stop. It
    // subscribes before any worker starts, so that no early episode goes uncounted.
    let progress = Arc::new(Mutex::new(Progress { window: EpisodeWindow::new(100), episodes: 0, env_steps: 0 }));
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<()>();
    let sink = progress.clone();
    let watcher = socialstar_runtime::open_session(&peer).await?;
    let _episodes = watcher
        .declare_subscriber(keys::episodes_all(RUN))
        .callback(move |sample| {
            if let Ok(s) = proto::decode::<EpisodeSummary>(&sample.payload().to_bytes()) {
                if let Ok(mut p) = sink.lock() {
                    p.window.push(s.outcome, s.discounted_return);
                    p.episodes += 1;
                    p.env_steps += s.steps as u64;
                }
                let _ = tx.send(());
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribing to episodes: {e}"))?;
    let checkpoint_dir = out.join("checkpoints");

    let mut tasks = tokio::task::JoinSet::new();
    // The router stops last, once every service has said goodbye through it.
    let (stop_router, router_shutdown) = shutdown_channel();
    let metrics = crate::router::RouterMetrics::register(&Registry::new())?;
    let router = tokio::spawn(crate::router::run(cfg.router(RUN), router, metrics, router_shutdown));

    // PPO (IARL) learns from rollout segments the workers send the learner directly: no replay.
    let ppo = cfg.cluster.learner.algorithm == Algorithm::Ppo;
    if !ppo {
        let session = socialstar_runtime::open_session(&peer).await?;
        let metrics = socialstar_replay::ReplayMetrics::register(&Registry::new())?;
        tasks.spawn(socialstar_replay::run(cfg.replay(RUN, "replay".into()), session, metrics, shutdown.clone()));
    }

    let learner_metrics = socialstar_learner::LearnerMetrics::register(&Registry::new())?;
    let mut lc = cfg.learner(RUN, "learner".into());
    lc.settings.checkpoint_dir = checkpoint_dir.clone();
    let session = socialstar_runtime::open_session(&peer).await?;
    tasks.spawn(socialstar_learner::run(lc, session, learner_metrics.clone(), shutdown.clone()));

    for k in 0..workers {
        let session = socialstar_runtime::open_session(&peer).await?;
        let metrics = socialstar_worker::WorkerMetrics::register(&Registry::new())?;
        tasks.spawn(socialstar_worker::run(cfg.worker(RUN, format!("worker-{k}")), session, metrics, shutdown.clone()));
    }

    // Training evaluates every 120 s into the run folder unless the configuration says otherwise.
    let mut ec = cfg.evaluator(RUN, "evaluator".into());
    ec.checkpoint_dir = checkpoint_dir.clone();
    ec.settings.log_path.get_or_insert_with(|| out.join("eval_log.csv"));
    if ec.settings.periodic_every_s == 0.0 {
        ec.settings.periodic_every_s = 120.0;
    }
    let session = socialstar_runtime::open_session(&peer).await?;
    let metrics = socialstar_evaluator::EvaluatorMetrics::register(&Registry::new())?;
    tasks.spawn(socialstar_evaluator::run(ec, session, metrics, shutdown.clone()));

    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let log_path = out.join("train_log.csv");
    let mut log = csv::Writer::from_path(&log_path).with_context(|| format!("cannot write {}", log_path.display()))?;
    let t = &cfg.agent.train;
    // The budget: PPO's is `[iarl]`'s steps and time; the value learners' `[agent.train]`'s.
    let (max_episodes, max_wall_time_s, max_env_steps) = if ppo {
        (u64::MAX, cfg.iarl.max_wall_time_s, cfg.iarl.max_env_steps)
    } else {
        (t.episodes, t.max_wall_time_s, t.max_env_steps)
    };
    let mut logged = 0;
    loop {
        let tick = tokio::time::timeout(Duration::from_millis(500), rx.recv());
        tokio::select! {
            _ = tick => {}
            Some(res) = tasks.join_next() => {
                // A service ended before we asked it to: that is an error worth stopping for.
                trigger.trigger();
                res.context("a service panicked")??;
                anyhow::bail!("a service stopped unexpectedly");
            }
        }
        let row = {
            let Ok(p) = progress.lock() else { break };
            LogRow {
                wall_s: started.elapsed().as_secs_f64(),
                env_steps: p.env_steps,
                episodes: p.episodes,
                updates: learner_metrics.updates.get(),
                epsilon: if ppo { 0.0 } else { t.epsilon.at(p.env_steps) },
                loss: learner_metrics.loss.get(),
                success_rate: p.window.rate(socialstar_sim::env::Outcome::Success),
                collision_rate: p.window.rate(socialstar_sim::env::Outcome::Collision),
                timeout_rate: p.window.rate(socialstar_sim::env::Outcome::Timeout),
                mean_return: p.window.mean_return(),
                weights_version: learner_metrics.weights_version.get().max(0) as u64,
            }
        };
        on_row(&row);
        if row.episodes >= logged + t.log_every {
            logged = row.episodes;
            log.serialize(row)?;
            log.flush()?;
        }
        let timed_out = max_wall_time_s > 0.0 && row.wall_s > max_wall_time_s;
        let budget_spent = max_env_steps > 0 && row.env_steps >= max_env_steps;
        if row.episodes >= max_episodes || timed_out || budget_spent {
            log.serialize(row)?;
            log.flush()?;
            break;
        }
    }
    trigger.trigger();
    while let Some(res) = tokio::time::timeout(Duration::from_secs(60), tasks.join_next())
        .await
        .context("services did not stop within 60 s")?
    {
        res.context("a service panicked")??;
    }
    let _ = watcher.close().await;
    stop_router.trigger();
    router.await.context("the router panicked")??;
    Ok(socialstar_agent::checkpoint::latest(&checkpoint_dir))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_in_process_services_listen_nowhere() {
        let zenoh = member_zenoh("tcp/127.0.0.1:7447");
        assert_eq!(zenoh.mode, Some(Mode::Client), "a peer listens on every interface");
        assert!(zenoh.listen.is_empty() && zenoh.no_multicast_scouting);
        let config = socialstar_runtime::zenoh_config(&zenoh).unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"client\"");
    }
}
