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
//! The simulation is synchronous and CPU-bound, so it runs on a blocking thread; the async side
//! only owns the Zenoh declarations and waits for shutdown.

use anyhow::{Context, Result};
use prometheus::{Histogram, HistogramOpts, IntCounter, IntCounterVec, IntGauge, Opts, Registry};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use socialstar_agent::checkpoint;
use socialstar_agent::dqn::Network;
use socialstar_agent::fastnet::FastNet;
use socialstar_agent::policy::ValuePolicy;
use socialstar_agent::procedural;
use socialstar_agent::replay::NStep;
use socialstar_agent::train::AgentConfig;
use socialstar_proto::{
    self as proto, keys, EpisodeSummary, Transition, TransitionBatch, TransitionItem, Weights, WeightsKind,
};
use socialstar_runtime::{check_range, ShutdownListener};
use socialstar_sim::env::{Env, EnvConfig, JointState, Outcome};
use socialstar_sim::policy::baseline;
use socialstar_sim::scenario::Scenario;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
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
    /// share one setting. Without it the workers outrun the learner (~10 steps per update on 2
    /// cores), and a budget in environment steps buys few updates (BENCHMARKS.md).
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
}

/// The worker's Prometheus metrics (SPEC §7).
#[derive(Clone)]
pub struct WorkerMetrics {
    pub env_steps: IntCounter,
    pub episodes: IntCounterVec,
    pub weights_version: IntGauge,
    pub decision_seconds: Histogram,
    /// Learner's publication to this worker acting with the weights (same-host clocks).
    pub weights_latency_seconds: Histogram,
    pub transitions_published: IntCounter,
    pub rejected: IntCounterVec,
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
            rejected: socialstar_runtime::rejected_messages(registry)?,
        };
        registry.register(Box::new(m.env_steps.clone()))?;
        registry.register(Box::new(m.episodes.clone()))?;
        registry.register(Box::new(m.weights_version.clone()))?;
        registry.register(Box::new(m.decision_seconds.clone()))?;
        registry.register(Box::new(m.weights_latency_seconds.clone()))?;
        registry.register(Box::new(m.transitions_published.clone()))?;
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

