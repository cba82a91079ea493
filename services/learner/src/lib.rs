//! socialstar-learner: the central learner of the training cluster.
//!
//! Up to `prefetch` batches wait queued — fetched from the replay's `…/replay/sample` queryable
//! (several queries in flight) or streamed by the replay against a cumulative demand — while
//! the update thread trains the FastNet DDQN learner of the agent library on
//! them (TD(0) on V with a target network). Every K updates it publishes the policy weights on
//! `…/weights/policy`, at every target reset (C updates) the target weights on
//! `…/weights/target` — both with reliable, blocking delivery, since a dropped weights message
//! would silently stall the workers — and every M updates (and at shutdown) a checkpoint. A
//! checkpoint holds the Polyak average of the online network when `agent.dqn.polyak` > 0; the
//! learner then publishes that average with it on `…/weights/average`, for the evaluator. With
//! each checkpoint it writes its whole state (state.rs), and on start it resumes from it: the
//! same online, target and average weights, Adam's moments and versions, in a new run epoch
//! (`Weights::epoch`) that tells receivers to take its weights whatever their version.

mod ppo;
mod state;

use anyhow::{Context, Result};
use prometheus::{Counter, Gauge, Histogram, HistogramOpts, IntCounter, IntCounterVec, IntGauge, Registry};
use serde::{Deserialize, Serialize};
use socialstar_agent::checkpoint::{self, CheckpointRecord};
use socialstar_agent::dqn::Network;
use socialstar_agent::fastnet::{FastNet, FastNetError, FastTrainer, TrainerConfig};
use socialstar_agent::replay::TransitionBatch;
use socialstar_agent::train::AgentConfig;
use socialstar_proto::{
    self as proto, keys, PriorityUpdate, SampleReply, SampleRequest, StreamDemand, Weights, WeightsKind,
};
use socialstar_runtime::{check_range, Heartbeat, ShutdownListener};
use socialstar_sim::env::EnvConfig;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::{Session, Wait};

/// `[cluster.learner]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerSettings {
    /// What it trains: `ddqn` (the default) or `ppo` (IARL, with the `[iarl]` table); the
    /// workers follow, acting and publishing in the matching mode.
    pub algorithm: socialstar_agent::iarl::Algorithm,
    /// K: updates between policy-weight broadcasts.
    pub publish_every: u64,
    /// M: updates between checkpoints (0 = only at shutdown).
    pub checkpoint_every: u64,
    /// Also keep a copy of the checkpoint every this many updates in `checkpoint_dir/kept/`
    /// (`updates-N.safetensors` + `.json`; 0 = none), for validation-based selection
    /// (`socialstar train` validates them as they appear and picks the best; the values of
    /// successive checkpoints swing by ±0.1 in validation success, so the last is rarely the best).
    pub keep_every: u64,
    /// At most this many kept checkpoints stay in `kept/`, the oldest deleted first (0 = all):
    /// a bounded `socialstar train` run needs all of them, a long-running deployment a limit.
    pub keep_limit: usize,
    /// Where checkpoints go (`latest.safetensors` + `.json`); resumed from on start.
    pub checkpoint_dir: PathBuf,
    /// Batches kept queued ahead of the update thread.
    pub prefetch: usize,
    /// How batches arrive: `query` (the replay's queryable, `queries_in_flight` at once) or
    /// `stream` (the replay pushes as many as the learner's cumulative demand asks for).
    pub sampling: Sampling,
    /// Sample queries kept in flight at once (each refills the queue as its reply arrives).
    pub queries_in_flight: usize,
    /// Drop sampled transitions acted by a policy more than this many versions old (0 = keep).
    pub max_policy_lag: u64,
    /// Stop after this many updates (0 = run until shut down).
    pub max_updates: u64,
    /// Wait between sample queries the replay answered empty (ms).
    pub poll_ms: u64,
}

impl LearnerSettings {
    /// Checks every key; messages name it.
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_range("publish_every", self.publish_every, 1..=u64::MAX)?;
        check_range("prefetch", self.prefetch, 1..=1024)?;
        check_range("queries_in_flight", self.queries_in_flight, 1..=64)?;
        check_range("poll_ms", self.poll_ms, 1..=60_000)
    }
}

