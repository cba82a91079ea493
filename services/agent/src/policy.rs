//! A learned policy: the value network scored through the one-step lookahead, ε-greedy while
//! training. It implements the simulator's [`Policy`] trait, so evaluation treats it like any
//! baseline. A network in SARL*'s layout also gets SARL*'s costmap check
//! ([`crate::sarl_star`]), and may score with the reward it was trained on
//! ([`ValuePolicy::set_lookahead_reward`]) rather than the evaluation environment's.

use crate::actions::{ActionConfig, ActionSet};
use crate::dqn::Network;
use crate::fastnet::{FastNet, Workspace};
use crate::features::FeatureLayout;
use crate::lookahead::{robot_of, Lookahead};
use crate::sarl_star;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use socialstar_sim::env::{stream_rng, Frame, Observation, RewardConfig, Stream, World};
use socialstar_sim::policy::Policy;
use socialstar_sim::robot::Action;
use socialstar_sim::scenario::Kinematics;

/// The value-based policy of Social A* (and of SARL*, by the network's layout). It scores with
/// [`FastNet`], the allocation-free CPU forward pass (the candle network is the reference it is
/// tested against).
pub struct ValuePolicy {
    name: String,
    net: FastNet,
    workspace: Workspace,
    actions: ActionConfig,
    sets: Vec<ActionSet>,
    lookahead: Lookahead,
    values: Vec<f32>,
    reward_scale: f64,
    /// The reward and γ the lookahead scores with instead of the world's (None: the world's).
    lookahead_reward: Option<(RewardConfig, f64)>,
    /// SARL*'s costmap check: how far ahead it looks (s); None for Social A*.
    costmap_horizon: Option<f64>,
    blocked: Vec<bool>,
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

    /// A policy named `name` over `net`, observing `slots` pedestrians. A SARL*-layout network
    /// gets the costmap check.
    pub fn new(name: &str, net: FastNet, actions: ActionConfig, slots: usize, reward_scale: f64) -> Self {
        let sets =
            vec![ActionSet::new(Kinematics::Unicycle, &actions), ActionSet::new(Kinematics::Holonomic, &actions)];
        let layout = net.layout();
        Self {
            name: name.to_string(),
            net,
            workspace: Workspace::new(),
            actions,
            sets,
            lookahead: Lookahead::with_layout(slots, layout),
            values: Vec::new(),
            reward_scale,
            lookahead_reward: None,
            costmap_horizon: (layout == FeatureLayout::SarlStar).then_some(sarl_star::COSTMAP_HORIZON_S),
            blocked: Vec::new(),
            epsilon: 0.0,
            rng: stream_rng(0, Stream::Exploration),
        }
    }

    /// Scores the lookahead with `reward` and discount γ = `gamma` (per second) instead of the
    /// world's: a model acts on the reward it was trained with, whatever the evaluation pays.
    pub fn set_lookahead_reward(&mut self, reward: RewardConfig, gamma: f64) {
        self.lookahead_reward = Some((reward, gamma));
    }

    /// The costmap check's horizon (s), if the policy has one (SARL*).
    pub fn costmap_horizon(&self) -> Option<f64> {
        self.costmap_horizon
    }

    /// Turns the costmap check on (`Some(horizon_s)`) or off.
    pub fn set_costmap_horizon(&mut self, horizon: Option<f64>) {
        self.costmap_horizon = horizon;
    }

    /// The feature layout of the network.
    pub fn layout(&self) -> FeatureLayout {
        self.net.layout()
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

    /// The scale the lookahead applies to rewards (the learner's `reward_scale`).
    pub fn reward_scale(&self) -> f64 {
        self.reward_scale
    }

    /// The per-step discount the lookahead scores with in `world`: the training γ's for a model
    /// that brings its own reward (SARL\*), else the world's.
    pub fn step_discount(&self, world: &World) -> f64 {
        self.lookahead_reward.as_ref().map_or_else(|| world.step_discount(), |(_, gamma)| gamma.powf(world.dt))
    }

    /// The lookahead of the last decision (rewards, outcomes, next states).
    pub fn last_lookahead(&self) -> &Lookahead {
        &self.lookahead
    }

    /// The chosen action's index and the action: random with probability ε, else the best
    /// lookahead score. A network failure falls back to the reward alone. With the costmap check
    /// (SARL*) neither choice takes a dropped action, and with every action dropped the robot
    /// rotates in place ([`sarl_star::escape`]).
    pub fn select(&mut self, obs: &Observation, world: &World) -> (usize, Action) {
        let set = match world.kinematics {
            Kinematics::Unicycle => &self.sets[0],
            Kinematics::Holonomic => &self.sets[1],
        };
        let (_, axis) = Frame::toward(obs.pos, obs.local_goal, obs.heading);
        if self.epsilon > 0.0 && self.rng.random_bool(self.epsilon.clamp(0.0, 1.0)) {
            let Some(h) = self.costmap_horizon else {
                let i = self.rng.random_range(0..set.len());
                return (i, set.action(i, obs.v_pref, axis));
            };
            sarl_star::costmap_mask(world, &robot_of(obs, world), set, axis, h, &mut self.blocked);
            let open = self.blocked.iter().filter(|b| !**b).count();
            if open == 0 {
                return sarl_star::escape(set, obs.v_pref, axis);
            }
            let k = self.rng.random_range(0..open);
            let i = (0..set.len()).filter(|&i| !self.blocked[i]).nth(k).unwrap_or(0);
            return (i, set.action(i, obs.v_pref, axis));
        }
        let (reward, discount) =
            (self.lookahead_reward.as_ref().map_or(world.reward, |(r, _)| *r), self.step_discount(world));
        self.lookahead.expand_with(obs, world, set, &reward, self.costmap_horizon);
        if self.lookahead.all_blocked() {
            return sarl_star::escape(set, obs.v_pref, axis);
        }
        if self.net.forward(&self.lookahead.batch, &mut self.workspace, &mut self.values).is_err() {
            self.values.clear();
            self.values.resize(set.len(), 0.0);
        }
        let i = self.lookahead.best(&self.values, self.reward_scale, discount);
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
