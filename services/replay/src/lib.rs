//! socialstar-replay: the replay-buffer service of the training cluster.
//!
//! It subscribes to every worker's transitions, keeps the newest `capacity` of them (with the
//! policy version that acted), and serves batches two ways: answering `…/replay/sample`
//! queries, or streaming to a learner on `…/replay/stream/<learner>` as many batches as its
//! cumulative `…/replay/demand` asks for (no round trip per batch). Sampling is uniform, or
//! prioritized (proportional, with importance weights; the learner sends |TD error|s back on
//! `…/replay/priorities`). A Reverb-style samples-per-insert limiter keeps the learner from
//! overfitting a small memory (a query gets an empty batch, a stream waits, until enough new
//! data has arrived); messages that do not decode, or whose worker id disagrees with their
//! key, are counted and dropped. With `log_dir` set, every accepted batch is appended to a
//! durable log before it counts as inserted (log.rs), and the memory is read back on start.

mod log;
mod memory;
mod sumtree;

pub use log::ReplayLog;
pub use memory::Memory;

use anyhow::Result;
use prometheus::{IntCounter, IntCounterVec, IntGauge, Registry};
use serde::{Deserialize, Serialize};
use socialstar_proto::{self as proto, keys, PriorityUpdate, SampleRequest, StreamDemand, TransitionBatch};
use socialstar_runtime::{check_period, check_range, Heartbeat, ShutdownListener};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::Session;

/// Learners a replay streams to at once; demands from more are refused (a bound on state that
/// network input creates).
pub const MAX_STREAM_LEARNERS: usize = 8;
/// Batches streamed per wake-up before queries get their turn.
const STREAM_BURST: usize = 8;

/// `[cluster.replay]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplaySettings {
    /// Transitions kept (Table 1: 50000). Not a key of its own: the config builder sets it from
    /// `agent.dqn.replay_capacity`, which the single-process trainer uses too.
    #[serde(skip)]
    pub capacity: usize,
    /// No batch is served below this many stored transitions.
    pub min_size: usize,
    /// Samples per inserted transition the learner may draw (0 = no limit). With batch 64 and
    /// one update per environment step (Algorithm 1) this is 64.
    pub samples_per_insert: f64,
    /// Slack of the limiter, in samples.
    pub error_buffer: f64,
    /// Largest batch one query may ask for.
    pub max_batch: u32,
    /// Prioritized replay (proportional): P(i) ∝ (|δ_i| + ε)^α, importance weights
    /// (N·P(i))^−β normalised by the batch's largest. Off: uniform sampling.
    pub prioritized: bool,
    /// α of prioritized replay (0 = uniform).
    pub priority_alpha: f64,
    /// β of the importance weights (1 = full correction).
    pub priority_beta: f64,
    /// ε added to every |δ| so that no transition becomes unreachable.
    pub priority_epsilon: f64,
    /// Keep the memory durable in this directory: every accepted batch is appended to a log
    /// before it counts as inserted, and the memory is read back from it on start (log.rs). A
    /// log that does not read stops the start, untouched; a torn tail is cut off and said.
    pub log_dir: Option<std::path::PathBuf>,
    /// Seconds between fsyncs of the log (0 = off: the kernel writes it back). A SIGKILL loses
    /// nothing either way; this bounds what a power cut loses.
    pub fsync_every_s: f64,
}

impl Default for ReplaySettings {
    fn default() -> Self {
        Self {
            capacity: 50_000,
            min_size: 1000,
            samples_per_insert: 0.0,
            error_buffer: 64.0 * 1000.0,
            max_batch: 4096,
            prioritized: false,
            priority_alpha: 0.6,
            priority_beta: 0.4,
            priority_epsilon: 1e-3,
            log_dir: None,
            fsync_every_s: 1.0,
        }
    }
}

