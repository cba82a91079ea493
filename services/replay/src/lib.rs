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
//! key, are counted and dropped.

mod sumtree;

use anyhow::{Context, Result};
use prometheus::{IntCounter, IntCounterVec, IntGauge, Registry};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use socialstar_proto::{
    self as proto, keys, PriorityUpdate, SampleReply, SampleRequest, StreamDemand, Transition, TransitionBatch,
};
use socialstar_runtime::ShutdownListener;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use sumtree::SumTree;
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
    /// Transitions kept (Table 1: 50000).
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
    /// Keep the memory in this file: restored on start, written every `snapshot_every_s` and
    /// at shutdown (atomically). A file that does not load stops the start, untouched.
    pub snapshot: Option<std::path::PathBuf>,
    /// Seconds between snapshots while running (0 = only at shutdown).
    pub snapshot_every_s: f64,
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
            snapshot: None,
            snapshot_every_s: 300.0,
        }
    }
}

impl ReplaySettings {
    /// Checks every key; messages name it.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.capacity == 0 || self.max_batch == 0 {
            return Err("`capacity` and `max_batch` must be ≥ 1".into());
        }
        for (key, v, lo, hi) in [
            ("samples_per_insert", self.samples_per_insert, 0.0, 1e6),
            ("error_buffer", self.error_buffer, 0.0, f64::MAX),
            ("priority_alpha", self.priority_alpha, 0.0, 1.0),
            ("priority_beta", self.priority_beta, 0.0, 1.0),
            ("priority_epsilon", self.priority_epsilon, 1e-12, 1e6),
            ("snapshot_every_s", self.snapshot_every_s, 0.0, 1e9),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(format!("`{key}` must be in [{lo}, {hi}], got {v}"));
            }
        }
        Ok(())
    }
}

/// The replay's metrics (SPEC §7).
#[derive(Clone)]
pub struct ReplayMetrics {
    pub size: IntGauge,
    pub inserted: IntCounter,
    pub sampled: IntCounter,
    /// Priorities received from the learner (prioritized replay).
    pub priority_updates: IntCounter,
    pub rejected: IntCounterVec,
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
            rejected: socialstar_runtime::rejected_messages(registry)?,
        };
        registry.register(Box::new(m.size.clone()))?;
        registry.register(Box::new(m.inserted.clone()))?;
        registry.register(Box::new(m.sampled.clone()))?;
        registry.register(Box::new(m.priority_updates.clone()))?;
        Ok(m)
    }
}

/// The memory: a ring of transitions with the policy version that acted, and the limiter's
/// counters.
pub struct Memory {
    settings: ReplaySettings,
    items: Vec<(Transition, u64)>,
    /// The id (insertion number) of each slot's transition.
    ids: Vec<u64>,
    head: usize,
    inserted: u64,
    /// Transitions accepted before a restore (by the run the snapshot came from).
    offset: u64,
    sampled: u64,
    rng: ChaCha8Rng,
    /// Prioritized sampling: (|δ| + ε)^α per slot, and the largest |δ| + ε seen, which new
    /// transitions get so that each is sampled at least once soon.
    priorities: Option<SumTree>,
    max_priority: f64,
}

