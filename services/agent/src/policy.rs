//! A learned policy: the value network scored through the one-step lookahead, ε-greedy while
//! training. It implements the simulator's [`Policy`] trait, so evaluation treats it like any
//! baseline.

use crate::actions::{ActionConfig, ActionSet};
use crate::dqn::Network;
use crate::fastnet::{FastNet, Workspace};
use crate::lookahead::Lookahead;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use socialstar_sim::env::{stream_rng, Frame, Observation, Stream, World};
use socialstar_sim::policy::Policy;
use socialstar_sim::robot::Action;
use socialstar_sim::scenario::Kinematics;

/// The value-based policy of Social A*. It scores with [`FastNet`], the allocation-free CPU
/// forward pass (the candle network is the reference it is tested against).
pub struct ValuePolicy {
    name: String,
    net: FastNet,
    workspace: Workspace,
    actions: ActionConfig,
    sets: Vec<ActionSet>,
    lookahead: Lookahead,
    values: Vec<f32>,
    reward_scale: f64,
    /// Probability of a random action.
    pub epsilon: f64,
    rng: ChaCha8Rng,
}

impl ValuePolicy {
    /// A policy named `name` with the weights of `network`, observing `slots` pedestrians.
    pub fn from_network(
        name: &str,
        network: &Network,
        actions: ActionConfig,
        slots: usize,
        reward_scale: f64,
    ) -> candle_core::Result<Self> {
        Ok(Self::new(name, FastNet::from_network(network)?, actions, slots, reward_scale))
    }

    /// A policy named `name` over `net`, observing `slots` pedestrians.
    pub fn new(name: &str, net: FastNet, actions: ActionConfig, slots: usize, reward_scale: f64) -> Self {
        let sets =
            vec![ActionSet::new(Kinematics::Unicycle, &actions), ActionSet::new(Kinematics::Holonomic, &actions)];
        Self {
            name: name.to_string(),
            net,
            workspace: Workspace::new(),
            actions,
            sets,
            lookahead: Lookahead::new(slots),
            values: Vec::new(),
            reward_scale,
            epsilon: 0.0,
            rng: stream_rng(0, Stream::Exploration),
        }
    }

    /// The weights the policy acts with.
    pub fn net(&self) -> &FastNet {
        &self.net
    }

    /// Replaces the weights (same architecture; no allocation).
    pub fn set_weights(&mut self, net: &FastNet) {
        self.net.copy_from(net);
    }

    /// V of every state of `batch` (empty on a malformed batch).
    pub fn values(&mut self, batch: &crate::features::StateBatch) -> Vec<f32> {
        let mut out = Vec::new();
        if self.net.forward(batch, &mut self.workspace, &mut out).is_err() {
            out.clear();
        }
        out
    }

    /// The action configuration.
    pub fn action_config(&self) -> &ActionConfig {
        &self.actions
    }

    /// The action set for `kinematics`.
    pub fn action_set(&self, kinematics: Kinematics) -> &ActionSet {
        match kinematics {
            Kinematics::Unicycle => &self.sets[0],
            Kinematics::Holonomic => &self.sets[1],
        }
    }

    /// The lookahead of the last decision (rewards, outcomes, next states).
    pub fn last_lookahead(&self) -> &Lookahead {
        &self.lookahead
    }

    /// The chosen action's index and the action: random with probability ε, else the best
    /// lookahead score. A network failure falls back to the reward alone.
    pub fn select(&mut self, obs: &Observation, world: &World) -> (usize, Action) {
        let set = match world.kinematics {
            Kinematics::Unicycle => &self.sets[0],
            Kinematics::Holonomic => &self.sets[1],
        };
        let (_, axis) = Frame::toward(obs.pos, obs.local_goal, obs.heading);
        if self.epsilon > 0.0 && self.rng.random_bool(self.epsilon.clamp(0.0, 1.0)) {
            let i = self.rng.random_range(0..set.len());
            return (i, set.action(i, obs.v_pref, axis));
        }
        self.lookahead.expand(obs, world, set);
        if self.net.forward(&self.lookahead.batch, &mut self.workspace, &mut self.values).is_err() {
            self.values.clear();
            self.values.resize(set.len(), 0.0);
        }
        let i = self.lookahead.best(&self.values, self.reward_scale, world.step_discount());
        (i, set.action(i, obs.v_pref, axis))
    }
}

impl Policy for ValuePolicy {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self, seed: u64, _world: &World) {
        self.rng = stream_rng(seed, Stream::Exploration);
    }

    fn act(&mut self, obs: &Observation, world: &World) -> Action {
        self.select(obs, world).1
    }
}
