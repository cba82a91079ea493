//! IARL (Liu et al., ICRA 2023, "Intention Aware Robot Crowd Navigation with Attention-Based
//! Interaction Graph"; reference code Shuijing725/CrowdNav_Prediction_AttnGraph), the
//! paper's second learned baseline, on candle with autograd.
//!
//! - [`features`]: the reference's graph observation — a robot node (position, goal, radius,
//!   v_pref, heading, velocity) and one spatial edge per person within sensor range holding its
//!   current and 5 predicted relative positions. Prediction is constant velocity from the
//!   observed displacement, the reference's `const_vel` option (its GST predictor is not
//!   ported).
//! - [`net`]: masked multi-head human–human self-attention, robot–human attention, a GRU, and
//!   actor and critic heads with a diagonal Gaussian over a velocity command.
//! - [`reward`]: the reference's reward, with the penalty −20/2^(k+1) for entering a person's
//!   predicted position k steps ahead.
//! - [`ppo`]: GAE, the clipped surrogate, value clipping and gradient-norm clipping, with the
//!   reference's hyperparameters as defaults ([`PpoConfig`]).
//!
//! As the Social A* paper ran it (and as SARL*): the goal IARL is given is the A* local goal,
//! and a costmap check drops a command that would take it into a wall within
//! [`crate::sarl_star::COSTMAP_HORIZON_S`], rotating in place instead.

pub mod checkpoint;
pub mod features;
pub mod net;
pub mod policy;
pub mod ppo;
pub mod reward;
pub mod rollout;
pub mod train;
pub mod wire;

#[cfg(test)]
mod tests;

use serde::{Deserialize, Serialize};

/// `[cluster.learner] algorithm`: what the cluster trains. `ddqn` is Social A*'s and SARL*'s
/// value learning from a replay; `ppo` is IARL's on-policy learning from rollout segments.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    #[default]
    Ddqn,
    Ppo,
}

/// The network's widths and the observation's shape; the defaults are the reference's
/// (`arguments.py` and `selfAttn_srnn_temp_node.py`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IarlNetConfig {
    /// Person slots in the observation (reference: `sim.human_num` = 20).
    pub max_humans: usize,
    /// Predicted positions per person (reference: `sim.predict_steps` = 5).
    pub predict_steps: usize,
    /// People farther than this (m, centre to centre) are not observed (reference: 5).
    pub sensor_range: f64,
    /// Width of the human–human self-attention (reference: 512).
    pub self_attention: usize,
    /// Its heads (reference: 8).
    pub heads: usize,
    /// Robot–human attention width (reference: `attention_size` 64).
    pub attention: usize,
    /// GRU hidden width (reference: `human_node_rnn_size` 128).
    pub rnn: usize,
    /// Width of the robot and spatial features and of the actor and critic (reference: 256).
    pub hidden: usize,
    /// Embedding widths before the GRU (reference: `human_node_embedding_size` 64).
    pub embedding: usize,
}

impl Default for IarlNetConfig {
    fn default() -> Self {
        Self {
            max_humans: 20,
            predict_steps: 5,
            sensor_range: 5.0,
            self_attention: 512,
            heads: 8,
            attention: 64,
            rnn: 128,
            hidden: 256,
            embedding: 64,
        }
    }
}

impl IarlNetConfig {
    /// Width of one spatial edge: the current and every predicted relative position.
    pub fn edge_dim(&self) -> usize {
        2 * (self.predict_steps + 1)
    }

    /// Checks the widths; names the key that is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let widths = [
            ("max_humans", self.max_humans),
            ("self_attention", self.self_attention),
            ("heads", self.heads),
            ("attention", self.attention),
            ("rnn", self.rnn),
            ("hidden", self.hidden),
            ("embedding", self.embedding),
        ];
        for (name, w) in widths {
            if w == 0 || w > 4096 {
                return Err(format!("`iarl.network.{name}` must be in 1..=4096 (got {w})"));
            }
        }
        if self.predict_steps > 20 {
            return Err(format!("`iarl.network.predict_steps` must be at most 20 (got {})", self.predict_steps));
        }
        if self.self_attention % self.heads != 0 {
            return Err(format!(
                "`iarl.network.self_attention` ({}) must be a multiple of `heads` ({})",
                self.self_attention, self.heads
            ));
        }
        if !(self.sensor_range.is_finite() && self.sensor_range > 0.0) {
            return Err(format!("`iarl.network.sensor_range` must be > 0 (got {})", self.sensor_range));
        }
        Ok(())
    }
}

/// PPO's constants; the defaults are the reference's `arguments.py`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Adam's step size (reference: 4e-5).
    pub learning_rate: f64,
    /// Adam's ε (reference: 1e-5).
    pub adam_eps: f64,
    /// Ratio and value clipping (reference: 0.2).
    pub clip: f64,
    /// Passes over each rollout (reference: 5).
    pub epochs: usize,
    /// Minibatches per pass; each holds whole sequences of `envs / minibatches` environments
    /// (reference: 2).
    pub minibatches: usize,
    /// Steps per environment per rollout, the GRU's training sequence (reference: 30).
    pub steps: usize,
    /// Environments per rollout (reference: `num_processes` 16).
    pub envs: usize,
    /// Value loss weight (reference: 0.5).
    pub value_coef: f64,
    /// Entropy bonus weight (reference: 0.0).
    pub entropy_coef: f64,
    /// Discount per step (reference: 0.99, at 0.25 s steps).
    pub gamma: f64,
    /// GAE's λ (reference: 0.95).
    pub gae_lambda: f64,
    /// Gradient-norm clipping (reference: 0.5).
    pub max_grad_norm: f64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            learning_rate: 4e-5,
            adam_eps: 1e-5,
            clip: 0.2,
            epochs: 5,
            minibatches: 2,
            steps: 30,
            envs: 16,
            value_coef: 0.5,
            entropy_coef: 0.0,
            gamma: 0.99,
            gae_lambda: 0.95,
            max_grad_norm: 0.5,
        }
    }
}

impl PpoConfig {
    /// Checks the constants; names the key that is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let unit = |name: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("`iarl.ppo.{name}` must be in [0, 1] (got {v})"))
            }
        };
        unit("gamma", self.gamma)?;
        unit("gae_lambda", self.gae_lambda)?;
        unit("clip", self.clip)?;
        let positive =
            [("learning_rate", self.learning_rate), ("adam_eps", self.adam_eps), ("max_grad_norm", self.max_grad_norm)];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("`iarl.ppo.{name}` must be > 0 (got {v})"));
            }
        }
        for (name, v) in [("value_coef", self.value_coef), ("entropy_coef", self.entropy_coef)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("`iarl.ppo.{name}` must be ≥ 0 (got {v})"));
            }
        }
        for (name, v) in [("epochs", self.epochs), ("steps", self.steps), ("envs", self.envs)] {
            if v == 0 || v > 10_000 {
                return Err(format!("`iarl.ppo.{name}` must be in 1..=10000 (got {v})"));
            }
        }
        if self.minibatches == 0 || self.envs % self.minibatches != 0 {
            return Err(format!(
                "`iarl.ppo.minibatches` ({}) must divide `envs` ({}): a minibatch holds whole sequences",
                self.minibatches, self.envs
            ));
        }
        Ok(())
    }
}