impl Memory {
    pub fn new(settings: ReplaySettings, seed: u64) -> Self {
        let reserve = settings.capacity.min(1 << 20);
        Self {
            items: Vec::with_capacity(reserve),
            ids: Vec::with_capacity(reserve),
            head: 0,
            inserted: 0,
            offset: 0,
            sampled: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            priorities: settings.prioritized.then(|| SumTree::new(settings.capacity.max(1))),
            max_priority: 1.0,
            settings,
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Transitions accepted so far (including those of the run a snapshot came from).
    pub fn inserted(&self) -> u64 {
        self.offset + self.inserted
    }

    /// Stores one transition, overwriting the oldest once full.
    pub fn insert(&mut self, t: Transition, version: u64) {
        let cap = self.settings.capacity.max(1);
        if self.items.len() < cap {
            self.items.push((t, version));
            self.ids.push(self.inserted);
        } else {
            self.items[self.head] = (t, version);
            self.ids[self.head] = self.inserted;
        }
        if let Some(tree) = &mut self.priorities {
            tree.set(self.head, self.max_priority.powf(self.settings.priority_alpha));
        }
        self.head = (self.head + 1) % cap;
        self.inserted += 1;
    }

    /// Whether the limiter lets `n` more samples through now.
    pub fn may_sample(&self, n: u64) -> bool {
        if self.items.len() < self.settings.min_size.max(1) {
            return false;
        }
        let spi = self.settings.samples_per_insert;
        if spi <= 0.0 {
            return true;
        }
        let allowed =
            spi * (self.inserted.saturating_sub(self.settings.min_size as u64)) as f64 + self.settings.error_buffer;
        (self.sampled + n) as f64 <= allowed
    }

    /// `n` transitions drawn uniformly (or by priority), or an empty reply when the limiter
    /// says wait.
    pub fn sample(&mut self, n: u32) -> SampleReply {
        let n = n.min(self.settings.max_batch);
        let mut reply = SampleReply {
            transitions: Vec::new(),
            policy_versions: Vec::new(),
            inserted_total: self.offset + self.inserted,
            ids: Vec::new(),
            weights: Vec::new(),
        };
        if n == 0 || !self.may_sample(n as u64) {
            return reply;
        }
        reply.transitions.reserve(n as usize);
        match &self.priorities {
            None => {
                for _ in 0..n {
                    let (t, v) = &self.items[self.rng.random_range(0..self.items.len())];
                    reply.transitions.push(t.clone());
                    reply.policy_versions.push(*v);
                }
            }
            Some(tree) => {
                // Stratified: one draw from each of n equal slices of the priority mass.
                let (total, len) = (tree.total(), self.items.len());
                let slice = total / n as f64;
                let mut largest = 0.0f64;
                for k in 0..n {
                    let slot = tree.find((k as f64 + self.rng.random::<f64>()) * slice).min(len - 1);
                    let (t, v) = &self.items[slot];
                    reply.transitions.push(t.clone());
                    reply.policy_versions.push(*v);
                    reply.ids.push(self.ids[slot]);
                    let p = tree.get(slot) / total;
                    let w = if p > 0.0 { (len as f64 * p).powf(-self.settings.priority_beta) } else { 0.0 };
                    largest = largest.max(w);
                    reply.weights.push(w as f32);
                }
                if largest > 0.0 {
                    reply.weights.iter_mut().for_each(|w| *w = (*w as f64 / largest) as f32);
                }
            }
        }
        self.sampled += n as u64;
        reply
    }

    /// New priorities from the learner; ids whose slot has been overwritten since are skipped.
    pub fn update_priorities(&mut self, update: &PriorityUpdate) {
        let Some(tree) = &mut self.priorities else { return };
        let cap = self.settings.capacity.max(1) as u64;
        for (id, delta) in update.ids.iter().zip(&update.priorities) {
            let slot = (id % cap) as usize;
            if self.ids.get(slot) == Some(id) {
                let p = *delta as f64 + self.settings.priority_epsilon;
                self.max_priority = self.max_priority.max(p);
                tree.set(slot, p.powf(self.settings.priority_alpha));
            }
        }
    }
}

/// The first bytes of a snapshot file, and its format version.
const SNAPSHOT_MAGIC: [u8; 4] = *b"SSRP";
const SNAPSHOT_FORMAT: u16 = 1;

/// What a snapshot file holds: the stored transitions oldest first, with the counters.
#[derive(Serialize, Deserialize)]
struct Snapshot {
    magic: [u8; 4],
    format: u16,
    inserted: u64,
    sampled: u64,
    items: Vec<(Transition, u64)>,
}

impl Memory {
    /// Writes the memory to `path` atomically (a temporary file renamed over it).
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        let ordered: Vec<(Transition, u64)> = if self.items.len() < self.settings.capacity.max(1) {
            self.items.clone()
        } else {
            self.items[self.head..].iter().chain(&self.items[..self.head]).cloned().collect()
        };
        let snapshot = Snapshot {
            magic: SNAPSHOT_MAGIC,
            format: SNAPSHOT_FORMAT,
            inserted: self.offset + self.inserted,
            sampled: self.sampled,
            items: ordered,
        };
        let bytes = bincode::serde::encode_to_vec(&snapshot, bincode::config::standard())?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, &bytes).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
        Ok(())
    }

