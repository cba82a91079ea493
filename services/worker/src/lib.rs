//! socialstar-worker: a simulator worker of the training cluster.
//!
//! It runs K environments on the procedural mix (or one scenario), acts with its local copy of
//! the policy (ε-greedy on the learner's schedule), publishes transitions in batches — each
//! tagged with the policy version that acted — and one summary per episode, and applies new
//! weights as they arrive, only after they have decoded and validated completely. In
//! demonstrator mode an ORCA robot acts instead and the transitions carry Monte-Carlo returns
//! (see [`demonstration`]) for imitation pre-training. With `demonstration_episodes` a worker
//! does both in turn, as CrowdNav trains SARL: it demonstrates first, waits until the learner
//! has regressed on the demonstrations for `demonstration_updates` updates, then acts with the
//! policy. States are laid out as the configured network reads them (Social A* or SARL*).
//!
//! With `cluster.learner.algorithm = "ppo"` it runs in rollout mode instead ([`rollouts`]):
//! IARL's sampling policy, fixed-length rollout segments for the PPO learner.
//!
//! The simulation is synchronous and CPU-bound, so it runs on a blocking thread; the async side
//! only owns the Zenoh declarations and waits for shutdown.

mod rollouts;
mod simulate;

use anyhow::{Context, Result};
use prometheus::{Histogram, HistogramOpts, IntCounter, IntCounterVec, IntGauge, Opts, Registry};
use serde::{Deserialize, Serialize};
use simulate::simulate;
use socialstar_agent::checkpoint;
use socialstar_agent::dqn::Network;
use socialstar_agent::fastnet::FastNet;
use socialstar_agent::iarl::train::IarlConfig;
use socialstar_agent::iarl::Algorithm;
use socialstar_agent::train::AgentConfig;
use socialstar_proto::{self as proto, keys, Transition, Weights, WeightsKind};
use socialstar_runtime::{check_range, Heartbeat, ShutdownListener};
use socialstar_sim::env::{EnvConfig, JointState};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use zenoh::{Session, Wait};

/// The worker's own settings (`[cluster.worker]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkerSettings {
    /// K: environments stepped in turn.
    pub envs: usize,
    /// Transitions per published batch (a batch is also sent when an episode ends).
    pub publish_batch: usize,
    /// Act with the ORCA demonstrator and publish Monte-Carlo returns instead of TD transitions.
    pub demonstrator: bool,
    /// Demonstrate this many episodes first, then act with the policy (0 = none; imitation
    /// learning then TD learning, as CrowdNav trains SARL).
    pub demonstration_episodes: u64,
    /// After its demonstrations, wait until the learner has made this many updates (the
    /// imitation phase's regression) before acting with the policy. The demonstrations must hold
    /// at least the replay's minimum size, or the learner never starts.
    pub demonstration_updates: u64,
    /// Let the whole cluster take at most this many policy steps per learner update, counted
    /// from the first learner update this worker hears of, in the learner's global step count
    /// (so 1.0 is one step per update however many workers run; 0 = unthrottled). Default (unset):
    /// 1 / `agent.train.updates_per_step`, the single-process loop's ratio, so the two trainers
    /// share one setting. BENCHMARKS.md measures what running unthrottled costs.
    pub steps_per_update: Option<f64>,
    /// Niceness added to the simulation thread (Linux; 0 = none). On shared cores the
    /// network threads that deliver weights, and in `socialstar train` the learner and the
    /// replay, then run first: the simulation is throttled to the learner anyway. Raising it
    /// needs no privilege; a failure is logged and ignored.
    pub sim_nice: i32,
    /// Stop after this many episodes (0 = run until shut down).
    pub max_episodes: u64,
    /// Train on this scenario (name or file) instead of the procedural mix.
    pub scenario: Option<String>,
}

impl Default for WorkerSettings {
    fn default() -> Self {
        Self {
            envs: 1,
            publish_batch: 32,
            demonstrator: false,
            demonstration_episodes: 0,
            demonstration_updates: 0,
            steps_per_update: None,
            sim_nice: 10,
            max_episodes: 0,
            scenario: None,
        }
    }
}

impl WorkerSettings {
    /// Checks every key; messages name it.
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_range("envs", self.envs, 1..=64)?;
        check_range("publish_batch", self.publish_batch, 1..=4096)?;
        if let Some(k) = self.steps_per_update {
            check_range("steps_per_update", k, 0.0..=1e6)?;
        }
        check_range("sim_nice", self.sim_nice, 0..=19)
    }

    /// The policy steps allowed per learner update: the setting, else the inverse of the agent's
    /// `updates_per_step` (unthrottled when that is 0).
    pub fn steps_per_update(&self, updates_per_step: f64) -> f64 {
        self.steps_per_update.unwrap_or(if updates_per_step > 0.0 { 1.0 / updates_per_step } else { 0.0 })
    }
}