/// One environment with its episode in progress.
struct Slot {
    env: Env,
    scenario_rng: ChaCha8Rng,
    fixed: bool,
    episode: u64,
    step: u32,
    discounted: f64,
    total: f64,
    weight: f64,
    /// Whether this episode is a demonstration.
    demonstrating: bool,
    /// Demonstrator mode: (J_t, r_t, Δt) of the episode so far.
    demo: Vec<(JointState, f64, f32)>,
    /// The episode's transitions made n-step (`agent.dqn.n_step`) before they are published.
    n_step: NStep,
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
    let inbox = Arc::new(Inbox::default());
    let rejected = metrics.rejected.clone();
    let sink = inbox.clone();
    // Weights are unpacked on Zenoh's thread, so the (lower-priority) simulation thread only
    // swaps them in before its next decision.
    let scratch = Mutex::new(Network::new(&cfg.agent.network, &candle_core::Device::Cpu, 0)?);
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
            // Newer wins; an older one arriving late is dropped unread.
            let version = w.version;
            let newer = |slot: &Option<Received>| slot.as_ref().is_none_or(|old| version > old.header.version);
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
                    tracing::warn!(error = %e, "dropping weights that do not fit the network");
                    return rejected.with_label_values(&["weights", "invalid"]).inc();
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

type Sink<'a> = &'a mut dyn FnMut(&[u8]) -> Result<()>;

/// The simulation loop of the blocking thread.
fn simulate(
    cfg: &WorkerConfig,
    inbox: &Inbox,
    stop: &AtomicBool,
    metrics: &WorkerMetrics,
    publish_transitions: Sink,
    publish_episode: Sink,
) -> Result<()> {
    let a = &cfg.agent;
    let n = cfg.env.observed_humans;
    let seed = mix(cfg.seed, &cfg.id);
    let device = candle_core::Device::Cpu;
    let layout = a.network.layout;
    let scratch = Network::new(&a.network, &device, seed)?;
    let mut policy =
        ValuePolicy::from_network(layout.policy_name(), &scratch, a.actions.clone(), n, a.dqn.reward_scale)?;
    let demonstrates = |started: u64| cfg.settings.demonstrator || started < cfg.settings.demonstration_episodes;
    let mut demonstrator = baseline("orca", cfg.env.orca, cfg.env.sfm).context("the ORCA demonstrator")?;
    let fixed = cfg.settings.scenario.as_deref().map(Scenario::load).transpose()?;
    let mut slots = Vec::new();
    for k in 0..cfg.settings.envs {
        let mut scenario_rng = ChaCha8Rng::seed_from_u64(seed ^ (k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let scenario = fixed.clone().unwrap_or_else(|| procedural::sample(&a.train.procedural, &mut scenario_rng));
        let mut env = Env::new(scenario, cfg.env)?;
        env.reset(seed.wrapping_add(k as u64))?;
        slots.push(Slot {
            env,
            scenario_rng,
            fixed: fixed.is_some(),
            episode: 0,
            step: 0,
            discounted: 0.0,
            total: 0.0,
            weight: 1.0,
            demonstrating: demonstrates(k as u64),
            demo: Vec::new(),
            n_step: NStep::new(a.dqn.n_step, cfg.env.gamma),
        });
    }
    let (mut version, mut global_steps, mut learner_updates) = (0u64, 0u64, 0u64);
    // (global steps, learner updates) when this worker first heard of a learner update.
    let mut rl_origin: Option<(u64, u64)> = None;
    let mut batch = TransitionBatch { worker: cfg.id.clone(), policy_version: 0, epsilon: 1.0, items: Vec::new() };
    let (mut js, mut js_next, mut buf) = (JointState::default(), JointState::default(), Vec::new());
    let mut finished = 0u64;
    let mut next_episode = cfg.settings.envs as u64;
    while !stop.load(Ordering::Relaxed) {
        for slot in slots.iter_mut() {
            if !slot.demonstrating {
                // Imitation then TD: the first policy episode waits for the learner's regression.
                if cfg.settings.demonstration_episodes > 0 {
                    let need = cfg.settings.demonstration_updates;
                    wait_for_learner(inbox, stop, &mut learner_updates, |u| u >= need);
                }
                // At most `steps_per_update` policy steps per learner update (counted from the
                // first update this worker hears of), so the workers cannot spend the step
                // budget unlearned. Not before: the learner starts only once the replay holds
                // `min_size` transitions, which the workers must first deliver.
                let ratio = cfg.settings.steps_per_update(a.train.updates_per_step);
                if ratio > 0.0 && learner_updates > 0 {
                    let (s0, u0) = *rl_origin.get_or_insert((global_steps, learner_updates));
                    let taken = global_steps.saturating_sub(s0) as f64;
                    let slack = a.train.warmup.max(1) as f64;
                    wait_for_learner(inbox, stop, &mut learner_updates, |u| {
                        taken <= slack + ratio * u.saturating_sub(u0) as f64
                    });
                }
                if stop.load(Ordering::Relaxed) {
                    break;
                }
            }
            if let Some(w) = inbox.weights.lock().ok().and_then(|mut s| s.take()) {
                policy.set_weights(&w.net);
                version = w.header.version;
                global_steps = w.header.env_steps;
                learner_updates = learner_updates.max(w.header.learner_step);
                metrics.weights_version.set(version as i64);
                metrics.weights_latency_seconds.observe(w.header.age_seconds());
            }
            let epsilon = a.train.epsilon.at(global_steps);
            if batch.items.is_empty() {
                batch.policy_version = version;
                batch.epsilon = epsilon as f32;
            }
            policy.epsilon = epsilon;
            policy.safe_exploration = a.train.epsilon.safe;
            let env = &mut slot.env;
            layout.observe(env.observation(), env.world().kinematics, n, &mut js);
            let started = Instant::now();
            let (index, action) = if slot.demonstrating {
                (0, demonstrator.act(env.observation(), env.world()))
            } else {
                policy.select(env.observation(), env.world())
            };
            metrics.decision_seconds.observe(started.elapsed().as_secs_f64());
            let step = env.step(action);
            metrics.env_steps.inc();
            global_steps += 1;
            let dt = env.world().dt as f32;
            slot.discounted += slot.weight * step.reward;
            slot.total += step.reward;
            slot.weight *= env.world().step_discount();
            if slot.demonstrating {
                slot.demo.push((js.clone(), step.reward, dt));
            } else {
                layout.observe(env.observation(), env.world().kinematics, n, &mut js_next);
                let transition = socialstar_agent::replay::transition(&js, index, &step, &js_next, dt as f64);
                let episode = slot.episode;
                slot.n_step.push(slot.step, transition, |step, transition| {
                    batch.items.push(TransitionItem { episode, step, transition })
                });
            }
            slot.step += 1;
            let done = step.terminated || step.truncated;
            if done && slot.demonstrating {
                // Monte-Carlo returns, backwards through the episode.
                let discount = env.world().step_discount();
                let mut g = 0.0;
                let mut items: Vec<TransitionItem> = Vec::with_capacity(slot.demo.len());
                for (t, (state, r, dt)) in slot.demo.drain(..).enumerate().rev() {
                    g = r + discount * g;
                    items.push(TransitionItem {
                        episode: slot.episode,
                        step: t as u32,
                        transition: demonstration(state, g, dt),
                    });
                }
                items.reverse();
                batch.items.extend(items);
            }
            if batch.items.len() >= cfg.settings.publish_batch || (done && !batch.items.is_empty()) {
                proto::encode_into(&batch, &mut buf);
                publish_transitions(&buf)?;
                metrics.transitions_published.inc_by(batch.items.len() as u64);
                batch.items.clear();
            }
            if done {
                let outcome = env.outcome();
                metrics.episodes.with_label_values(&[outcome_label(outcome)]).inc();
                let summary = EpisodeSummary {
                    worker: cfg.id.clone(),
                    episode: slot.episode,
                    outcome,
                    discounted_return: slot.discounted,
                    total_reward: slot.total,
                    steps: slot.step,
                    policy_version: version,
                    scenario: env.scenario().spec.name.clone(),
                    demonstration: slot.demonstrating,
                };
                proto::encode_into(&summary, &mut buf);
                publish_episode(&buf)?;
                finished += 1;
                if cfg.settings.max_episodes > 0 && finished >= cfg.settings.max_episodes {
                    return Ok(());
                }
                slot.episode = next_episode;
                slot.demonstrating = demonstrates(next_episode);
                next_episode += 1;
                if !slot.fixed {
                    *env = Env::new(procedural::sample(&a.train.procedural, &mut slot.scenario_rng), cfg.env)?;
                }
                env.reset(seed.wrapping_mul(31).wrapping_add(slot.episode))?;
                socialstar_sim::policy::Policy::reset(&mut policy, seed.wrapping_add(slot.episode), env.world());
                (slot.step, slot.discounted, slot.total, slot.weight) = (0, 0.0, 0.0, 1.0);
            }
        }
    }
    Ok(())
}

/// Blocks until `ready(learner updates)` or shutdown, reading the learner's update count from
/// the newest weights in the inbox (without taking them). Timed, so that a shutdown is noticed
/// while no weights arrive.
fn wait_for_learner(inbox: &Inbox, stop: &AtomicBool, updates: &mut u64, ready: impl Fn(u64) -> bool) {
    while !ready(*updates) && !stop.load(Ordering::Relaxed) {
        let Ok(guard) = inbox.weights.lock() else { return };
        if let Some(w) = guard.as_ref() {
            *updates = (*updates).max(w.header.learner_step);
            if ready(*updates) {
                return;
            }
        }
        let _ = inbox.arrived.wait_timeout(guard, Duration::from_millis(200));
    }
}

/// The `outcome` label of an episode.
pub fn outcome_label(o: Outcome) -> &'static str {
    match o {
        Outcome::Success => "success",
        Outcome::Collision => "collision",
        Outcome::Timeout => "timeout",
        Outcome::Running => "running",
    }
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