impl Default for LearnerSettings {
    fn default() -> Self {
        Self {
            algorithm: socialstar_agent::iarl::Algorithm::Ddqn,
            publish_every: 10,
            checkpoint_every: 5000,
            keep_every: 10_000,
            keep_limit: 0,
            checkpoint_dir: PathBuf::from("runs/cluster/checkpoints"),
            prefetch: 8,
            sampling: Sampling::Query,
            queries_in_flight: 4,
            max_policy_lag: 0,
            max_updates: 0,
            poll_ms: 10,
        }
    }
}

/// `[cluster.learner] sampling`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampling {
    Query,
    Stream,
}

/// Everything the learner runs with.
#[derive(Debug, Clone)]
pub struct LearnerConfig {
    pub run: String,
    /// This learner's name: its liveliness token, and the key a replay streams its batches to.
    pub id: String,
    pub env: EnvConfig,
    pub agent: AgentConfig,
    pub settings: LearnerSettings,
    /// IARL's network and PPO, for `algorithm = "ppo"`.
    pub iarl: socialstar_agent::iarl::train::IarlConfig,
    pub git_commit: Option<String>,
}

/// The learner's metrics (docs/prometheus.md).
#[derive(Clone)]
pub struct LearnerMetrics {
    pub updates: IntCounter,
    pub loss: Gauge,
    pub update_seconds: Histogram,
    pub weights_version: IntGauge,
    /// The run epoch of this learner's weights (`Weights::epoch`).
    pub epoch: IntGauge,
    pub policy_lag: Histogram,
    pub batch_wait_seconds: Counter,
    /// Batches whose loss or gradient was not finite: skipped, the weights untouched.
    pub skipped_batches: IntCounter,
    /// PPO: rollout segments trained on, and those dropped for another policy version.
    pub segments: IntCounter,
    pub stale_segments: IntCounter,
    /// PPO: time of one update (all its epochs), seconds rather than milliseconds.
    pub ppo_update_seconds: Histogram,
    /// PPO's losses and diagnostics of the latest update.
    pub ppo_policy_loss: Gauge,
    pub ppo_value_loss: Gauge,
    pub ppo_entropy: Gauge,
    pub ppo_approx_kl: Gauge,
    pub ppo_clip_fraction: Gauge,
    pub rejected: IntCounterVec,
    /// Beaten by the update thread, also while it waits for batches (its /healthz).
    pub heartbeat: Heartbeat,
}

impl LearnerMetrics {
    pub fn register(registry: &Registry) -> Result<Self> {
        let m = Self {
            updates: IntCounter::new("socialstar_learner_updates_total", "Gradient updates done")?,
            loss: Gauge::new("socialstar_learner_loss", "Loss of the latest update")?,
            update_seconds: Histogram::with_opts(
                HistogramOpts::new("socialstar_learner_update_seconds", "Time of one update")
                    .buckets(vec![1e-3, 2e-3, 4e-3, 6e-3, 8e-3, 1.2e-2, 2e-2, 5e-2, 0.1]),
            )?,
            weights_version: IntGauge::new(
                "socialstar_learner_weights_version",
                "Version of the policy weights published",
            )?,
            epoch: IntGauge::new(
                "socialstar_learner_epoch",
                "Run epoch of the weights published (rises at each start)",
            )?,
            policy_lag: Histogram::with_opts(
                HistogramOpts::new(
                    "socialstar_learner_policy_lag_versions",
                    "Versions between the acting policy and the learner's",
                )
                .buckets(vec![0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0, 512.0, 1024.0, 4096.0]),
            )?,
            batch_wait_seconds: Counter::new(
                "socialstar_learner_batch_wait_seconds_total",
                "Time the update thread waited for a batch",
            )?,
            skipped_batches: IntCounter::new(
                "socialstar_learner_skipped_batches_total",
                "Batches skipped because their loss or gradient was not finite",
            )?,
            segments: IntCounter::new(
                "socialstar_learner_segments_total",
                "PPO rollout segments of the current policy version taken for an update",
            )?,
            stale_segments: IntCounter::new(
                "socialstar_learner_stale_segments_total",
                "PPO rollout segments dropped because another policy version acted",
            )?,
            ppo_update_seconds: Histogram::with_opts(
                HistogramOpts::new("socialstar_learner_ppo_update_seconds", "Time of one PPO update, all its epochs")
                    .buckets(vec![0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 40.0, 80.0]),
            )?,
            ppo_policy_loss: Gauge::new("socialstar_learner_ppo_policy_loss", "PPO's clipped surrogate loss")?,
            ppo_value_loss: Gauge::new("socialstar_learner_ppo_value_loss", "PPO's clipped value loss")?,
            ppo_entropy: Gauge::new("socialstar_learner_ppo_entropy", "Entropy of PPO's Gaussian policy")?,
            ppo_approx_kl: Gauge::new(
                "socialstar_learner_ppo_approx_kl",
                "Mean log-probability drop of the update's actions (an estimate of the KL divergence)",
            )?,
            ppo_clip_fraction: Gauge::new(
                "socialstar_learner_ppo_clip_fraction",
                "Share of the update's samples whose probability ratio was clipped",
            )?,
            rejected: socialstar_runtime::rejected_messages(registry)?,
            heartbeat: Heartbeat::register(registry)?,
        };
        for c in [&m.segments, &m.stale_segments] {
            registry.register(Box::new(c.clone()))?;
        }
        registry.register(Box::new(m.ppo_update_seconds.clone()))?;
        for g in [&m.ppo_policy_loss, &m.ppo_value_loss, &m.ppo_entropy, &m.ppo_approx_kl, &m.ppo_clip_fraction] {
            registry.register(Box::new(g.clone()))?;
        }
        registry.register(Box::new(m.updates.clone()))?;
        registry.register(Box::new(m.loss.clone()))?;
        registry.register(Box::new(m.update_seconds.clone()))?;
        registry.register(Box::new(m.weights_version.clone()))?;
        registry.register(Box::new(m.epoch.clone()))?;
        registry.register(Box::new(m.policy_lag.clone()))?;
        registry.register(Box::new(m.batch_wait_seconds.clone()))?;
        registry.register(Box::new(m.skipped_batches.clone()))?;
        Ok(m)
    }
}