    /// A memory restored from a snapshot `save` wrote; every transition is checked first.
    /// Priorities start afresh (every transition at the top priority).
    pub fn load(settings: ReplaySettings, seed: u64, path: &std::path::Path) -> Result<Self> {
        let shown = path.display();
        let bytes = std::fs::read(path).with_context(|| format!("reading the replay snapshot {shown}"))?;
        let (snapshot, used): (Snapshot, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard().with_limit::<{ 1 << 32 }>())
                .map_err(|e| anyhow::anyhow!("{shown} is not a replay snapshot: {e}"))?;
        anyhow::ensure!(snapshot.magic == SNAPSHOT_MAGIC, "{shown} is not a replay snapshot (bad magic)");
        anyhow::ensure!(
            snapshot.format == SNAPSHOT_FORMAT,
            "{shown} is snapshot format {}, this build reads {SNAPSHOT_FORMAT}",
            snapshot.format
        );
        anyhow::ensure!(used == bytes.len(), "{shown} has {} trailing bytes", bytes.len() - used);
        if let Some(k) = snapshot.items.iter().position(|(t, _)| !plausible(t)) {
            anyhow::bail!("{shown}: transition {k} has non-finite numbers or too many pedestrians");
        }
        anyhow::ensure!(snapshot.inserted >= snapshot.items.len() as u64, "{shown}: counters disagree with the items");
        let mut memory = Memory::new(settings, seed);
        let keep = snapshot.items.len().saturating_sub(memory.settings.capacity.max(1));
        let kept = (snapshot.items.len() - keep) as u64;
        for (t, v) in snapshot.items.into_iter().skip(keep) {
            memory.insert(t, v);
        }
        // Ids and the limiter restart with the restored items; the global step count goes on.
        memory.offset = snapshot.inserted - kept;
        Ok(memory)
    }
}

/// What a streaming learner asked for and what it got.
struct Demand {
    n: u32,
    wanted: u64,
    served: u64,
}

/// Whether every number of a transition is finite and its crowd fits the protocol's bounds.
pub fn plausible(t: &Transition) -> bool {
    let finite = |s: &proto::JointState| {
        s.robot.iter().all(|x| x.is_finite())
            && s.humans.len() <= 64
            && s.humans.iter().flatten().all(|x| x.is_finite())
    };
    finite(&t.state) && finite(&t.next_state) && t.reward.is_finite() && t.dt.is_finite() && t.dt > 0.0
}

