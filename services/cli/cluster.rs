//! The service subcommands (`router`, `replay`, `learner`, `worker`, `evaluator`): one service
//! per process, for the launcher scripts and docker compose. Each is the same thin main: load
//! the run configuration, build the service's config with [`Config`]'s method for it (the
//! one `socialstar train` uses), open its Zenoh session, serve /metrics if asked, report what
//! it bound (`--ready-file`), and call the service's `run(config, session, metrics, shutdown)`
//! until Ctrl-C or SIGTERM.

use crate::config::Config;
use crate::router;
use crate::service_args::{service_id, ServiceArgs};
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use socialstar_runtime::{
    prometheus::Registry, shutdown_channel, Heartbeat, MetricsServer, ShutdownListener, ZenohArgs,
};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use zenoh::Session;

#[derive(Debug, Subcommand)]
pub enum Service {
    /// A Zenoh router in-process (so no separate zenohd is needed).
    Router(ServiceOnly),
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

/// What a service bound, as `--ready-file` reports it (docs/cli.md).
#[derive(Debug, serde::Serialize)]
struct Ready<'a> {
    service: &'a str,
    run: &'a str,
    /// The Zenoh endpoints it listens on (the router's, or `--listen`'s with their real ports).
    zenoh: Vec<String>,
    /// Where it serves /metrics, if it does.
    metrics: Option<SocketAddr>,
}

/// A service's process around its `run`: the session, /metrics and the ready file.
struct Process<'a> {
    name: &'a str,
    args: &'a ServiceArgs,
    registry: Registry,
    shutdown: ShutdownListener,
}

impl Process<'_> {
    /// Opens the session, serves /metrics and writes the ready file; the server lasts as long
    /// as the returned guard.
    /// `/healthz` fails once `heartbeat`, which the service's main loop beats, is stale.
    async fn start(&self, zenoh: &ZenohArgs, heartbeat: &Heartbeat) -> Result<(Session, Option<MetricsServer>)> {
        let session = socialstar_runtime::open_session(zenoh).await?;
        let server = match self.args.metrics {
            None => None,
            Some(addr) => {
                let (registry, health, stop) =
                    (self.registry.clone(), Some(heartbeat.clone()), self.shutdown.clone().wait_owned());
                Some(MetricsServer::start(addr, registry, health, stop).await?)
            }
        };
        if let Some(path) = &self.args.ready_file {
            let ready = Ready {
                service: self.name,
                run: &self.args.run,
                zenoh: socialstar_runtime::listening_endpoints(&session).await,
                metrics: server.as_ref().map(MetricsServer::local_addr),
            };
            write_ready(path, &ready)?;
        }
        Ok((session, server))
    }
}

/// Writes the ready file whole or not at all (a temporary file renamed over it), so that a
/// reader polling for it never sees half of it.
fn write_ready(path: &Path, ready: &Ready<'_>) -> Result<()> {
    let text = serde_json::to_string(ready)? + "\n";
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).with_context(|| format!("--ready-file: cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("--ready-file: cannot write {}", path.display()))
}

pub fn run(service: Service) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().context("starting tokio")?;
    runtime.block_on(async move {
        let (trigger, shutdown) = shutdown_channel();
        let _signals = trigger.trigger_on_signal();
        let registry = Registry::new();
        let process = |name, args| Process { name, args, registry: registry.clone(), shutdown: shutdown.clone() };
        match &service {
            Service::Router(a) => {
                let cfg = Config::load(a.service.config.as_deref())?;
                let metrics = router::RouterMetrics::register(&registry)?;
                let (session, _m) = process("router", &a.service)
                    .start(&router::router_zenoh(&a.service.zenoh), &metrics.heartbeat)
                    .await?;
                router::run(cfg.router(&a.service.run), session, metrics, shutdown).await
            }
            Service::Replay(a) => {
                let cfg = Config::load(a.service.config.as_deref())?;
                let metrics = socialstar_replay::ReplayMetrics::register(&registry)?;
                let (session, _m) = process("replay", &a.service).start(&a.service.zenoh, &metrics.heartbeat).await?;
                let rc = cfg.replay(&a.service.run, service_id(&a.service, &session));
                socialstar_replay::run(rc, session, metrics, shutdown).await
            }
            Service::Learner(a) => {
                let cfg = Config::load(a.service.config.as_deref())?;
                let metrics = socialstar_learner::LearnerMetrics::register(&registry)?;
                let (session, _m) = process("learner", &a.service).start(&a.service.zenoh, &metrics.heartbeat).await?;
                let mut lc = cfg.learner(&a.service.run, service_id(&a.service, &session));
                if let Some(dir) = &a.checkpoint_dir {
                    lc.settings.checkpoint_dir = dir.clone();
                }
                socialstar_learner::run(lc, session, metrics, shutdown).await
            }
            Service::Worker(a) => {
                let cfg = Config::load(a.service.config.as_deref())?;
                let metrics = socialstar_worker::WorkerMetrics::register(&registry)?;
                let (session, _m) = process("worker", &a.service).start(&a.service.zenoh, &metrics.heartbeat).await?;
                let mut wc = cfg.worker(&a.service.run, service_id(&a.service, &session));
                wc.settings.demonstrator |= a.demonstrator;
                if let Some(k) = a.envs {
                    wc.settings.envs = k;
                    wc.settings.validate().map_err(|m| anyhow::anyhow!("--envs: {m}"))?;
                }
                socialstar_worker::run(wc, session, metrics, shutdown).await
            }
            Service::Evaluator(a) => {
                let cfg = Config::load(a.service.config.as_deref())?;
                let metrics = socialstar_evaluator::EvaluatorMetrics::register(&registry)?;
                let (session, _m) =
                    process("evaluator", &a.service).start(&a.service.zenoh, &metrics.heartbeat).await?;
                let ec = cfg.evaluator(&a.service.run, service_id(&a.service, &session));
                socialstar_evaluator::run(ec, session, metrics, shutdown).await
            }
        }
    })
}