/// Everything a worker runs with.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    pub run: String,
    pub id: String,
    /// Base seed; each worker mixes its id in, so identical workers explore differently.
    pub seed: u64,
    pub env: EnvConfig,
    pub agent: AgentConfig,
    pub settings: WorkerSettings,
    /// `cluster.learner.algorithm`: `ppo` runs the worker in rollout mode ([`rollouts`]).
    pub algorithm: Algorithm,
    /// IARL's network, PPO and training worlds, for rollout mode.
    pub iarl: IarlConfig,
}

/// The worker's Prometheus metrics (docs/prometheus.md).
#[derive(Clone)]
pub struct WorkerMetrics {
    pub env_steps: IntCounter,
    pub episodes: IntCounterVec,
    pub weights_version: IntGauge,
    /// The learner run epoch of the weights acting.
    pub weights_epoch: IntGauge,
    pub decision_seconds: Histogram,
    /// Learner's publication to this worker acting with the weights (same-host clocks).
    pub weights_latency_seconds: Histogram,
    pub transitions_published: IntCounter,
    /// Rollout segments published to the learner (rollout mode).
    pub segments_published: IntCounter,
    pub rejected: IntCounterVec,
    /// Episodes abandoned because the simulator or a policy panicked (the worker goes on).
    pub sim_panics: IntCounter,
    /// Beaten by the simulation thread, also while it waits for the learner (its /healthz).
    pub heartbeat: Heartbeat,
}

impl WorkerMetrics {
    /// Registers the metrics in `registry`.
    pub fn register(registry: &Registry) -> Result<Self> {
        let m = Self {
            env_steps: IntCounter::new("socialstar_worker_env_steps_total", "Environment steps taken")?,
            episodes: IntCounterVec::new(
                Opts::new("socialstar_worker_episodes_total", "Finished episodes by outcome"),
                &["outcome"],
            )?,
            weights_version: IntGauge::new("socialstar_worker_weights_version", "Version of the policy acting")?,
            weights_epoch: IntGauge::new(
                "socialstar_worker_weights_epoch",
                "Learner run epoch of the policy acting (changes when a restarted learner takes over)",
            )?,
            decision_seconds: Histogram::with_opts(
                HistogramOpts::new("socialstar_worker_decision_seconds", "Time to choose one action")
                    .buckets(vec![1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3, 4e-3, 8e-3, 1.6e-2, 5e-2]),
            )?,
            weights_latency_seconds: Histogram::with_opts(
                HistogramOpts::new(
                    "socialstar_worker_weights_latency_seconds",
                    "From the learner publishing policy weights to this worker acting with them",
                )
                .buckets(vec![1e-3, 2e-3, 5e-3, 1e-2, 1.5e-2, 2e-2, 3e-2, 5e-2, 0.1, 0.2, 0.5, 1.0]),
            )?,
            transitions_published: IntCounter::new(
                "socialstar_worker_transitions_published_total",
                "Transitions published to the replay",
            )?,
            segments_published: IntCounter::new(
                "socialstar_worker_segments_published_total",
                "PPO rollout segments published to the learner",
            )?,
            rejected: socialstar_runtime::rejected_messages(registry)?,
            sim_panics: IntCounter::new(
                "socialstar_worker_sim_panics_total",
                "Episodes abandoned because the simulator or a policy panicked",
            )?,
            heartbeat: Heartbeat::register(registry)?,
        };
        registry.register(Box::new(m.env_steps.clone()))?;
        registry.register(Box::new(m.episodes.clone()))?;
        registry.register(Box::new(m.weights_version.clone()))?;
        registry.register(Box::new(m.weights_epoch.clone()))?;
        registry.register(Box::new(m.decision_seconds.clone()))?;
        registry.register(Box::new(m.weights_latency_seconds.clone()))?;
        registry.register(Box::new(m.transitions_published.clone()))?;
        registry.register(Box::new(m.segments_published.clone()))?;
        registry.register(Box::new(m.sim_panics.clone()))?;
        Ok(m)
    }
}

/// Policy weights as they arrived, already unpacked into the network the policy runs.
struct Received {
    net: FastNet,
    /// The message without its safetensors bytes (version, step counts, publication time).
    header: Weights,
}

/// The newest policy weights received, waiting to be applied by the simulation thread.
#[derive(Default)]
struct Inbox {
    weights: Mutex<Option<Received>>,
    /// Signalled on every arrival (a worker waiting for the imitation phase to end sleeps on it).
    arrived: Condvar,
}

