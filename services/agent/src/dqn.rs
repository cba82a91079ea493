//! The paper's "Double DQN" on a state-value function (Algorithm 1, Eq. 10–11). With V instead
//! of Q and no max in the target it is TD(0) on V with a target network, as CrowdNav trains SARL:
//! y = r (terminal) or r + γ^Δt V̂(J_{t+1}; θ⁻); loss (y − V(J_t; θ))²; θ⁻ ← θ every C updates.

use crate::model::{NetworkConfig, ValueNet};
use crate::replay::TransitionBatch;
use candle_core::{DType, Device, Result, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The TD loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// (y − V)², the paper's.
    #[default]
    Mse,
    /// Huber with δ = 1 (quadratic inside, linear outside), robust to rare large targets.
    Huber,
}

/// Learning constants (docs/model.md; Table 1 where it gives them). γ is the environment's
/// (`env.gamma`): one per-step discount γ^Δt serves the lookahead, the targets and the returns.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnConfig {
    /// Adam learning rate (Table 1: 1e-4).
    pub learning_rate: f64,
    /// Minibatch size (Table 1: 64).
    pub batch_size: usize,
    /// Replay capacity (Table 1: 50000).
    pub replay_capacity: usize,
    /// C: updates between target resets (5000, not in the paper).
    pub target_update: u64,
    pub loss: Loss,
    /// The learner sees r · reward_scale (not in the paper; ±1500 targets train slowly).
    pub reward_scale: f64,
    /// Whether a timeout ends the episode for the TD target (paper) or is a truncation that
    /// bootstraps.
    pub timeout_terminal: bool,
    /// Clip each gradient step's global norm (0 = off).
    pub grad_clip: f64,
    /// τ of a Polyak average of the online weights (θ̄ += τ(θ − θ̄) after each update), which
    /// validation and checkpoints use; 0 = off (they use θ). Not in the paper: the greedy
    /// lookahead decides on value differences of ~1 % that the last updates' noise can flip.
    pub polyak: f64,
    /// n of the n-step TD targets: each stored transition sums n rewards and bootstraps from
    /// the state n steps later (1 = the paper's TD(0)).
    pub n_step: usize,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-4,
            batch_size: 64,
            replay_capacity: 50_000,
            target_update: 5000,
            loss: Loss::Mse,
            reward_scale: 1.0,
            timeout_terminal: true,
            grad_clip: 0.0,
            polyak: 0.0,
            n_step: 1,
        }
    }
}

impl DqnConfig {
    /// Checks ranges; the message names the key.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(format!("`dqn.learning_rate` must be > 0, got {}", self.learning_rate));
        }
        if self.batch_size == 0 || self.batch_size > 65_536 {
            return Err(format!("`dqn.batch_size` must be in 1..=65536, got {}", self.batch_size));
        }
        if self.replay_capacity == 0 || self.replay_capacity > 50_000_000 {
            return Err(format!("`dqn.replay_capacity` must be in 1..=50000000, got {}", self.replay_capacity));
        }
        if self.target_update == 0 {
            return Err("`dqn.target_update` must be ≥ 1".into());
        }
        if !(self.reward_scale.is_finite() && self.reward_scale > 0.0) {
            return Err(format!("`dqn.reward_scale` must be > 0, got {}", self.reward_scale));
        }
        if !(self.grad_clip.is_finite() && self.grad_clip >= 0.0) {
            return Err(format!("`dqn.grad_clip` must be ≥ 0, got {}", self.grad_clip));
        }
        if !(1..=32).contains(&self.n_step) {
            return Err(format!("`dqn.n_step` must be in 1..=32, got {}", self.n_step));
        }
        if !(0.0..=1.0).contains(&self.polyak) {
            return Err(format!("`dqn.polyak` must be in [0, 1], got {}", self.polyak));
        }
        Ok(())
    }
}

/// A value network together with the variables that hold its weights.
pub struct Network {
    pub vars: VarMap,
    pub net: ValueNet,
}

impl Network {
    /// Fresh weights drawn from `seed`, as PyTorch initialises `nn.Linear` (weights and biases
    /// uniform in ±1/√fan_in). candle's CPU generator cannot be seeded, so we draw them ourselves:
    /// the same seed gives the same network.
    pub fn new(cfg: &NetworkConfig, device: &Device, seed: u64) -> Result<Self> {
        let vars = VarMap::new();
        let net = ValueNet::new(cfg, VarBuilder::from_varmap(&vars, DType::F32, device))?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut named: Vec<(String, Vec<usize>)> = {
            let data = vars.data().lock().map_err(|_| candle_core::Error::Msg("poisoned weights lock".into()))?;
            data.iter().map(|(k, v)| (k.clone(), v.dims().to_vec())).collect()
        };
        // A fixed order, so the draw does not depend on hash-map iteration.
        named.sort();
        let mut values = Vec::with_capacity(named.len());
        for (name, dims) in &named {
            // Weights are [out, in]; a bias [out] shares its layer's fan-in.
            let fan_in = if dims.len() == 2 {
                dims[1]
            } else {
                let weight = name.trim_end_matches("bias").to_string() + "weight";
                named.iter().find(|(n, _)| *n == weight).map_or(1, |(_, d)| d[1])
            };
            let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
            let count: usize = dims.iter().product();
            let data: Vec<f32> = (0..count).map(|_| rng.random_range(-bound..bound)).collect();
            values.push((name.clone(), Tensor::from_vec(data, dims.as_slice(), device)?));
        }
        vars.clone().set(values.iter().map(|(k, t)| (k, t)))?;
        Ok(Self { vars, net })
    }

