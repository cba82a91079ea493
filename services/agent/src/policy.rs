//! A learned policy: the value network scored through the one-step lookahead, ε-greedy while
//! training. It implements the simulator's [`Policy`] trait, so evaluation treats it like any
//! baseline. A network in SARL*'s layout also gets SARL*'s costmap check
//! ([`crate::sarl_star`]), and may score with the reward it was trained on
//! ([`ValuePolicy::set_lookahead_reward`]) rather than the evaluation environment's.

use crate::actions::{ActionConfig, ActionSet};
use crate::dqn::Network;
use crate::fastnet::{FastNet, FastNetError, Workspace};
use crate::features::FeatureLayout;
use crate::lookahead::{robot_of, Lookahead};
use crate::sarl_star;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use socialstar_sim::env::{stream_rng, Frame, Observation, Outcome, RewardConfig, Stream, World};
use socialstar_sim::policy::Policy;
use socialstar_sim::robot::{Action, Robot};
use socialstar_sim::scenario::Kinematics;

/// The decision-time search of a learned Social A* policy (`[agent.search]`; SARL* keeps its
/// one-step lookahead, as CrowdNav's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// How many of the best first actions (by Eq. 5's one-step score) are scored again two
    /// steps deep: R + γ·max over second actions of (R' + γV), the pedestrians carried on at
    /// constant velocity (0: Eq. 5 alone, as the paper). Training acts with Eq. 5; this is how
    /// the trained value is used at evaluation and deployment.
    pub width: usize,
}