/// Runs the learner until `shutdown` fires or `max_updates` are done.
pub async fn run(
    cfg: LearnerConfig,
    session: Session,
    metrics: LearnerMetrics,
    mut shutdown: ShutdownListener,
) -> Result<()> {
    keys::check_name("run", &cfg.run)?;
    keys::check_name("id", &cfg.id)?;
    cfg.settings.validate().map_err(|m| anyhow::anyhow!("[cluster.learner]: {m}"))?;
    if cfg.settings.algorithm == socialstar_agent::iarl::Algorithm::Ppo {
        return ppo::run(cfg, session, metrics, shutdown).await;
    }
    cfg.agent.validate().map_err(|m| anyhow::anyhow!("[agent]: {m}"))?;
    let policy_pub = socialstar_runtime::reliable_publisher(&session, keys::weights_policy(&cfg.run)).await?;
    let target_pub = socialstar_runtime::reliable_publisher(&session, keys::weights_target(&cfg.run)).await?;
    let average_pub = socialstar_runtime::reliable_publisher(&session, keys::weights_average(&cfg.run)).await?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(&cfg.run, "learner", &cfg.id))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token: {e}"))?;
    let (tx, rx) = tokio::sync::mpsc::channel::<SampleReply>(cfg.settings.prefetch);
    let stop = Arc::new(AtomicBool::new(false));
    let current_version = Arc::new(AtomicU64::new(0));

    let n = cfg.agent.dqn.batch_size as u32;
    let mut prefetchers = Vec::new();
    // Stream serving: the subscriber queues what the replay pushes; `wanted` (batches asked
    // for since start) rises by one per batch taken, so `prefetch` stay in flight.
    let learner_id = cfg.id.clone();
    let wanted = Arc::new(AtomicU64::new(cfg.settings.prefetch as u64));
    let demand_pub = socialstar_runtime::reliable_publisher(&session, keys::replay_demand(&cfg.run)).await?;
    let priorities_pub = socialstar_runtime::reliable_publisher(&session, keys::replay_priorities(&cfg.run)).await?;
    let _stream = match cfg.settings.sampling {
        Sampling::Query => {
            // Several queries in flight, so one round trip's latency never idles the updates.
            for _ in 0..cfg.settings.queries_in_flight {
                prefetchers.push(tokio::spawn(prefetch(
                    session.clone(),
                    cfg.run.clone(),
                    SampleRequest { n },
                    tx.clone(),
                    stop.clone(),
                    metrics.rejected.clone(),
                    Duration::from_millis(cfg.settings.poll_ms),
                )));
            }
            None
        }
        Sampling::Stream => {
            let (queue, rejected) = (tx.clone(), metrics.rejected.clone());
            let sub = session
                .declare_subscriber(keys::replay_stream(&cfg.run, &learner_id))
                .callback(move |sample| match proto::decode::<SampleReply>(&sample.payload().to_bytes()) {
                    Ok(r) if !r.transitions.is_empty() => {
                        if queue.try_send(r).is_err() {
                            rejected.with_label_values(&["replay", "overflow"]).inc();
                        }
                    }
                    Ok(_) => {}
                    Err(e) => rejected.with_label_values(&["replay", e.reason()]).inc(),
                })
                .await
                .map_err(|e| anyhow::anyhow!("declaring the stream subscriber: {e}"))?;
            // The demand is cumulative, so repeating it is harmless: a lost one (or a replay
            // that restarted) is caught up within a second.
            let (stop2, wanted2, id) = (stop.clone(), wanted.clone(), learner_id.clone());
            let (session2, key) = (session.clone(), keys::replay_demand(&cfg.run));
            prefetchers.push(tokio::spawn(async move {
                while !stop2.load(Ordering::Relaxed) {
                    let d = StreamDemand { learner: id.clone(), n, wanted_total: wanted2.load(Ordering::Relaxed) };
                    let _ = session2.put(&key, proto::encode(&d)).await;
                    tokio::time::sleep(Duration::from_secs(1)).await;
                }
            }));
            Some(sub)
        }
    };
    drop(tx);
    let streaming = cfg.settings.sampling == Sampling::Stream;
    let mut feedback = move |f: Feedback| -> Result<()> {
        match f {
            Feedback::Taken if streaming => {
                let total = wanted.fetch_add(1, Ordering::Relaxed) + 1;
                let d = StreamDemand { learner: learner_id.clone(), n, wanted_total: total };
                demand_pub.put(proto::encode(&d)).wait().map_err(|e| anyhow::anyhow!("publishing demand: {e}"))
            }
            Feedback::Taken => Ok(()),
            Feedback::Priorities(update) => priorities_pub
                .put(proto::encode(&update))
                .wait()
                .map_err(|e| anyhow::anyhow!("publishing priorities: {e}")),
        }
    };

    let stop3 = stop.clone();
    let version = current_version.clone();
    let updater = tokio::task::spawn_blocking(move || {
        train_loop(&cfg, rx, &stop3, &version, &metrics, &mut feedback, &mut |kind, bytes| {
            let publisher = match kind {
                WeightsKind::Policy => &policy_pub,
                WeightsKind::Target => &target_pub,
                WeightsKind::Average => &average_pub,
            };
            publisher.put(bytes.to_vec()).wait().map_err(|e| anyhow::anyhow!("publishing weights: {e}"))
        })
    });
    tokio::pin!(updater);
    let result = tokio::select! {
        r = &mut updater => r,
        _ = shutdown.wait() => {
            stop.store(true, Ordering::Relaxed);
            updater.await
        }
    };
    stop.store(true, Ordering::Relaxed);
    for p in prefetchers {
        p.abort();
    }
    result.context("the update thread panicked")?
}