impl ReplaySettings {
    /// Checks every key; messages name it.
    pub fn validate(&self) -> std::result::Result<(), String> {
        check_range("capacity", self.capacity, 1..=1 << 30)?;
        check_range("min_size", self.min_size, 1..=1 << 30)?;
        check_range("max_batch", self.max_batch, 1..=1 << 20)?;
        check_range("samples_per_insert", self.samples_per_insert, 0.0..=1e6)?;
        check_range("error_buffer", self.error_buffer, 0.0..=f64::MAX)?;
        check_range("priority_alpha", self.priority_alpha, 0.0..=1.0)?;
        check_range("priority_beta", self.priority_beta, 0.0..=1.0)?;
        check_range("priority_epsilon", self.priority_epsilon, 1e-12..=1e6)?;
        check_period("fsync_every_s", self.fsync_every_s)
    }
}

/// Everything the replay runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayConfig {
    pub run: String,
    /// This replay's name in its liveliness token.
    pub id: String,
    pub settings: ReplaySettings,
}

/// The replay's metrics (docs/prometheus.md).
#[derive(Clone)]
pub struct ReplayMetrics {
    pub size: IntGauge,
    pub inserted: IntCounter,
    pub sampled: IntCounter,
    /// Priorities received from the learner (prioritized replay).
    pub priority_updates: IntCounter,
    /// Transitions read back from the log at start.
    pub restored: IntGauge,
    /// Transitions inserted over the whole run, across restarts (restored from the log).
    pub position: IntGauge,
    /// Batches kept in memory but not made durable (the log could not be written).
    pub log_failures: IntCounter,
    /// Bytes the log holds on disk.
    pub log_bytes: IntGauge,
    pub rejected: IntCounterVec,
    /// Beaten by the serving loop (its /healthz).
    pub heartbeat: Heartbeat,
}

impl ReplayMetrics {
    pub fn register(registry: &Registry) -> Result<Self> {
        let m = Self {
            size: IntGauge::new("socialstar_replay_size", "Transitions stored")?,
            inserted: IntCounter::new("socialstar_replay_inserted_total", "Transitions inserted")?,
            sampled: IntCounter::new("socialstar_replay_sampled_total", "Transitions sampled")?,
            priority_updates: IntCounter::new(
                "socialstar_replay_priority_updates_total",
                "Transition priorities received from the learner",
            )?,
            restored: IntGauge::new("socialstar_replay_restored", "Transitions read back from the log at start")?,
            position: IntGauge::new(
                "socialstar_replay_position",
                "Transitions inserted over the whole run, across restarts (restored from the log)",
            )?,
            log_failures: IntCounter::new(
                "socialstar_replay_log_failures_total",
                "Transition batches stored in memory but not in the log (it could not be written)",
            )?,
            log_bytes: IntGauge::new("socialstar_replay_log_bytes", "Bytes the replay log holds on disk")?,
            rejected: socialstar_runtime::rejected_messages(registry)?,
            heartbeat: Heartbeat::register(registry)?,
        };
        registry.register(Box::new(m.restored.clone()))?;
        registry.register(Box::new(m.position.clone()))?;
        registry.register(Box::new(m.log_failures.clone()))?;
        registry.register(Box::new(m.log_bytes.clone()))?;
        registry.register(Box::new(m.size.clone()))?;
        registry.register(Box::new(m.inserted.clone()))?;
        registry.register(Box::new(m.sampled.clone()))?;
        registry.register(Box::new(m.priority_updates.clone()))?;
        Ok(m)
    }
}

/// What a streaming learner asked for and what it got.
struct Demand {
    n: u32,
    wanted: u64,
    served: u64,
    /// When its last demand came.
    heard: std::time::Instant,
}

/// The streaming learners' demands, at most [`MAX_STREAM_LEARNERS`] of them.
#[derive(Default)]
struct Demands {
    by_learner: HashMap<String, Demand>,
}

impl Demands {
    /// A learner silent this long loses its place to a new one (a learner that restarted comes
    /// back under a new id; without eviction eight restarts would lock every learner out).
    const STALE: std::time::Duration = std::time::Duration::from_secs(30);
    /// What a learner is owed when first heard of: what it can have in flight, not its whole
    /// history of demand (after a replay restart it would be streamed all of it at once).
    const FIRST_OWED: u64 = 64;