impl SearchConfig {
    /// Checks the width; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.width > 256 {
            return Err(format!("`search.width` must be at most 256, got {}", self.width));
        }
        Ok(())
    }
}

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
    /// Random actions avoid those the one-step lookahead sees collide.
    pub safe_exploration: bool,
    /// How many of the best first actions a two-step search expands again (0: the one-step
    /// lookahead of Eq. 5 alone).
    search_width: usize,
    /// The second step's actions: the action sets thinned (2 speeds, 5 turns or 8 directions),
    /// since the search only needs to know how good the best continuation is.
    second_sets: Vec<ActionSet>,
    second: Lookahead,
    second_values: Vec<f32>,
    predicted: Observation,
    path_scratch: Vec<socialstar_sim::Vec2>,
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
    ) -> Result<Self, FastNetError> {
        Ok(Self::new(name, FastNet::from_network(network)?, actions, slots, reward_scale))
    }

    /// A policy named `name` over `net`, observing `slots` pedestrians. A SARL*-layout network
    /// gets the costmap check.
    pub fn new(name: &str, net: FastNet, actions: ActionConfig, slots: usize, reward_scale: f64) -> Self {
        let sets =
            vec![ActionSet::new(Kinematics::Unicycle, &actions), ActionSet::new(Kinematics::Holonomic, &actions)];
        let layout = net.layout();
        let coarse = ActionConfig { speeds: 2, directions: 8, turns: 5, ..actions.clone() };
        let second_sets =
            vec![ActionSet::new(Kinematics::Unicycle, &coarse), ActionSet::new(Kinematics::Holonomic, &coarse)];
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
            safe_exploration: false,
            search_width: 0,
            second_sets,
            second: Lookahead::with_layout(slots, layout),
            second_values: Vec::new(),
            predicted: Observation {
                pos: Default::default(),
                vel: Default::default(),
                heading: 0.0,
                radius: 0.0,
                v_pref: 0.0,
                goal: Default::default(),
                local_goal: Default::default(),
                d_g: 0.0,
                theta_gl: 0.0,
                time: 0.0,
                humans: Vec::new(),
            },
            path_scratch: Vec::new(),
            rng: stream_rng(0, Stream::Exploration),
        }
    }

    /// Scores the lookahead with `reward` and discount γ = `gamma` (per second) instead of the
    /// world's: a model acts on the reward it was trained with, whatever the evaluation pays.
    pub fn set_lookahead_reward(&mut self, reward: RewardConfig, gamma: f64) {
        self.lookahead_reward = Some((reward, gamma));
    }

    /// Turns the two-step search on (`width` > 0: the best `width` first actions by the one-step
    /// score are scored again as R + γ·max over second actions of (R' + γV)) or off (0).
    pub fn set_search_width(&mut self, width: usize) {
        self.search_width = width;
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
                if self.safe_exploration {
                    // The rewards alone tell which actions collide; no forward pass is needed.
                    let reward = self.lookahead_reward.as_ref().map_or(world.reward, |(r, _)| *r);
                    self.lookahead.expand_with(obs, world, set, &reward, None);
                    let outcomes = self.lookahead.outcomes();
                    let open = outcomes.iter().filter(|o| **o != Outcome::Collision).count();
                    if open > 0 {
                        let k = self.rng.random_range(0..open);
                        let i = (0..set.len()).filter(|&i| outcomes[i] != Outcome::Collision).nth(k).unwrap_or(0);
                        return (i, set.action(i, obs.v_pref, axis));
                    }
                }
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
        let mut i = self.lookahead.best(&self.values, self.reward_scale, discount);
        if self.search_width > 0 && self.lookahead.outcomes()[i] == Outcome::Running {
            // The action sets are lent out for the search, which needs `self` mutably.
            let sets = std::mem::take(&mut self.sets);
            let k = usize::from(world.kinematics == Kinematics::Holonomic);
            i = self.search_deeper(obs, world, &sets[k], &reward, discount).unwrap_or(i);
            self.sets = sets;
            let set = &self.sets[k];
            return (i, set.action(i, obs.v_pref, axis));
        }
        (i, set.action(i, obs.v_pref, axis))
    }

    /// The two-step search: the best `search_width` first actions by the one-step score, each
    /// rescored as R(J, a) + γ·max_a' [R(J', a') + γ V(J'')], with the pedestrians carried on at
    /// their observed velocities for the second step as for the first. `None` if no first
    /// action was worth a second look.
    fn search_deeper(
        &mut self,
        obs: &Observation,
        world: &World,
        set: &ActionSet,
        reward: &RewardConfig,
        discount: f64,
    ) -> Option<usize> {
        let (scale, dt) = (self.reward_scale, world.dt);
        let n = set.len();
        let k = usize::from(world.kinematics == Kinematics::Holonomic);
        let later = std::mem::take(&mut self.second_sets);
        let mut ranked: Vec<(f64, usize)> = (0..n)
            .filter(|&i| self.lookahead.outcomes()[i] == Outcome::Running)
            .map(|i| (self.lookahead.score_of(i, &self.values, scale, discount), i))
            .collect();
        ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
        ranked.truncate(self.search_width);
        let robot = crate::lookahead::robot_of(obs, world);
        let (_, axis) = Frame::toward(obs.pos, obs.local_goal, obs.heading);
        let mut best: Option<(f64, usize)> = None;
        for &(_, i) in &ranked {
            let m = robot.propagate(set.action(i, obs.v_pref, axis), dt);
            let moved = Robot { pos: m.pos, vel: m.vel, heading: m.heading, ..robot };
            let local_goal = world.field.local_goal(m.pos, world.lookahead, &mut self.path_scratch);
            let p = &mut self.predicted;
            p.set_robot(&moved, local_goal, world, obs.time + dt);
            p.humans.clear();
            p.humans.extend(obs.humans.iter().map(|h| socialstar_sim::env::HumanObs { pos: h.pos + h.vel * dt, ..*h }));
            self.second.expand_with(&self.predicted, world, &later[k], reward, None);
            if self.net.forward(&self.second.batch, &mut self.workspace, &mut self.second_values).is_err() {
                self.second_sets = later;
                return None;
            }
            let future = (0..later[k].len())
                .map(|j| self.second.score_of(j, &self.second_values, scale, discount))
                .fold(f64::NEG_INFINITY, f64::max);
            let score = self.lookahead.rewards()[i] * scale + discount * future;
            if best.is_none_or(|(b, _)| score > b) {
                best = Some((score, i));
            }
        }
        self.second_sets = later;
        best.map(|(_, i)| i)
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
