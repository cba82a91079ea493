//! The replay memory: a ring of the newest transitions with the policy version that acted,
//! uniform or prioritized sampling, and the samples-per-insert limiter. Synchronous and
//! network-free; the service loop (lib.rs) owns one behind a mutex.

use crate::sumtree::SumTree;
use crate::ReplaySettings;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use socialstar_proto::{PriorityUpdate, SampleReply, Transition};

/// The memory: a ring of transitions with the policy version that acted, and the limiter's
/// counters.
pub struct Memory {
    pub(crate) settings: ReplaySettings,
    pub(crate) items: Vec<(Transition, u64)>,
    /// The id (insertion number) of each slot's transition.
    ids: Vec<u64>,
    pub(crate) head: usize,
    inserted: u64,
    /// Transitions accepted before a restore (by the runs the log came from).
    pub(crate) offset: u64,
    pub(crate) sampled: u64,
    rng: ChaCha8Rng,
    /// Prioritized sampling: (|δ| + ε)^α per slot, and the largest |δ| + ε seen, which new
    /// transitions get so that each is sampled at least once soon.
    priorities: Option<SumTree>,
    max_priority: f64,
}

impl Memory {
    /// A memory for `settings`, which the service has validated; here a capacity or minimum
    /// size of 0 is taken as 1, once, so that no path below can divide by it.
    pub fn new(mut settings: ReplaySettings, seed: u64) -> Self {
        settings.capacity = settings.capacity.max(1);
        settings.min_size = settings.min_size.max(1);
        let reserve = settings.capacity.min(1 << 20);
        Self {
            items: Vec::with_capacity(reserve),
            ids: Vec::with_capacity(reserve),
            head: 0,
            inserted: 0,
            offset: 0,
            sampled: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            priorities: settings.prioritized.then(|| SumTree::new(settings.capacity)),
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

    /// Transitions accepted so far (including those of the runs the log was restored from).
    pub fn inserted(&self) -> u64 {
        self.offset + self.inserted
    }

    /// The stored transitions with their policy versions, oldest first.
    pub fn ordered(&self) -> impl Iterator<Item = &(Transition, u64)> {
        let (newer, older) = self.items.split_at(if self.items.len() < self.settings.capacity { 0 } else { self.head });
        older.iter().chain(newer)
    }

    /// Stores one transition, overwriting the oldest once full.
    pub fn insert(&mut self, t: Transition, version: u64) {
        let cap = self.settings.capacity;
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
        if self.items.len() < self.settings.min_size {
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
        let cap = self.settings.capacity as u64;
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use socialstar_proto::{JointState, PriorityUpdate};

    pub(crate) fn t(r: f32) -> Transition {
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
}