    /// Takes a demand; `Err` with the rejection reason when no place is free.
    fn record(&mut self, d: StreamDemand, now: std::time::Instant) -> Result<(), &'static str> {
        if let Some(entry) = self.by_learner.get_mut(&d.learner) {
            entry.n = d.n;
            entry.wanted = entry.wanted.max(d.wanted_total);
            entry.heard = now;
            return Ok(());
        }
        if self.by_learner.len() >= MAX_STREAM_LEARNERS {
            self.by_learner.retain(|_, e| now.saturating_duration_since(e.heard) < Self::STALE);
        }
        if self.by_learner.len() >= MAX_STREAM_LEARNERS {
            return Err("too_many_learners");
        }
        let served = d.wanted_total.saturating_sub(Self::FIRST_OWED);
        self.by_learner.insert(d.learner, Demand { n: d.n, wanted: d.wanted_total, served, heard: now });
        Ok(())
    }
}

/// Runs the replay until `shutdown` fires.
pub async fn run(
    cfg: ReplayConfig,
    session: Session,
    metrics: ReplayMetrics,
    mut shutdown: ShutdownListener,
) -> Result<()> {
    let ReplayConfig { run, id, settings } = cfg;
    let run = run.as_str();
    keys::check_name("run", run)?;
    keys::check_name("id", &id)?;
    settings.validate().map_err(|m| anyhow::anyhow!("[cluster.replay]: {m}"))?;
    const SEED: u64 = 0x002e_91a7;
    let fresh = Memory::new(settings.clone(), SEED);
    let (memory, log) = match &settings.log_dir {
        Some(dir) => {
            let (log, restored) = ReplayLog::open(dir, fresh)?;
            tracing::info!(
                log = %dir.display(),
                restored = restored.transitions,
                stored = restored.memory.len(),
                inserted_total = restored.memory.inserted(),
                torn_bytes = restored.torn_bytes,
                "replay restored from its log"
            );
            if restored.torn_bytes > 0 {
                tracing::warn!(log = %dir.display(), bytes = restored.torn_bytes, "cut a torn record off the log's end");
            }
            metrics.restored.set(restored.transitions as i64);
            metrics.size.set(restored.memory.len() as i64);
            metrics.position.set(restored.memory.inserted() as i64);
            metrics.log_bytes.set(log.disk_bytes() as i64);
            (restored.memory, Some(log))
        }
        None => (fresh, None),
    };
    let log = Arc::new(Mutex::new(log));
    let memory = Arc::new(Mutex::new(memory));
    let demands: Arc<Mutex<Demands>> = Arc::default();
    // Wakes the serving loop when a stream may have something to send.
    let wake = Arc::new(tokio::sync::Notify::new());
    let (mem, m, streams, woken, journal) =
        (memory.clone(), metrics.clone(), demands.clone(), wake.clone(), log.clone());
    let _transitions = session
        .declare_subscriber(keys::transitions_all(run))
        .callback(move |sample| {
            let key = sample.key_expr().as_str().to_string();
            let bytes = sample.payload().to_bytes();
            let batch = match proto::decode::<TransitionBatch>(&bytes) {
                Ok(b) => b,
                Err(e) => return m.rejected.with_label_values(&["transitions", e.reason()]).inc(),
            };
            if keys::worker_of(&key) != Some(batch.worker.as_str()) {
                return m.rejected.with_label_values(&["transitions", "worker_mismatch"]).inc();
            }
            if !batch.items.iter().all(|i| i.transition.is_plausible()) {
                return m.rejected.with_label_values(&["transitions", "invalid"]).inc();
            }
            let Ok(mut mem) = mem.lock() else { return };
            let count = batch.items.len() as u64;
            // Durable before it counts (under the memory's lock: the log's order is the ring's).
            if let Ok(mut journal) = journal.lock() {
                if let Some(log) = journal.as_mut() {
                    if let Err(e) = log.append(&bytes, count, mem.inserted()) {
                        m.log_failures.inc();
                        if m.log_failures.get().is_power_of_two() {
                            tracing::warn!(error = %format!("{e:#}"), failures = m.log_failures.get(), "the replay log cannot be written");
                        }
                    }
                }
            }
            for item in batch.items {
                mem.insert(item.transition, batch.policy_version);
            }
            m.inserted.inc_by(count);
            m.size.set(mem.len() as i64);
            m.position.set(mem.inserted() as i64);
            if streams.lock().is_ok_and(|d| !d.by_learner.is_empty()) {
                woken.notify_one();
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("declaring the transitions subscriber: {e}"))?;
    let (mem, m) = (memory.clone(), metrics.clone());
    let _priorities = session
        .declare_subscriber(keys::replay_priorities(run))
        .callback(move |sample| match proto::decode::<PriorityUpdate>(&sample.payload().to_bytes()) {
            Ok(update) => {
                if let Ok(mut mem) = mem.lock() {
                    mem.update_priorities(&update);
                    m.priority_updates.inc_by(update.ids.len() as u64);
                }
            }
            Err(e) => m.rejected.with_label_values(&["replay", e.reason()]).inc(),
        })
        .await
        .map_err(|e| anyhow::anyhow!("declaring the priorities subscriber: {e}"))?;
    let (m, streams, woken) = (metrics.clone(), demands.clone(), wake.clone());
    let _demand = session
        .declare_subscriber(keys::replay_demand(run))
        .callback(move |sample| {
            let d = match proto::decode::<StreamDemand>(&sample.payload().to_bytes()) {
                Ok(d) => d,
                Err(e) => return m.rejected.with_label_values(&["replay", e.reason()]).inc(),
            };
            let Ok(mut streams) = streams.lock() else { return };
            match streams.record(d, std::time::Instant::now()) {
                Ok(()) => woken.notify_one(),
                Err(reason) => m.rejected.with_label_values(&["replay", reason]).inc(),
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("declaring the demand subscriber: {e}"))?;
    let queryable = session
        .declare_queryable(keys::replay_sample(run))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the sample queryable: {e}"))?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(run, "replay", &id))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token: {e}"))?;
    tracing::info!(run, capacity = settings.capacity, prioritized = settings.prioritized, "replay started");
    let mut buf = Vec::new();
    let every = (settings.log_dir.is_some() && settings.fsync_every_s > 0.0)
        .then(|| std::time::Duration::from_secs_f64(settings.fsync_every_s));
    let mut sync_tick = tokio::time::interval(every.unwrap_or(std::time::Duration::from_secs(3600)));
    sync_tick.tick().await;
    let mut pulse = tokio::time::interval(std::time::Duration::from_secs(1));
    loop {
        metrics.heartbeat.beat();
        tokio::select! {
            _ = shutdown.wait() => break,
            _ = pulse.tick() => {}
            _ = sync_tick.tick(), if every.is_some() => sync_log(&log, &metrics).await,
            _ = wake.notified() => {
                if serve_streams(run, &session, &memory, &demands, &metrics, &mut buf).await {
                    // More is owed and may be allowed: come back after the queries had a turn.
                    wake.notify_one();
                }
            }
            query = queryable.recv_async() => {
                let Ok(query) = query else { break };
                let request = query.payload().map(|p| p.to_bytes().to_vec()).unwrap_or_default();
                let request = match proto::decode::<SampleRequest>(&request) {
                    Ok(r) => r,
                    Err(e) => {
                        metrics.rejected.with_label_values(&["replay", e.reason()]).inc();
                        continue;
                    }
                };
                let reply = match memory.lock() {
                    Ok(mut mem) => mem.sample(request.n),
                    Err(_) => break,
                };
                metrics.sampled.inc_by(reply.transitions.len() as u64);
                proto::encode_into(&reply, &mut buf);
                if let Err(e) = query.reply(query.key_expr().clone(), buf.clone()).await {
                    tracing::warn!(error = %e, "could not answer a sample query");
                }
            }
        }
    }
    if let Ok(mut journal) = log.lock() {
        if let Some(log) = journal.as_mut() {
            log.sync()?;
        }
    }
    Ok(())
}

/// fsyncs what the log took since the last time, off the async threads and without holding
/// the lock that inserts take.
async fn sync_log(log: &Arc<Mutex<Option<ReplayLog>>>, metrics: &ReplayMetrics) {
    let (file, bytes) = match log.lock() {
        Ok(mut journal) => match journal.as_mut() {
            Some(log) => (log.take_unsynced(), log.disk_bytes()),
            None => return,
        },
        Err(_) => return,
    };
    metrics.log_bytes.set(bytes as i64);
    let Some(file) = file else { return };
    match tokio::task::spawn_blocking(move || file.sync_data()).await {
        Ok(Ok(())) => {}
        Ok(Err(e)) => tracing::warn!(error = %e, "could not fsync the replay log"),
        Err(_) => tracing::warn!("syncing the replay log failed unexpectedly"),
    }
}

/// Sends each streaming learner what it is owed, up to [`STREAM_BURST`] batches in all; true
/// when more is owed and the limiter would let it through now.
async fn serve_streams(
    run: &str,
    session: &Session,
    memory: &Mutex<Memory>,
    demands: &Mutex<Demands>,
    metrics: &ReplayMetrics,
    buf: &mut Vec<u8>,
) -> bool {
    for _ in 0..STREAM_BURST {
        // One batch for the learner owed the most, taken under the locks, sent without them.
        let next = {
            let (Ok(mut mem), Ok(mut demands)) = (memory.lock(), demands.lock()) else { return false };
            let owed = demands
                .by_learner
                .iter_mut()
                .filter(|(_, d)| d.served < d.wanted)
                .max_by_key(|(_, d)| d.wanted - d.served);
            match owed {
                Some((learner, d)) if mem.may_sample(d.n.min(mem.settings.max_batch) as u64) => {
                    let reply = mem.sample(d.n);
                    d.served += 1;
                    Some((learner.clone(), reply))
                }
                _ => None,
            }
        };
        let Some((learner, reply)) = next else { return false };
        metrics.sampled.inc_by(reply.transitions.len() as u64);
        proto::encode_into(&reply, buf);
        let sent = session
            .put(keys::replay_stream(run, &learner), buf.clone())
            .congestion_control(CongestionControl::Block)
            .reliability(Reliability::Reliable)
            .await;
        if let Err(e) = sent {
            tracing::warn!(error = %e, %learner, "could not stream a batch");
        }
    }
    demands.lock().is_ok_and(|d| d.by_learner.values().any(|d| d.served < d.wanted))
        && memory.lock().is_ok_and(|m| m.may_sample(1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    fn demand(learner: &str, wanted_total: u64) -> StreamDemand {
        StreamDemand { learner: learner.into(), n: 64, wanted_total }
    }

    #[test]
    fn silent_learners_give_way_and_a_new_one_is_owed_only_what_it_can_hold() {
        let (t0, mut d) = (Instant::now(), Demands::default());
        for k in 0..MAX_STREAM_LEARNERS {
            d.record(demand(&format!("l{k}"), 8), t0).unwrap();
        }
        // Eight live learners: a ninth waits.
        assert_eq!(d.record(demand("l9", 8), t0 + Duration::from_secs(1)), Err("too_many_learners"));
        // After eight restarts the old ids fall silent: a new learner gets a place.
        let later = t0 + Demands::STALE + Duration::from_secs(1);
        d.record(demand("l0", 9), later).unwrap();
        d.record(demand("fresh", 100_000), later).unwrap();
        assert_eq!(d.by_learner.len(), 2, "only the silent ones were evicted");
        let fresh = &d.by_learner["fresh"];
        assert_eq!(fresh.wanted - fresh.served, Demands::FIRST_OWED, "not its whole history of demand");
        // A known learner's demand grows its debt, and never shrinks it.
        d.record(demand("fresh", 100_010), later).unwrap();
        d.record(demand("fresh", 5), later).unwrap();
        assert_eq!(d.by_learner["fresh"].wanted, 100_010);
    }
}
