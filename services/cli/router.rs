//! The router service: the cluster's Zenoh router, in-process, so no separate zenohd is
//! needed. It routes; its own work is to count the run's workers by their liveliness tokens
//! (`socialstar_workers_alive`). Same shape as every service: `run(config, session, metrics,
//! shutdown)`, with `session` opened in router mode by the caller ([`router_zenoh`]).

use anyhow::Result;
use socialstar_runtime::prometheus::{IntGauge, Registry};
use socialstar_runtime::{Heartbeat, Mode, ShutdownListener, ZenohArgs};
use zenoh::Session;

/// Where a router listens when told nowhere: Zenoh's default port on every interface.
pub const DEFAULT_LISTEN: &str = "tcp/0.0.0.0:7447";

/// Everything the router runs with.
#[derive(Debug, Clone)]
pub struct RouterConfig {
    /// The run whose workers it counts.
    pub run: String,
}

/// The router's metrics (docs/prometheus.md).
#[derive(Clone)]
pub struct RouterMetrics {
    pub workers_alive: IntGauge,
    pub heartbeat: Heartbeat,
}

impl RouterMetrics {
    pub fn register(registry: &Registry) -> Result<Self> {
        let gauge = IntGauge::new("socialstar_workers_alive", "Workers of this run holding a liveliness token")?;
        let heartbeat = Heartbeat::register(registry)?;
        Ok(Self { workers_alive: socialstar_runtime::register(registry, gauge)?, heartbeat })
    }
}

/// The Zenoh flags of a router: `args` in router mode, listening on [`DEFAULT_LISTEN`] unless
/// told where.
pub fn router_zenoh(args: &ZenohArgs) -> ZenohArgs {
    let mut zargs = args.clone();
    zargs.mode = Some(Mode::Router);
    if zargs.listen.is_empty() {
        zargs.listen.push(DEFAULT_LISTEN.into());
    }
    zargs
}

/// Routes until `shutdown` fires, then closes the session.
pub async fn run(
    cfg: RouterConfig,
    session: Session,
    metrics: RouterMetrics,
    shutdown: ShutdownListener,
) -> Result<()> {
    socialstar_proto::keys::check_name("run", &cfg.run)?;
    let key = socialstar_proto::keys::alive_service(&cfg.run, "worker");
    let _workers = socialstar_runtime::count_liveliness(&session, key, metrics.workers_alive).await?;
    let endpoints = socialstar_runtime::listening_endpoints(&session).await;
    tracing::info!(run = %cfg.run, ?endpoints, "router up");
    // Alive while its session is open and its runtime answers timers.
    let mut tick = tokio::time::interval(std::time::Duration::from_secs(1));
    let stopped = shutdown.wait_owned();
    tokio::pin!(stopped);
    loop {
        tokio::select! {
            () = &mut stopped => break,
            _ = tick.tick() => {
                if !session.is_closed() {
                    metrics.heartbeat.beat();
                }
            }
        }
    }
    session.close().await.map_err(|e| anyhow::anyhow!("closing the router: {e}"))
}