/// Runs the replay until `shutdown` fires.
pub async fn run(
    run: &str,
    settings: ReplaySettings,
    session: Session,
    metrics: ReplayMetrics,
    mut shutdown: ShutdownListener,
) -> Result<()> {
    keys::check_name("run", run)?;
    const SEED: u64 = 0x002e_91a7;
    let memory = match &settings.snapshot {
        Some(path) if path.exists() => {
            let m = Memory::load(settings.clone(), SEED, path)?;
            tracing::info!(snapshot = %path.display(), stored = m.len(), "replay restored");
            metrics.size.set(m.len() as i64);
            m
        }
        _ => Memory::new(settings.clone(), SEED),
    };
    let memory = Arc::new(Mutex::new(memory));
    let demands: Arc<Mutex<HashMap<String, Demand>>> = Arc::default();
    // Wakes the serving loop when a stream may have something to send.
    let wake = Arc::new(tokio::sync::Notify::new());
    let (mem, m, streams, woken) = (memory.clone(), metrics.clone(), demands.clone(), wake.clone());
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
            if !batch.items.iter().all(|i| plausible(&i.transition)) {
                return m.rejected.with_label_values(&["transitions", "invalid"]).inc();
            }
            let Ok(mut mem) = mem.lock() else { return };
            let count = batch.items.len() as u64;
            for item in batch.items {
                mem.insert(item.transition, batch.policy_version);
            }
            m.inserted.inc_by(count);
            m.size.set(mem.len() as i64);
            if streams.lock().is_ok_and(|d| !d.is_empty()) {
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
            if !streams.contains_key(&d.learner) && streams.len() >= MAX_STREAM_LEARNERS {
                return m.rejected.with_label_values(&["replay", "too_many_learners"]).inc();
            }
            let entry = streams.entry(d.learner).or_insert(Demand { n: d.n, wanted: 0, served: 0 });
            entry.n = d.n;
            entry.wanted = entry.wanted.max(d.wanted_total);
            woken.notify_one();
        })
        .await
        .map_err(|e| anyhow::anyhow!("declaring the demand subscriber: {e}"))?;
    let queryable = session
        .declare_queryable(keys::replay_sample(run))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the sample queryable: {e}"))?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(run, "replay", &session.zid().to_string()))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token: {e}"))?;
    tracing::info!(run, capacity = settings.capacity, prioritized = settings.prioritized, "replay started");
    let mut buf = Vec::new();
    let every = (settings.snapshot.is_some() && settings.snapshot_every_s > 0.0)
        .then(|| std::time::Duration::from_secs_f64(settings.snapshot_every_s));
    let mut snapshot_tick = tokio::time::interval(every.unwrap_or(std::time::Duration::from_secs(3600)));
    snapshot_tick.tick().await;
    loop {
        tokio::select! {
            _ = shutdown.wait() => break,
            _ = snapshot_tick.tick(), if every.is_some() => save_snapshot(&settings, &memory).await,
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
    save_snapshot(&settings, &memory).await;
    Ok(())
}

/// Writes the snapshot, if one is configured, off the async threads; a failure is logged (the
/// memory stays served) and the previous snapshot stays intact.
async fn save_snapshot(settings: &ReplaySettings, memory: &Arc<Mutex<Memory>>) {
    let Some(path) = settings.snapshot.clone() else { return };
    let memory = memory.clone();
    let saved = tokio::task::spawn_blocking(move || {
        let m = memory.lock().map_err(|_| anyhow::anyhow!("poisoned memory lock"))?;
        m.save(&path).map(|()| (path, m.len()))
    })
    .await;
    match saved {
        Ok(Ok((path, n))) => tracing::info!(snapshot = %path.display(), stored = n, "replay snapshot written"),
        Ok(Err(e)) => tracing::warn!(error = %e, "could not write the replay snapshot"),
        Err(_) => tracing::warn!("writing the replay snapshot failed unexpectedly"),
    }
}

/// Sends each streaming learner what it is owed, up to [`STREAM_BURST`] batches in all; true
/// when more is owed and the limiter would let it through now.
async fn serve_streams(
    run: &str,
    session: &Session,
    memory: &Mutex<Memory>,
    demands: &Mutex<HashMap<String, Demand>>,
    metrics: &ReplayMetrics,
    buf: &mut Vec<u8>,
) -> bool {
    for _ in 0..STREAM_BURST {
        // One batch for the learner owed the most, taken under the locks, sent without them.
        let next = {
            let (Ok(mut mem), Ok(mut demands)) = (memory.lock(), demands.lock()) else { return false };
            let owed = demands.iter_mut().filter(|(_, d)| d.served < d.wanted).max_by_key(|(_, d)| d.wanted - d.served);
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
    demands.lock().is_ok_and(|d| d.values().any(|d| d.served < d.wanted))
        && memory.lock().is_ok_and(|m| m.may_sample(1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use socialstar_proto::{JointState, PriorityUpdate};

    fn t(r: f32) -> Transition {
        let s = JointState { robot: [r; 6], humans: vec![] };
        Transition {
            state: s.clone(),
            action: 0,
            reward: r,
            next_state: s,
            terminated: false,
            truncated: false,
            dt: 0.25,
        }
    }

    #[test]
    fn ring_keeps_the_newest_and_the_limiter_holds_back() {
        let settings = ReplaySettings {
            capacity: 4,
            min_size: 2,
            samples_per_insert: 2.0,
            error_buffer: 0.0,
            max_batch: 16,
            ..ReplaySettings::default()
        };
        let mut m = Memory::new(settings, 1);
        m.insert(t(0.0), 0);
        assert!(m.sample(1).transitions.is_empty(), "below min_size");
        for k in 1..6 {
            m.insert(t(k as f32), k);
        }
        assert_eq!(m.len(), 4);
        assert!(m.items.iter().all(|(x, _)| x.reward >= 2.0), "the oldest were overwritten");
        // 6 inserted, 2 of them before min_size: 2 × 4 = 8 samples allowed.
        assert_eq!(m.sample(8).transitions.len(), 8);
        let r = m.sample(1);
        assert!(r.transitions.is_empty() && r.inserted_total == 6, "the limiter waits for new data");
        m.insert(t(9.0), 9);
        assert_eq!(m.sample(2).policy_versions.len(), 2);
    }

    #[test]
    fn prioritized_sampling_follows_the_priorities_and_weights_correct_for_it() {
        let settings = ReplaySettings {
            capacity: 4,
            min_size: 1,
            prioritized: true,
            priority_alpha: 1.0,
            priority_beta: 1.0,
            priority_epsilon: 0.0,
            ..ReplaySettings::default()
        };
        let mut m = Memory::new(settings, 3);
        for k in 0..4 {
            m.insert(t(k as f32), 0);
        }
        // Ids 0..4; give id 3 nine times the priority of each other.
        m.update_priorities(&PriorityUpdate { ids: vec![0, 1, 2, 3], priorities: vec![1.0, 1.0, 1.0, 9.0] });
        let reply = m.sample(1200);
        let heavy = reply.ids.iter().filter(|&&id| id == 3).count() as f64 / 1200.0;
        assert!((heavy - 0.75).abs() < 0.03, "id 3 drawn {heavy:.3} of the time, expected 0.75");
        // w ∝ (N·P)^−1: the heavy one 1/9 of the others, normalised so the largest is 1.
        for (id, w) in reply.ids.iter().zip(&reply.weights) {
            let expected = if *id == 3 { 1.0 / 9.0 } else { 1.0 };
            assert!((w - expected).abs() < 1e-5, "id {id}: weight {w}, expected {expected}");
        }
        // New transitions enter at the largest priority seen; stale ids are ignored.
        m.insert(t(9.0), 0); // id 4 overwrites id 0's slot
        m.update_priorities(&PriorityUpdate { ids: vec![0], priorities: vec![1000.0] });
        assert_eq!(m.priorities.as_ref().map(|p| p.get(0)), Some(9.0), "id 0 is gone: its update is skipped");
    }

    #[test]
    fn uniform_replies_carry_no_ids_or_weights() {
        let mut m = Memory::new(ReplaySettings { capacity: 8, min_size: 1, ..ReplaySettings::default() }, 1);
        m.insert(t(1.0), 0);
        let r = m.sample(4);
        assert_eq!(r.transitions.len(), 4);
        assert!(r.ids.is_empty() && r.weights.is_empty());
    }

    #[test]
    fn snapshots_restore_the_newest_transitions_and_bad_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("replay.snapshot");
        let settings = ReplaySettings { capacity: 4, min_size: 1, ..ReplaySettings::default() };
        let mut m = Memory::new(settings.clone(), 1);
        for k in 0..6 {
            m.insert(t(k as f32), k);
        }
        m.save(&path).unwrap();
        let back = Memory::load(settings.clone(), 1, &path).unwrap();
        assert_eq!(back.len(), 4);
        assert_eq!(back.inserted(), 6, "the global step count goes on");
        let rewards: Vec<f32> = back.items.iter().map(|(t, _)| t.reward).collect();
        assert_eq!(rewards, vec![2.0, 3.0, 4.0, 5.0], "oldest first, the newest kept");
        // A smaller memory keeps the newest.
        let small = Memory::load(ReplaySettings { capacity: 2, ..settings.clone() }, 1, &path).unwrap();
        assert_eq!(small.items.iter().map(|(t, _)| t.reward).collect::<Vec<_>>(), vec![4.0, 5.0]);
        assert_eq!(small.inserted(), 6);
        // Garbage, a truncated file and a foreign file are refused with the file named; the file stays.
        let original = std::fs::read(&path).unwrap();
        for bad in [b"not a snapshot".to_vec(), original[..original.len() / 2].to_vec()] {
            std::fs::write(&path, &bad).unwrap();
            let e = Memory::load(settings.clone(), 1, &path).err().unwrap().to_string();
            assert!(e.contains("replay.snapshot"), "{e}");
            assert_eq!(std::fs::read(&path).unwrap(), bad, "a bad snapshot is left as it was");
        }
    }

    #[test]
    fn implausible_transitions_are_refused() {
        let mut bad = t(1.0);
        bad.state.robot[2] = f32::NAN;
        assert!(!plausible(&bad));
        assert!(plausible(&t(1.0)));
    }
}
