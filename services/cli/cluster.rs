//! The service subcommands (`router`, `replay`, `learner`, `worker`, `evaluator`): one service
//! per process, for the launcher scripts and docker compose. Each parses its flags, builds the
//! service's typed config from the run configuration, opens its Zenoh session, serves /metrics
//! if asked, and runs until Ctrl-C or SIGTERM.

use crate::config::Config;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use socialstar_runtime::{prometheus::Registry, shutdown_channel, MetricsServer, ServiceArgs, ShutdownListener};
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum Service {
    /// A Zenoh router in-process (so no separate zenohd is needed).
    Router(RouterArgs),
    /// The replay buffer.
    Replay(ServiceOnly),
    /// The DDQN learner.
    Learner(LearnerArgs),
    /// A simulator worker.
    Worker(WorkerArgs),
    /// The evaluator (answers `…/eval` queries).
    Evaluator(ServiceOnly),
}

#[derive(Debug, Args)]
pub struct ServiceOnly {
    #[command(flatten)]
    pub service: ServiceArgs,
}

#[derive(Debug, Args)]
pub struct RouterArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
}

#[derive(Debug, Args)]
pub struct LearnerArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Checkpoint folder (overrides `cluster.learner.checkpoint_dir`); resumed from if it holds one.
    #[arg(long)]
    pub checkpoint_dir: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct WorkerArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Act with the ORCA demonstrator and publish Monte-Carlo returns (imitation pre-training).
    #[arg(long)]
    pub demonstrator: bool,
    /// Environments stepped in turn (overrides `cluster.worker.envs`).
    #[arg(long)]
    pub envs: Option<usize>,
}

/// Serves the registry on `--metrics` until shutdown.
async fn metrics(
    args: &ServiceArgs,
    registry: &Registry,
    shutdown: &ShutdownListener,
) -> Result<Option<MetricsServer>> {
    match args.metrics {
        None => Ok(None),
        Some(addr) => Ok(Some(MetricsServer::start(addr, registry.clone(), shutdown.clone().wait_owned()).await?)),
    }
}

pub fn run(service: Service) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().context("starting tokio")?;
    runtime.block_on(async move {
        let (trigger, shutdown) = shutdown_channel();
        let _signals = trigger.trigger_on_signal();
        let registry = Registry::new();
        match service {
            Service::Router(a) => {
                let mut zargs = a.service.zenoh.clone();
                zargs.mode = Some(socialstar_runtime::Mode::Router);
                if zargs.listen.is_empty() {
                    zargs.listen.push("tcp/0.0.0.0:7447".into());
                }
                let session = socialstar_runtime::open_session(&zargs).await?;
                // The router sees every worker's liveliness token: it exports workers_alive (SPEC §7).
                let workers = socialstar_runtime::prometheus::IntGauge::new(
                    "socialstar_workers_alive",
                    "Workers of this run holding a liveliness token",
                )?;
                let workers = socialstar_runtime::register(&registry, workers)?;
                let key = socialstar_proto::keys::alive_service(&a.service.run, "worker");
                let _workers = socialstar_runtime::count_liveliness(&session, key, workers).await?;
                let _m = metrics(&a.service, &registry, &shutdown).await?;
                tracing::info!(endpoints = ?socialstar_runtime::listening_endpoints(&session).await, "router up");
                shutdown.clone().wait_owned().await;
                session.close().await.map_err(|e| anyhow::anyhow!("closing the router: {e}"))?;
                Ok(())
            }
            Service::Replay(a) => {
                let cfg = Config::load(a.service.config.as_deref())?;
                let session = socialstar_runtime::open_session(&a.service.zenoh).await?;
                let m = socialstar_replay::ReplayMetrics::register(&registry)?;
                let _m = metrics(&a.service, &registry, &shutdown).await?;
                socialstar_replay::run(&a.service.run, cfg.cluster.replay.clone(), session, m, shutdown).await
            }
            Service::Learner(a) => {
                let cfg = Config::load(a.service.config.as_deref())?;
                let session = socialstar_runtime::open_session(&a.service.zenoh).await?;
                let m = socialstar_learner::LearnerMetrics::register(&registry)?;
                let _m = metrics(&a.service, &registry, &shutdown).await?;
                let mut settings = cfg.cluster.learner.clone();
                if let Some(dir) = a.checkpoint_dir {
                    settings.checkpoint_dir = dir;
                }
                let lc = socialstar_learner::LearnerConfig {
                    run: a.service.run.clone(),
                    env: cfg.env,
                    agent: cfg.agent.clone(),
                    settings,
                    git_commit: crate::train::git_commit(),
                };
                socialstar_learner::run(lc, session, m, shutdown).await
            }
            Service::Worker(a) => {
                let cfg = Config::load(a.service.config.as_deref())?;
                let session = socialstar_runtime::open_session(&a.service.zenoh).await?;
                let m = socialstar_worker::WorkerMetrics::register(&registry)?;
                let _m = metrics(&a.service, &registry, &shutdown).await?;
                let mut settings = cfg.cluster.worker.clone();
                settings.demonstrator |= a.demonstrator;
                if let Some(k) = a.envs {
                    anyhow::ensure!((1..=64).contains(&k), "--envs must be in 1..=64, got {k}");
                    settings.envs = k;
                }
                let wc = socialstar_worker::WorkerConfig {
                    run: a.service.run.clone(),
                    id: socialstar_runtime::service_id(&a.service, &session),
                    seed: cfg.agent.train.seed,
                    env: cfg.env,
                    agent: cfg.agent.clone(),
                    settings,
                };
                socialstar_worker::run(wc, session, m, shutdown).await
            }
            Service::Evaluator(a) => {
                let cfg = Config::load(a.service.config.as_deref())?;
                let session = socialstar_runtime::open_session(&a.service.zenoh).await?;
                let m = socialstar_evaluator::EvaluatorMetrics::register(&registry)?;
                let _m = metrics(&a.service, &registry, &shutdown).await?;
                let ec = socialstar_evaluator::EvaluatorConfig {
                    run: a.service.run.clone(),
                    env: cfg.env,
                    agent: cfg.agent.clone(),
                    settings: cfg.cluster.evaluator.clone(),
                };
                socialstar_evaluator::run(ec, session, m, shutdown).await
            }
        }
    })
}
