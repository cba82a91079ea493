//! Transitions (the wire type of `socialstar-proto`) and the replay memory: a capacity-bounded ring with uniform sampling, stored as
//! flat arrays so that inserting and sampling allocate nothing.

use crate::features::{FeatureLayout, StateBatch};
use rand::Rng;
pub use socialstar_proto::Transition;
use socialstar_sim::env::JointState;

/// The transition of one environment step: J_t, the action's index, the step's reward and
/// flags, and J_{t+1}.
pub fn transition(
    state: &JointState,
    action: usize,
    step: &socialstar_sim::env::StepResult,
    next_state: &JointState,
    dt: f64,
) -> Transition {
    Transition {
        state: state.clone(),
        action: action as u16,
        reward: step.reward as f32,
        next_state: next_state.clone(),
        terminated: step.terminated,
        truncated: step.truncated,
        dt: dt as f32,
    }
}

/// Turns an episode's one-step transitions into n-step ones: from J_t, the discounted sum of the
/// next n rewards Σ_k γ^{τ_k} r_{t+k} (τ_k the time from t to step k) and J_{t+n}, with Δt the n
/// steps' total so that the TD target bootstraps with γ^{nΔt}. Near the end of an episode the
/// sums are shorter and carry its end flags. n = 1 passes transitions through unchanged.
///
/// Why: TD(0) moves the goal's value back one step per target-network period; with n steps it
/// moves n, which is what a short training run needs.
#[derive(Debug, Clone)]
pub struct NStep {
    n: usize,
    gamma: f64,
    /// (step index in the episode, one-step transition), oldest first.
    pending: std::collections::VecDeque<(u32, Transition)>,
}

impl NStep {
    /// An accumulator of `n` steps (at least 1) with discount γ per second.
    pub fn new(n: usize, gamma: f64) -> Self {
        Self { n: n.max(1), gamma, pending: std::collections::VecDeque::with_capacity(n.max(1)) }
    }

    /// Adds the episode's next one-step transition (made at `step`) and hands every n-step
    /// transition it completes to `out` with its start step: one per call once n are pending,
    /// and all that remain when `t` ends the episode.
    pub fn push(&mut self, step: u32, t: Transition, mut out: impl FnMut(u32, Transition)) {
        let ends = t.terminated || t.truncated;
        self.pending.push_back((step, t));
        if self.pending.len() >= self.n {
            self.emit_front(&mut out);
        }
        if ends {
            while !self.pending.is_empty() {
                self.emit_front(&mut out);
            }
        }
    }

    /// Drops what is pending (an episode abandoned before its end).
    pub fn clear(&mut self) {
        self.pending.clear();
    }

    fn emit_front(&mut self, out: &mut impl FnMut(u32, Transition)) {
        if self.n == 1 {
            if let Some((step, t)) = self.pending.pop_front() {
                out(step, t);
            }
            return;
        }
        let Some((step, first)) = self.pending.front() else { return };
        let (mut reward, mut elapsed) = (0.0f64, 0.0f64);
        for (_, t) in &self.pending {
            reward += self.gamma.powf(elapsed) * t.reward as f64;
            elapsed += t.dt as f64;
        }
        let last = &self.pending[self.pending.len() - 1].1;
        let combined = Transition {
            state: first.state.clone(),
            action: first.action,
            reward: reward as f32,
            next_state: last.next_state.clone(),
            terminated: last.terminated,
            truncated: last.truncated,
            dt: elapsed as f32,
        };
        let step = *step;
        self.pending.pop_front();
        out(step, combined);
    }
}

/// A sampled minibatch: J_t, J_{t+1}, rewards and discounts.
#[derive(Debug, Clone)]
pub struct TransitionBatch {
    pub states: StateBatch,
    pub next_states: StateBatch,
    pub rewards: Vec<f32>,
    pub discounts: Vec<f32>,
    /// Importance-sampling weights of prioritized replay, one per transition; empty = all 1.
    pub weights: Vec<f32>,
}

impl TransitionBatch {
    /// An empty batch for Social A* states of `slots` pedestrians.
    pub fn new(slots: usize) -> Self {
        Self::with_layout(slots, FeatureLayout::SocialAStar)
    }

    /// An empty batch for states of `slots` pedestrians in `layout`.
    pub fn with_layout(slots: usize, layout: FeatureLayout) -> Self {
        Self {
            states: StateBatch::with_layout(slots, layout),
            next_states: StateBatch::with_layout(slots, layout),
            rewards: Vec::new(),
            discounts: Vec::new(),
            weights: Vec::new(),
        }
    }

    /// Empties the batch, keeping its memory.
    pub fn clear(&mut self) {
        self.states.clear();
        self.next_states.clear();
        self.rewards.clear();
        self.discounts.clear();
        self.weights.clear();
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Appends one transition.
    pub fn push(&mut self, t: &Transition, gamma: f64, timeout_terminal: bool) {
        self.states.push(&t.state);
        self.next_states.push(&t.next_state);
        self.rewards.push(t.reward);
        self.discounts.push(t.discount(gamma, timeout_terminal));
    }
}

/// The replay memory D of Algorithm 1.
#[derive(Debug, Clone)]
pub struct ReplayMemory {
    capacity: usize,
    /// Both states of every stored transition, slot `i` at index `i`.
    states: StateBatch,
    next_states: StateBatch,
    rewards: Vec<f32>,
    discounts: Vec<f32>,
    head: usize,
    inserted: u64,
}

impl ReplayMemory {
    /// A memory of `capacity` Social A* transitions with room for `slots` pedestrians per state.
    pub fn new(capacity: usize, slots: usize) -> Self {
        Self::with_layout(capacity, slots, FeatureLayout::SocialAStar)
    }