/// One prefetch loop: asks the replay for a batch, queues it, repeats until `stop`.
async fn prefetch(
    session: Session,
    run: String,
    request: SampleRequest,
    tx: tokio::sync::mpsc::Sender<SampleReply>,
    stop: Arc<AtomicBool>,
    rejected: IntCounterVec,
    poll: Duration,
) {
    let request = proto::encode(&request);
    while !stop.load(Ordering::Relaxed) {
        let replies =
            match session.get(keys::replay_sample(&run)).payload(request.clone()).timeout(Duration::from_secs(2)).await
            {
                Ok(r) => r,
                Err(_) => {
                    tokio::time::sleep(poll).await;
                    continue;
                }
            };
        let mut got = false;
        while let Ok(reply) = replies.recv_async().await {
            let Ok(sample) = reply.result() else { continue };
            match proto::decode::<SampleReply>(&sample.payload().to_bytes()) {
                Ok(r) if !r.transitions.is_empty() => {
                    got = true;
                    if tx.send(r).await.is_err() {
                        return;
                    }
                }
                Ok(_) => {}
                Err(e) => rejected.with_label_values(&["replay", e.reason()]).inc(),
            }
        }
        if !got {
            tokio::time::sleep(poll).await;
        }
    }
}

/// What the update thread tells the replay besides weights.
enum Feedback {
    /// A batch was taken from the queue (stream serving asks for one more).
    Taken,
    /// New priorities for prioritized replay.
    Priorities(PriorityUpdate),
}

