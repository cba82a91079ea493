//! Rollout mode (`cluster.learner.algorithm = "ppo"`): the worker acts with its copy of IARL's
//! policy in `cluster.worker.envs` streams, publishes each stream's next `iarl.ppo.steps` steps
//! as one [`RolloutSegment`] tagged with the policy version that acted, and one
//! [`EpisodeSummary`] per finished episode.
//!
//! Once each of its streams has published a segment of the current version, a worker waits for
//! the next version — at most [`NEXT_VERSION_WAIT`], so that fewer streams in the cluster than a
//! PPO update needs cannot stall it: it then goes on with the version it has. On 2 cores this
//! leaves the learner's update the CPU instead of simulating segments that would be stale. The
//! learner trains on the current version's segments and drops (and counts) older ones.

use crate::{WorkerConfig, WorkerMetrics};
use anyhow::{Context, Result};
use socialstar_agent::checkpoint;
use socialstar_agent::iarl::net::IarlNet;
use socialstar_agent::iarl::rollout::{Source, Stream};
use socialstar_agent::iarl::wire;
use socialstar_proto::{self as proto, keys, EpisodeSummary, Weights, WeightsKind};
use socialstar_runtime::ShutdownListener;
use socialstar_sim::scenario::Scenario;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;
use zenoh::{Session, Wait};

/// The newest policy received, unpacked.
struct Received {
    net: IarlNet,
    header: Weights,
}

#[derive(Default)]
struct Inbox {
    weights: Mutex<Option<Received>>,
    arrived: Condvar,
}

/// Runs the worker in rollout mode until `shutdown` fires.
pub(crate) async fn run(
    cfg: WorkerConfig,
    session: Session,
    metrics: WorkerMetrics,
    mut shutdown: ShutdownListener,
) -> Result<()> {
    cfg.iarl.validate().map_err(|m| anyhow::anyhow!("[iarl]: {m}"))?;
    let inbox = Arc::new(Inbox::default());
    let (rejected, sink, net_cfg) = (metrics.rejected.clone(), inbox.clone(), cfg.iarl.network.clone());
    let _weights = session
        .declare_subscriber(keys::weights_policy(&cfg.run))
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let mut w = match proto::decode::<Weights>(&bytes) {
                Ok(w) => w,
                Err(e) => return rejected.with_label_values(&["weights", e.reason()]).inc(),
            };
            if w.kind != WeightsKind::Policy {
                return rejected.with_label_values(&["weights", "wrong_kind"]).inc();
            }
            let order = w.order();
            let newer = |slot: &Option<Received>| slot.as_ref().is_none_or(|old| order > old.header.order());
            if !sink.weights.lock().is_ok_and(|slot| newer(&slot)) {
                return;
            }
            let unpacked = IarlNet::new(&net_cfg, &socialstar_agent::Device::Cpu)
                .map_err(anyhow::Error::from)
                .and_then(|net| Ok(checkpoint::load_vars_bytes(net.vars(), &w.safetensors).map(|()| net)?));
            let net = match unpacked {
                Ok(net) => net,
                Err(e) => {
                    let count = rejected.with_label_values(&["weights", "invalid"]);
                    count.inc();
                    if count.get().is_power_of_two() {
                        tracing::warn!(error = %e, dropped = count.get(), "dropping weights that do not fit IARL's network");
                    }
                    return;
                }
            };
            w.safetensors = Vec::new();
            if let Ok(mut slot) = sink.weights.lock() {
                if newer(&slot) {
                    *slot = Some(Received { net, header: w });
                }
                sink.arrived.notify_all();
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("declaring the weights subscriber: {e}"))?;
    let rollouts = socialstar_runtime::reliable_publisher(&session, keys::rollouts(&cfg.run, &cfg.id)).await?;
    let episodes = socialstar_runtime::reliable_publisher(&session, keys::episodes(&cfg.run, &cfg.id)).await?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(&cfg.run, "worker", &cfg.id))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token: {e}"))?;
    tracing::info!(worker = %cfg.id, run = %cfg.run, envs = cfg.settings.envs, "worker started in rollout mode (PPO)");
    let stop = Arc::new(AtomicBool::new(false));
    let stop_sim = stop.clone();
    let (done, sim) = tokio::sync::oneshot::channel();
    std::thread::Builder::new()
        .name(format!("sim-{}", cfg.id))
        .spawn(move || {
            socialstar_runtime::lower_thread_priority(cfg.settings.sim_nice);
            let res = simulate(
                &cfg,
                &inbox,
                &stop_sim,
                &metrics,
                &mut |segment: &[u8]| {
                    rollouts.put(segment.to_vec()).wait().map_err(|e| anyhow::anyhow!("publishing a segment: {e}"))
                },
                &mut |summary: &[u8]| {
                    episodes.put(summary.to_vec()).wait().map_err(|e| anyhow::anyhow!("publishing an episode: {e}"))
                },
            );
            let _ = done.send(res);
        })
        .context("starting the simulation thread")?;
    tokio::pin!(sim);
    tokio::select! {
        res = &mut sim => return res.context("the simulation thread panicked")?,
        _ = shutdown.wait() => {}
    }
    stop.store(true, Ordering::Relaxed);
    sim.await.context("the simulation thread panicked")?
}