    /// A memory of `capacity` transitions in `layout` with room for `slots` pedestrians each.
    pub fn with_layout(capacity: usize, slots: usize, layout: FeatureLayout) -> Self {
        Self {
            capacity: capacity.max(1),
            states: StateBatch::with_layout(slots, layout),
            next_states: StateBatch::with_layout(slots, layout),
            rewards: Vec::new(),
            discounts: Vec::new(),
            head: 0,
            inserted: 0,
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Transitions inserted since creation (including overwritten ones).
    pub fn inserted(&self) -> u64 {
        self.inserted
    }

    /// Stores a transition, overwriting the oldest once full. The discount is fixed here, so
    /// the memory holds exactly what the TD target needs.
    pub fn push(&mut self, t: &Transition, gamma: f64, timeout_terminal: bool) {
        let discount = t.discount(gamma, timeout_terminal);
        if self.len() < self.capacity {
            self.states.push(&t.state);
            self.next_states.push(&t.next_state);
            self.rewards.push(t.reward);
            self.discounts.push(discount);
        } else {
            let i = self.head;
            self.states.write(i, &t.state);
            self.next_states.write(i, &t.next_state);
            self.rewards[i] = t.reward;
            self.discounts[i] = discount;
        }
        self.head = (self.head + 1) % self.capacity;
        self.inserted += 1;
    }

    /// Fills `out` with `n` transitions drawn uniformly (with replacement).
    pub fn sample(&self, n: usize, rng: &mut impl Rng, out: &mut TransitionBatch) {
        out.clear();
        if self.is_empty() {
            return;
        }
        for _ in 0..n {
            let i = rng.random_range(0..self.len());
            out.states.push_from(&self.states, i);
            out.next_states.push_from(&self.next_states, i);
            out.rewards.push(self.rewards[i]);
            out.discounts.push(self.discounts[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_step(reward: f32, next: f32, end: bool) -> Transition {
        let js = |x: f32| JointState { robot: [x; 6], humans: Vec::new() };
        Transition {
            state: js(next - 1.0),
            action: next as u16,
            reward,
            next_state: js(next),
            terminated: end,
            truncated: false,
            dt: 0.5,
        }
    }

    #[test]
    fn n_step_sums_discounted_rewards_and_flushes_at_the_end() {
        let mut acc = NStep::new(3, 0.81);
        let mut got = Vec::new();
        for k in 1..=5 {
            acc.push(k - 1, one_step(k as f32, k as f32, k == 5), |s, t| got.push((s, t)));
        }
        // Starts 0, 1, 2 are full windows; 3 and 4 are cut by the end. γ^0.5 = 0.9.
        assert_eq!(got.iter().map(|(s, _)| *s).collect::<Vec<_>>(), vec![0, 1, 2, 3, 4]);
        let (_, t0) = &got[0];
        assert!((t0.reward - (1.0 + 0.9 * 2.0 + 0.81 * 3.0)).abs() < 1e-5);
        assert_eq!((t0.state.robot[0], t0.next_state.robot[0], t0.dt, t0.terminated), (0.0, 3.0, 1.5, false));
        let (_, t3) = &got[3];
        assert!((t3.reward - (4.0 + 0.9 * 5.0)).abs() < 1e-5);
        assert_eq!((t3.next_state.robot[0], t3.dt, t3.terminated), (5.0, 1.0, true));
        let mut one = NStep::new(1, 0.9);
        let mut n = 0;
        one.push(7, one_step(2.0, 1.0, false), |s, t| {
            assert_eq!((s, t), (7, one_step(2.0, 1.0, false)));
            n += 1;
        });
        assert_eq!(n, 1);
    }
    use rand::SeedableRng;

    fn transition(tag: f32, humans: usize) -> Transition {
        let state = JointState { robot: [tag; 6], humans: vec![[tag; 5]; humans] };
        Transition {
            state: state.clone(),
            action: 0,
            reward: tag,
            next_state: state,
            terminated: false,
            truncated: false,
            dt: 0.25,
        }
    }

    #[test]
    fn ring_overwrites_the_oldest_and_keeps_masks_right() {
        let mut m = ReplayMemory::new(3, 2);
        for k in 0..5 {
            m.push(&transition(k as f32, (k % 3) as usize), 0.99, true);
        }
        assert_eq!(m.len(), 3);
        assert_eq!(m.inserted(), 5);
        // Slots hold transitions 3, 4, 2.
        assert_eq!(m.rewards, vec![3.0, 4.0, 2.0]);
        assert_eq!(m.states.humans_in(0), 0);
        assert_eq!(m.states.humans_in(1), 1);
        assert_eq!(m.states.humans_in(2), 2);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut out = TransitionBatch::new(2);
        m.sample(64, &mut rng, &mut out);
        assert_eq!(out.len(), 64);
        assert!(out.rewards.iter().all(|r| [2.0, 3.0, 4.0].contains(r)));
    }

    #[test]
    fn discounts_follow_the_episode_flags() {
        let mut t = transition(0.0, 0);
        assert!((t.discount(0.99, true) - 0.99f32.powf(0.25)).abs() < 1e-7);
        t.truncated = true;
        assert_eq!(t.discount(0.99, true), 0.0);
        assert!(t.discount(0.99, false) > 0.0, "a truncation bootstraps when timeouts are not terminal");
        t.terminated = true;
        assert_eq!(t.discount(0.99, false), 0.0);
    }
}