/// A demonstration transition: the Monte-Carlo return G_t as the reward of a terminal
/// transition, so the learner's TD target is y = G_t · scale — imitation by regression on the
/// demonstrator's returns, with the same update code.
pub fn demonstration(state: JointState, mc_return: f64, dt: f32) -> Transition {
    Transition {
        next_state: state.clone(),
        state,
        action: 0,
        reward: mc_return as f32,
        terminated: true,
        truncated: false,
        dt,
    }
}

fn mix(seed: u64, id: &str) -> u64 {
    // FNV-1a of the id folded into the seed: stable across runs and platforms.
    let mut h = 0xcbf2_9ce4_8422_2325u64 ^ seed;
    for b in id.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Runs the worker until `shutdown` fires (or `max_episodes` are done).
pub async fn run(
    cfg: WorkerConfig,
    session: Session,
    metrics: WorkerMetrics,
    mut shutdown: ShutdownListener,
) -> Result<()> {
    keys::check_name("run", &cfg.run)?;
    keys::check_name("worker", &cfg.id)?;
    cfg.settings.validate().map_err(|m| anyhow::anyhow!("[cluster.worker]: {m}"))?;
    if cfg.algorithm == Algorithm::Ppo {
        return rollouts::run(cfg, session, metrics, shutdown).await;
    }
    let inbox = Arc::new(Inbox::default());
    let rejected = metrics.rejected.clone();
    let sink = inbox.clone();
    // Weights are unpacked on Zenoh's thread, so the (lower-priority) simulation thread only
    // swaps them in before its next decision.
    let scratch = Mutex::new(Network::new(&cfg.agent.network, &socialstar_agent::Device::Cpu, 0)?);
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
            // Newer (epoch, version) wins: a restarted learner's epoch is higher whatever its
            // version. An older one arriving late is dropped unread.
            let order = w.order();
            let newer = |slot: &Option<Received>| slot.as_ref().is_none_or(|old| order > old.header.order());
            if !sink.weights.lock().is_ok_and(|slot| newer(&slot)) {
                return;
            }
            let unpacked = scratch.lock().map_err(|_| anyhow::anyhow!("poisoned")).and_then(|mut net| {
                checkpoint::load_bytes(&mut net, &w.safetensors)?;
                Ok(FastNet::from_network(&net)?)
            });
            let net = match unpacked {
                Ok(net) => net,
                Err(e) => {
                    let count = rejected.with_label_values(&["weights", "invalid"]);
                    count.inc();
                    // Logged at the 1st, 2nd, 4th, … only: anyone who can publish must not fill the disk.
                    if count.get().is_power_of_two() {
                        tracing::warn!(error = %e, dropped = count.get(), "dropping weights that do not fit the network");
                    }
                    return;
                }
            };
            w.safetensors = Vec::new();
            let received = Received { net, header: w };
            if let Ok(mut slot) = sink.weights.lock() {
                if newer(&slot) {
                    *slot = Some(received);
                }
                sink.arrived.notify_all();
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("declaring the weights subscriber: {e}"))?;
    let transitions = socialstar_runtime::reliable_publisher(&session, keys::transitions(&cfg.run, &cfg.id)).await?;
    let episodes = socialstar_runtime::reliable_publisher(&session, keys::episodes(&cfg.run, &cfg.id)).await?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(&cfg.run, "worker", &cfg.id))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token: {e}"))?;
    tracing::info!(worker = %cfg.id, run = %cfg.run, envs = cfg.settings.envs, demonstrator = cfg.settings.demonstrator, "worker started");
    let stop = Arc::new(AtomicBool::new(false));
    let stop_sim = stop.clone();
    // A thread of its own rather than tokio's blocking pool: its niceness must not outlive it
    // on a pooled thread that later runs someone else's work (the learner's, in one process).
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
                &mut |batch: &[u8]| {
                    transitions.put(batch.to_vec()).wait().map_err(|e| anyhow::anyhow!("publishing transitions: {e}"))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_demonstration_targets_its_monte_carlo_return() {
        let s = JointState { robot: [1.0; 6], humans: vec![[0.5; 5]; 2] };
        let t = demonstration(s.clone(), 1.25, 0.25);
        // Terminal, so the learner's target is exactly reward · scale = G_t · scale.
        assert_eq!(t.discount(0.9, false), 0.0);
        assert_eq!(t.reward, 1.25);
        assert_eq!(t.state, s);
    }

    #[test]
    fn identical_workers_get_distinct_seeds() {
        assert_ne!(mix(0, "worker-0"), mix(0, "worker-1"));
        assert_ne!(mix(0, "w"), mix(1, "w"));
        assert_eq!(mix(7, "w"), mix(7, "w"));
    }
}