    /// Copies every weight of `other` (same architecture) into this network.
    pub fn copy_from(&mut self, other: &Network) -> Result<()> {
        let src = other.vars.data().lock().map_err(|_| candle_core::Error::Msg("poisoned weights lock".into()))?;
        let tensors: Vec<(String, Tensor)> = src.iter().map(|(k, v)| (k.clone(), v.as_tensor().clone())).collect();
        drop(src);
        self.vars.set(tensors.iter().map(|(k, t)| (k, t)))
    }
}

/// Online and target networks with the optimiser: the learner's side of Algorithm 1.
pub struct Learner {
    pub cfg: DqnConfig,
    pub online: Network,
    pub target: Network,
    opt: AdamW,
    updates: u64,
    device: Device,
}

impl Learner {
    /// A learner with fresh weights; the target starts equal to the online network.
    pub fn new(net: &NetworkConfig, cfg: DqnConfig, device: &Device, seed: u64) -> Result<Self> {
        let online = Network::new(net, device, seed)?;
        let mut target = Network::new(net, device, seed)?;
        target.copy_from(&online)?;
        let params = ParamsAdamW { lr: cfg.learning_rate, weight_decay: 0.0, ..Default::default() };
        let opt = AdamW::new(online.vars.all_vars(), params)?;
        Ok(Self { cfg, online, target, opt, updates: 0, device: device.clone() })
    }

    /// Updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Sets the update counter (after loading a checkpoint).
    pub fn set_updates(&mut self, updates: u64) {
        self.updates = updates;
    }

    /// The TD targets y = r·scale + discount·V̂(J_{t+1}; θ⁻), shape [B].
    pub fn targets(&self, batch: &TransitionBatch) -> Result<Tensor> {
        let b = batch.len();
        let next = self.target.net.values(&batch.next_states, &self.device)?.detach();
        let r = Tensor::from_slice(&batch.rewards, b, &self.device)?;
        let d = Tensor::from_slice(&batch.discounts, b, &self.device)?;
        (r * self.cfg.reward_scale)? + (d * next)?
    }

    /// One gradient step on `batch`; returns the loss. Resets the target every C updates.
    pub fn update(&mut self, batch: &TransitionBatch) -> Result<f32> {
        let y = self.targets(batch)?;
        let v = self.online.net.values(&batch.states, &self.device)?;
        let diff = (v - y)?;
        let loss = match self.cfg.loss {
            Loss::Mse => diff.sqr()?.mean_all()?,
            Loss::Huber => {
                let a = diff.abs()?;
                let quad = a.clamp(0.0, 1.0)?;
                let lin = (&a - &quad)?;
                ((quad.sqr()? * 0.5)? + lin)?.mean_all()?
            }
        };
        let mut grads = loss.backward()?;
        if self.cfg.grad_clip > 0.0 {
            clip_grad_norm(&self.online.vars, &mut grads, self.cfg.grad_clip)?;
        }
        self.opt.step(&grads)?;
        self.updates += 1;
        if self.updates % self.cfg.target_update == 0 {
            self.sync_target()?;
        }
        loss.to_scalar::<f32>()
    }

    /// θ⁻ ← θ.
    pub fn sync_target(&mut self) -> Result<()> {
        let Self { online, target, .. } = self;
        target.copy_from(online)
    }
}

/// Scales all gradients so their global L2 norm is at most `max_norm`.
fn clip_grad_norm(vars: &VarMap, grads: &mut candle_core::backprop::GradStore, max_norm: f64) -> Result<()> {
    let all = vars.all_vars();
    let mut total = 0.0f64;
    for v in &all {
        if let Some(g) = grads.get(v.as_tensor()) {
            total += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
    }
    let norm = total.sqrt();
    if norm > max_norm && norm.is_finite() {
        let scale = max_norm / norm;
        for v in &all {
            if let Some(g) = grads.remove(v.as_tensor()) {
                grads.insert(v.as_tensor(), (g * scale)?);
            }
        }
    }
    Ok(())
}