fn train_loop(
    cfg: &LearnerConfig,
    mut rx: tokio::sync::mpsc::Receiver<SampleReply>,
    stop: &AtomicBool,
    version_out: &AtomicU64,
    metrics: &LearnerMetrics,
    feedback: &mut dyn FnMut(Feedback) -> Result<()>,
    publish: &mut dyn FnMut(WeightsKind, &[u8]) -> Result<()>,
) -> Result<()> {
    let a = &cfg.agent;
    let s = &cfg.settings;
    let device = socialstar_agent::Device::Cpu;
    let latest = checkpoint::latest(&s.checkpoint_dir);
    let resumed = resume(cfg, &device)?;
    let save_net = Network::new(&a.network, &device, a.train.seed)?;
    let mut learner = FastTrainer::new(FastNet::from_network(&save_net)?, TrainerConfig::from(&a.dqn));
    let network_json = serde_json::to_string(&a.network)?;
    let (mut policy_version, mut target_version, env_steps, last_epoch) = match resumed {
        Resumed::State(st) => {
            learner.restore(st.trainer).context("restoring the learner state")?;
            (st.policy_version, st.target_version, st.env_steps, st.epoch)
        }
        Resumed::Weights(net, record) => {
            learner.set_online(&FastNet::from_network(&net)?)?;
            learner.sync_target();
            learner.set_updates(record.updates);
            (record.updates / s.publish_every, record.updates / a.dqn.target_update.max(1), record.env_steps, 0)
        }
        Resumed::Fresh => (0, 0, 0, 0),
    };
    // Above the last epoch, and above any earlier learner's (wall clock, ms), so receivers take
    // these weights whatever their versions.
    let epoch = (last_epoch + 1).max(proto::unix_ns_now() / 1_000_000);
    tracing::info!(epoch, updates = learner.updates(), policy_version, "learner epoch");
    metrics.weights_version.set(policy_version as i64);
    metrics.epoch.set(epoch as i64);
    version_out.store(policy_version, Ordering::Relaxed);
    let started = Instant::now();
    let mut steps = StepCount::new(env_steps, started);
    let publish_every = s.publish_every;
    let mut batch = TransitionBatch::with_layout(cfg.env.observed_humans, a.network.layout);
    let mut buf = Vec::new();
    let mut send =
        |kind: WeightsKind, version: u64, learner: &FastTrainer, env_steps: u64, buf: &mut Vec<u8>| -> Result<()> {
            let net = match kind {
                WeightsKind::Policy => learner.online(),
                WeightsKind::Target => learner.target(),
                WeightsKind::Average => learner.averaged(),
            };
            net.write_into(&save_net)?;
            let bytes = checkpoint::to_bytes(&save_net)?;
            let weights = Weights::new(kind, version, learner.updates(), env_steps, bytes).in_epoch(epoch);
            proto::encode_into(&weights, buf);
            publish(kind, buf)
        };
    // Checkpoints hold the Polyak average when it is on (what validation selects among); the
    // state beside them, everything to resume from.
    let save = |learner: &FastTrainer, env_steps: u64, versions: (u64, u64)| -> Result<()> {
        learner.averaged().write_into(&save_net)?;
        let record = CheckpointRecord {
            policy: a.network.layout.policy_name().into(),
            network: a.network.clone(),
            actions: a.actions.clone(),
            git_commit: cfg.git_commit.clone(),
            config: serde_json::json!({ "agent": a, "env": cfg.env, "learner": s }),
            seed: a.train.seed,
            env_steps,
            episodes: 0,
            updates: learner.updates(),
            wall_time_s: started.elapsed().as_secs_f64(),
            evaluation: serde_json::Value::Null,
            weights_crc32: None,
        };
        let (policy_version, target_version) = versions;
        let st = state::LearnerState {
            network_json: network_json.clone(),
            trainer: learner.state(),
            policy_version,
            target_version,
            env_steps,
            epoch,
        };
        // The state first, so the record is never ahead of it: a kill between the two leaves
        // a state at least as new as latest.json, and a resume never goes behind the record.
        state::save(&s.checkpoint_dir, &st)?;
        Ok(checkpoint::save(&latest, &save_net, &record)?)
    };
    // Workers act with the initial weights until the first update.
    send(WeightsKind::Policy, policy_version, &learner, steps.count, &mut buf)?;
    let runtime = tokio::runtime::Handle::current();
    while !stop.load(Ordering::Relaxed) {
        metrics.heartbeat.beat();
        let waited = Instant::now();
        // Timed, so the heartbeat goes on while no batch comes. The prefetch task exits on
        // shutdown and drops its sender, which ends this wait.
        let reply = runtime.block_on(async { tokio::time::timeout(Duration::from_secs(1), rx.recv()).await });
        metrics.batch_wait_seconds.inc_by(waited.elapsed().as_secs_f64());
        let reply = match reply {
            Ok(Some(reply)) => reply,
            Ok(None) => break,
            Err(_) => continue,
        };
        feedback(Feedback::Taken)?;
        // A count no replay could have reached is a forged or corrupt reply: its batch goes too.
        if !steps.accept(reply.inserted_total, Instant::now()) {
            metrics.rejected.with_label_values(&["replay", "implausible_count"]).inc();
            continue;
        }
        batch.clear();
        let prioritized = reply.ids.len() == reply.transitions.len() && reply.weights.len() == reply.transitions.len();
        let mut ids = Vec::new();
        for (k, (t, v)) in reply.transitions.iter().zip(&reply.policy_versions).enumerate() {
            let lag = policy_version.saturating_sub(*v);
            metrics.policy_lag.observe(lag as f64);
            if s.max_policy_lag > 0 && lag > s.max_policy_lag {
                continue;
            }
            batch.push(t, cfg.env.gamma, a.dqn.timeout_terminal);
            if prioritized {
                ids.push(reply.ids[k]);
                batch.weights.push(reply.weights[k]);
            }
        }
        if batch.is_empty() {
            continue;
        }
        let t0 = Instant::now();
        let loss = match learner.update(&batch) {
            Ok(loss) => loss,
            // The weights are untouched: count the batch and go on (a learner that stopped
            // here would sample the same transitions again after every restart).
            Err(e @ FastNetError::NonFinite { .. }) => {
                metrics.skipped_batches.inc();
                if metrics.skipped_batches.get().is_power_of_two() {
                    tracing::warn!(error = %e, skipped = metrics.skipped_batches.get(), "skipping a batch");
                }
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        metrics.update_seconds.observe(t0.elapsed().as_secs_f64());
        if prioritized {
            feedback(Feedback::Priorities(PriorityUpdate { ids, priorities: learner.td_errors().to_vec() }))?;
        }
        metrics.loss.set(loss as f64);
        metrics.updates.inc();
        if learner.updates() % publish_every == 0 {
            policy_version += 1;
            send(WeightsKind::Policy, policy_version, &learner, steps.count, &mut buf)?;
            metrics.weights_version.set(policy_version as i64);
            version_out.store(policy_version, Ordering::Relaxed);
        }
        if learner.updates() % a.dqn.target_update == 0 {
            target_version += 1;
            send(WeightsKind::Target, target_version, &learner, steps.count, &mut buf)?;
        }
        let keep_now = s.keep_every > 0 && learner.updates() % s.keep_every == 0;
        if keep_now || (s.checkpoint_every > 0 && learner.updates() % s.checkpoint_every == 0) {
            save(&learner, steps.count, (policy_version, target_version))?;
            // The evaluator evaluates what the checkpoints hold.
            if a.dqn.polyak > 0.0 {
                send(WeightsKind::Average, policy_version, &learner, steps.count, &mut buf)?;
            }
        }
        if keep_now {
            let kept = checkpoint::kept_dir(&s.checkpoint_dir);
            keep(&latest, &kept, learner.updates())?;
            if s.keep_limit > 0 {
                // Losing an old copy is no reason to stop training.
                if let Err(e) = prune_kept(&kept, s.keep_limit) {
                    tracing::warn!(dir = %kept.display(), error = %format!("{e:#}"), "cannot prune kept checkpoints");
                }
            }
        }
        if s.max_updates > 0 && learner.updates() >= s.max_updates {
            break;
        }
    }
    save(&learner, steps.count, (policy_version, target_version))
}

/// Where a learner starts from.
enum Resumed {
    /// Its whole state (state.rs).
    State(state::LearnerState),
    /// Only a checkpoint's weights (a folder written before learner states existed): the
    /// average becomes the online and target networks, Adam starts from zero.
    Weights(Network, Box<CheckpointRecord>),
    Fresh,
}

/// What the checkpoint folder offers to resume from; a fallback is said.
fn resume(cfg: &LearnerConfig, device: &socialstar_agent::Device) -> Result<Resumed> {
    let dir = &cfg.settings.checkpoint_dir;
    if let Some((st, from, fallback)) = state::load(dir)? {
        if let Some(why) = fallback {
            tracing::warn!(state = %from.display(), reason = %why, "the newest learner state does not read: resuming from the previous one");
        }
        let network_json = serde_json::to_string(&cfg.agent.network)?;
        anyhow::ensure!(
            st.network_json == network_json,
            "{} is of another network ({}), not [agent.network] {network_json}; use another checkpoint_dir",
            from.display(),
            st.network_json
        );
        tracing::info!(state = %from.display(), updates = st.trainer.updates, policy_version = st.policy_version, "resuming");
        return Ok(Resumed::State(st));
    }
    resume_weights(dir, device)
}

/// A folder without a learner state: its latest checkpoint's weights, or a fresh start.
fn resume_weights(dir: &std::path::Path, device: &socialstar_agent::Device) -> Result<Resumed> {
    let latest = checkpoint::latest(dir);
    if !latest.is_file() {
        return Ok(Resumed::Fresh);
    }
    // A torn or damaged latest gives way to the newest kept copy that reads, and says so.
    let kept = checkpoint::kept_checkpoints(&checkpoint::kept_dir(dir))
        .with_context(|| format!("cannot read {}", checkpoint::kept_dir(dir).display()))?;
    let mut refused: Vec<String> = Vec::new();
    for candidate in std::iter::once(&latest).chain(kept.iter().rev()) {
        match checkpoint::load(candidate, device) {
            Ok((net, record)) => {
                if let Some(why) = refused.first() {
                    tracing::warn!(checkpoint = %candidate.display(), reason = %why, "the latest checkpoint does not read: resuming from the newest kept one that does");
                }
                tracing::warn!(checkpoint = %candidate.display(), updates = record.updates, "no learner state: resuming from the checkpoint's weights only (Adam restarts)");
                return Ok(Resumed::Weights(net, Box::new(record)));
            }
            Err(e) => refused.push(format!("{}: {e}", candidate.display())),
        }
    }
    anyhow::bail!(
        "no checkpoint in {} reads, so there is nothing to resume from: {}",
        dir.display(),
        refused.join("; ")
    )
}

/// The cluster's environment steps as the replay counts them (`SampleReply::inserted_total`),
/// taken only as far as a replay could have inserted since the last count accepted: one reply
/// claiming `u64::MAX` would otherwise fix the step count, the ε schedule and every
/// checkpoint record for good.
struct StepCount {
    count: u64,
    at: Instant,
}

impl StepCount {
    /// Transitions a replay can insert per second, 5× the fastest measured (BENCHMARKS.md).
    const MAX_RATE: f64 = 1e7;
    /// Headroom for a replay restored from its log ahead of the learner's checkpoint.
    const SLACK: u64 = 1 << 20;

    fn new(count: u64, at: Instant) -> Self {
        Self { count, at }
    }

    /// Takes `claimed` if it is within reach; a lower count (another replay's, or one that
    /// restarted) leaves the count as it is and is accepted.
    fn accept(&mut self, claimed: u64, now: Instant) -> bool {
        let elapsed = now.saturating_duration_since(self.at).as_secs_f64();
        let reach = self.count.saturating_add(Self::SLACK).saturating_add((Self::MAX_RATE * elapsed) as u64);
        if claimed > reach {
            return false;
        }
        if claimed > self.count {
            (self.count, self.at) = (claimed, now);
        }
        true
    }
}

/// Deletes the oldest kept checkpoints in `dir` until at most `limit` are left: the weights
/// first, then the record (the reverse of [`keep`], so no reader finds weights without theirs).
fn prune_kept(dir: &std::path::Path, limit: usize) -> Result<()> {
    let kept = checkpoint::kept_checkpoints(dir).with_context(|| format!("cannot read {}", dir.display()))?;
    let excess = kept.len().saturating_sub(limit);
    for weights in &kept[..excess] {
        std::fs::remove_file(weights).with_context(|| format!("cannot delete {}", weights.display()))?;
        let record = checkpoint::record_path(weights);
        if record.exists() {
            std::fs::remove_file(&record).with_context(|| format!("cannot delete {}", record.display()))?;
        }
    }
    Ok(())
}

/// Copies the checkpoint `latest` (weights and record) to `dir/`[`checkpoint::kept_name`].
fn keep(latest: &std::path::Path, dir: &std::path::Path, updates: u64) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let to = dir.join(checkpoint::kept_name(updates));
    // The record first and the weights last, each through a rename: a reader that sees the
    // `.safetensors` file (`socialstar train` validates kept checkpoints as they appear) finds
    // both whole.
    let pairs = [(checkpoint::record_path(latest), checkpoint::record_path(&to)), (latest.to_path_buf(), to)];
    for (from, to) in pairs {
        let part = to.with_extension("part");
        std::fs::copy(&from, &part).with_context(|| format!("cannot copy {} to {}", from.display(), part.display()))?;
        std::fs::rename(&part, &to).with_context(|| format!("cannot rename {} to {}", part.display(), to.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_torn_latest_checkpoint_gives_way_to_the_newest_kept_one() {
        let dir = tempfile::tempdir().unwrap();
        let device = socialstar_agent::Device::Cpu;
        assert!(matches!(resume_weights(dir.path(), &device).unwrap(), Resumed::Fresh));
        let cfg = socialstar_agent::model::NetworkConfig::default();
        let net = Network::new(&cfg, &device, 3).unwrap();
        let record = |updates| CheckpointRecord {
            policy: "social-astar".into(),
            network: cfg.clone(),
            actions: Default::default(),
            git_commit: None,
            config: serde_json::Value::Null,
            seed: 3,
            env_steps: 0,
            episodes: 0,
            updates,
            wall_time_s: 0.0,
            evaluation: serde_json::Value::Null,
            weights_crc32: None,
        };
        let latest = checkpoint::latest(dir.path());
        let kept = checkpoint::kept_dir(dir.path());
        std::fs::create_dir_all(&kept).unwrap();
        for updates in [100, 200] {
            checkpoint::save(&kept.join(checkpoint::kept_name(updates)), &net, &record(updates)).unwrap();
        }
        checkpoint::save(&latest, &net, &record(300)).unwrap();
        let updates = |r: Resumed| match r {
            Resumed::Weights(_, record) => record.updates,
            _ => panic!("not resumed from weights"),
        };
        assert_eq!(updates(resume_weights(dir.path(), &device).unwrap()), 300);
        // Cut short, as by a crash mid-copy on a file system without atomic rename.
        let bytes = std::fs::read(&latest).unwrap();
        std::fs::write(&latest, &bytes[..bytes.len() / 2]).unwrap();
        assert_eq!(updates(resume_weights(dir.path(), &device).unwrap()), 200);
        // Nothing reads: refused, naming every file.
        for weights in checkpoint::kept_checkpoints(&kept).unwrap() {
            std::fs::write(weights, b"junk").unwrap();
        }
        let e = format!("{:#}", resume_weights(dir.path(), &device).err().unwrap());
        assert!(e.contains("latest.safetensors") && e.contains(&checkpoint::kept_name(100)), "{e}");
    }

    #[test]
    fn a_step_count_no_replay_could_reach_is_refused() {
        let t0 = Instant::now();
        let mut steps = StepCount::new(1000, t0);
        assert!(!steps.accept(u64::MAX, t0), "one forged reply would fix the step count for good");
        assert_eq!(steps.count, 1000);
        assert!(steps.accept(1000 + StepCount::SLACK, t0), "a restored replay ahead by the slack");
        assert!(steps.accept(5, t0), "a lower count is no harm");
        assert_eq!(steps.count, 1000 + StepCount::SLACK);
        // Ten seconds on, the replay may have inserted up to 10⁸ more.
        let later = t0 + Duration::from_secs(10);
        assert!(!steps.accept(steps.count + 200_000_000, later));
        assert!(steps.accept(steps.count + 50_000_000, later));
    }

    #[test]
    fn pruning_keeps_the_newest_pairs_and_nothing_else_is_touched() {
        let dir = tempfile::tempdir().unwrap();
        let kept = dir.path();
        for updates in [30_000u64, 10_000, 20_000, 40_000] {
            for ext in ["safetensors", "json"] {
                std::fs::write(kept.join(format!("updates-{updates:09}.{ext}")), b"x").unwrap();
            }
        }
        std::fs::write(kept.join("notes.txt"), b"mine").unwrap();
        prune_kept(kept, 2).unwrap();
        let mut left: Vec<String> =
            std::fs::read_dir(kept).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        left.sort();
        let want = [
            "notes.txt",
            "updates-000030000.json",
            "updates-000030000.safetensors",
            "updates-000040000.json",
            "updates-000040000.safetensors",
        ];
        assert_eq!(left, want);
        // Under the limit, nothing goes.
        prune_kept(kept, 5).unwrap();
        assert_eq!(std::fs::read_dir(kept).unwrap().count(), 5);
    }
}