type Sink<'a> = &'a mut dyn FnMut(&[u8]) -> Result<()>;

/// The longest a worker waits for the next policy version after a round of segments.
pub(crate) const NEXT_VERSION_WAIT: Duration = Duration::from_secs(60);

/// Waits until weights newer than `order` arrive, `stop` is set or [`NEXT_VERSION_WAIT`]
/// passes, beating the heartbeat.
fn wait_for_next(inbox: &Inbox, order: (u64, u64), stop: &AtomicBool, metrics: &WorkerMetrics) -> Result<()> {
    let until = std::time::Instant::now() + NEXT_VERSION_WAIT;
    let mut slot = inbox.weights.lock().map_err(|_| anyhow::anyhow!("poisoned weights lock"))?;
    while !stop.load(Ordering::Relaxed) && std::time::Instant::now() < until {
        if slot.as_ref().is_some_and(|r| r.header.order() > order) {
            break;
        }
        metrics.heartbeat.beat();
        slot = inbox
            .arrived
            .wait_timeout(slot, Duration::from_millis(200))
            .map_err(|_| anyhow::anyhow!("poisoned weights lock"))?
            .0;
    }
    Ok(())
}

/// The rollout loop of the simulation thread.
fn simulate(
    cfg: &WorkerConfig,
    inbox: &Inbox,
    stop: &AtomicBool,
    metrics: &WorkerMetrics,
    publish_segment: Sink,
    publish_episode: Sink,
) -> Result<()> {
    let seed = crate::mix(cfg.seed, &cfg.id);
    // The learner publishes its weights as it starts: act only with a policy it holds.
    let mut policy = loop {
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        metrics.heartbeat.beat();
        let slot = inbox.weights.lock().map_err(|_| anyhow::anyhow!("poisoned weights lock"))?;
        let (mut slot, _) = inbox
            .arrived
            .wait_timeout(slot, Duration::from_millis(200))
            .map_err(|_| anyhow::anyhow!("poisoned weights lock"))?;
        if let Some(r) = slot.take() {
            break r;
        }
    };
    let source = match cfg.settings.scenario.as_deref() {
        Some(s) => Source::Fixed(Box::new(Scenario::load(s)?)),
        None => Source::Procedural(cfg.iarl.procedural.clone()),
    };
    let mut streams = (0..cfg.settings.envs)
        .map(|k| Stream::new(source.clone(), cfg.env, &policy.net, cfg.iarl.ppo.gamma, seed.wrapping_add(k as u64)))
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| anyhow::anyhow!(e))?;
    let (mut buf, mut episode) = (Vec::new(), 0u64);
    while !stop.load(Ordering::Relaxed) {
        for stream in streams.iter_mut() {
            if let Some(newer) = inbox.weights.lock().ok().and_then(|mut s| s.take()) {
                metrics.weights_latency_seconds.observe(newer.header.age_seconds());
                policy = newer;
            }
            metrics.weights_version.set(policy.header.version as i64);
            metrics.weights_epoch.set(policy.header.epoch as i64);
            let started = std::time::Instant::now();
            let segment = stream.segment(&policy.net, cfg.iarl.ppo.steps, policy.header.version)?;
            metrics.decision_seconds.observe(started.elapsed().as_secs_f64() / segment.len().max(1) as f64);
            metrics.env_steps.inc_by(segment.len() as u64);
            metrics.heartbeat.beat();
            proto::encode_into(&wire::to_wire(&segment, &cfg.id, policy.header.epoch), &mut buf);
            publish_segment(&buf)?;
            metrics.segments_published.inc();
            for end in stream.finished.drain(..) {
                metrics.episodes.with_label_values(&[end.outcome.label()]).inc();
                let summary = EpisodeSummary {
                    worker: cfg.id.clone(),
                    episode,
                    outcome: end.outcome,
                    discounted_return: end.discounted,
                    total_reward: end.reward,
                    steps: end.steps as u32,
                    policy_version: policy.header.version,
                    scenario: end.scenario,
                    demonstration: false,
                };
                episode += 1;
                proto::encode_into(&summary, &mut buf);
                publish_episode(&buf)?;
            }
            if stop.load(Ordering::Relaxed) {
                break;
            }
        }
        wait_for_next(inbox, policy.header.order(), stop, metrics)?;
    }
    Ok(())
}
