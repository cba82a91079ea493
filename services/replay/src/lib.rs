//! socialstar-replay: the replay-buffer service of the training cluster.
//!
//! It subscribes to every worker's transitions, keeps the newest `capacity` of them (with the
//! policy version that acted), and answers `…/replay/sample` queries with uniformly drawn
//! batches. A Reverb-style samples-per-insert limiter keeps the learner from overfitting a
//! small memory (it answers with an empty batch until enough new data has arrived); messages
//! that do not decode, or whose worker id disagrees with their key, are counted and dropped.

use anyhow::Result;
use prometheus::{IntCounter, IntCounterVec, IntGauge, Registry};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use socialstar_proto::{self as proto, keys, SampleReply, SampleRequest, Transition, TransitionBatch};
use socialstar_runtime::ShutdownListener;
use std::sync::{Arc, Mutex};
use zenoh::Session;

/// `[cluster.replay]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
}

impl Default for ReplaySettings {
    fn default() -> Self {
        Self { capacity: 50_000, min_size: 1000, samples_per_insert: 0.0, error_buffer: 64.0 * 1000.0, max_batch: 4096 }
    }
}

/// The replay's metrics (SPEC §7).
#[derive(Clone)]
pub struct ReplayMetrics {
    pub size: IntGauge,
    pub inserted: IntCounter,
    pub sampled: IntCounter,
    pub rejected: IntCounterVec,
}

impl ReplayMetrics {
    pub fn register(registry: &Registry) -> Result<Self> {
        let m = Self {
            size: IntGauge::new("socialstar_replay_size", "Transitions stored")?,
            inserted: IntCounter::new("socialstar_replay_inserted_total", "Transitions inserted")?,
            sampled: IntCounter::new("socialstar_replay_sampled_total", "Transitions sampled")?,
            rejected: socialstar_runtime::rejected_messages(registry)?,
        };
        registry.register(Box::new(m.size.clone()))?;
        registry.register(Box::new(m.inserted.clone()))?;
        registry.register(Box::new(m.sampled.clone()))?;
        Ok(m)
    }
}

/// The memory: a ring of transitions with the policy version that acted, and the limiter's
/// counters.
pub struct Memory {
    settings: ReplaySettings,
    items: Vec<(Transition, u64)>,
    head: usize,
    inserted: u64,
    sampled: u64,
    rng: ChaCha8Rng,
}

impl Memory {
    pub fn new(settings: ReplaySettings, seed: u64) -> Self {
        Self {
            settings,
            items: Vec::with_capacity(settings.capacity.min(1 << 20)),
            head: 0,
            inserted: 0,
            sampled: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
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

    /// Transitions accepted so far.
    pub fn inserted(&self) -> u64 {
        self.inserted
    }

    /// Stores one transition, overwriting the oldest once full.
    pub fn insert(&mut self, t: Transition, version: u64) {
        let cap = self.settings.capacity.max(1);
        if self.items.len() < cap {
            self.items.push((t, version));
        } else {
            self.items[self.head] = (t, version);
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

    /// `n` transitions drawn uniformly, or an empty reply when the limiter says wait.
    pub fn sample(&mut self, n: u32) -> SampleReply {
        let n = n.min(self.settings.max_batch);
        let mut reply =
            SampleReply { transitions: Vec::new(), policy_versions: Vec::new(), inserted_total: self.inserted };
        if n == 0 || !self.may_sample(n as u64) {
            return reply;
        }
        reply.transitions.reserve(n as usize);
        for _ in 0..n {
            let (t, v) = &self.items[self.rng.random_range(0..self.items.len())];
            reply.transitions.push(t.clone());
            reply.policy_versions.push(*v);
        }
        self.sampled += n as u64;
        reply
    }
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
    let memory = Arc::new(Mutex::new(Memory::new(settings, 0x002e_91a7)));
    let (mem, m) = (memory.clone(), metrics.clone());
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
        })
        .await
        .map_err(|e| anyhow::anyhow!("declaring the transitions subscriber: {e}"))?;
    let queryable = session
        .declare_queryable(keys::replay_sample(run))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the sample queryable: {e}"))?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(run, "replay", &session.zid().to_string()))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token: {e}"))?;
    tracing::info!(run, capacity = settings.capacity, "replay started");
    let mut buf = Vec::new();
    loop {
        tokio::select! {
            _ = shutdown.wait() => break,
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
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use socialstar_proto::JointState;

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
        let settings =
            ReplaySettings { capacity: 4, min_size: 2, samples_per_insert: 2.0, error_buffer: 0.0, max_batch: 16 };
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
    fn implausible_transitions_are_refused() {
        let mut bad = t(1.0);
        bad.state.robot[2] = f32::NAN;
        assert!(!plausible(&bad));
        assert!(plausible(&t(1.0)));
    }
}
