//! The learner on [`FastNet`]: the TD target from the target network, the loss and its
//! gradient at V, optional global-norm clipping, Adam, target resets and the Polyak average,
//! each as candle's [`Learner`] does it, so that the two learn the same weights to rounding.

use super::net::{FastNet, Workspace, HEAD};
use super::FastNetError;
use crate::dqn::{DqnConfig, Learner, Loss};
use crate::replay::TransitionBatch;

/// FastTrainer's learning constants (the subset of [`DqnConfig`] an update needs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainerConfig {
    /// Adam learning rate (β1 0.9, β2 0.999, ε 1e-8, no weight decay, as the candle learner).
    pub learning_rate: f64,
    pub loss: Loss,
    /// Global gradient-norm clip (0 = off).
    pub grad_clip: f64,
    /// The learner sees r · reward_scale.
    pub reward_scale: f64,
    /// Updates between target resets; 0 = only by [`FastTrainer::sync_target`].
    pub target_update: u64,
    /// τ of the Polyak average ([`FastTrainer::averaged`]); 0 = none.
    pub polyak: f64,
}

impl From<&DqnConfig> for TrainerConfig {
    fn from(c: &DqnConfig) -> Self {
        Self {
            learning_rate: c.learning_rate,
            loss: c.loss,
            grad_clip: c.grad_clip,
            reward_scale: c.reward_scale,
            target_update: c.target_update,
            polyak: c.polyak,
        }
    }
}

/// Everything a [`FastTrainer`] has learned, for a resume that goes on exactly where it stopped:
/// the online, target and averaged parameters (laid out as [`FastNet::params`]), Adam's
/// moments and step count, and the update count.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainerState {
    pub online: Vec<f32>,
    pub target: Vec<f32>,
    pub averaged: Option<Vec<f32>>,
    pub adam_m: Vec<f32>,
    pub adam_v: Vec<f32>,
    pub adam_steps: u64,
    pub updates: u64,
}

/// The learner on [`FastNet`]: online and target networks, Adam moments, and the buffers of one
/// update, equivalent to [`Learner::update`] (candle's AdamW with weight decay 0).
#[derive(Debug, Clone)]
pub struct FastTrainer {
    pub cfg: TrainerConfig,
    online: FastNet,
    target: FastNet,
    /// The Polyak average of `online` (when `cfg.polyak` > 0).
    averaged: Option<FastNet>,
    grads: Vec<f32>,
    m: Vec<f32>,
    v: Vec<f32>,
    adam_steps: u64,
    updates: u64,
    ws: Workspace,
    y: Vec<f32>,
    dv: Vec<f32>,
    /// |V(J) − y| per transition of the last batch (prioritized replay's new priorities).
    td: Vec<f32>,
}

impl FastTrainer {
    /// A trainer starting from `online`; the target starts equal to it, Adam from zero moments.
    pub fn new(online: FastNet, cfg: TrainerConfig) -> Self {
        let target = online.clone();
        Self::with_target(online, target, cfg)
    }

    fn with_target(online: FastNet, target: FastNet, cfg: TrainerConfig) -> Self {
        let n = online.params.len();
        let averaged = (cfg.polyak > 0.0).then(|| online.clone());
        Self {
            cfg,
            online,
            target,
            averaged,
            grads: vec![0.0; n],
            m: vec![0.0; n],
            v: vec![0.0; n],
            adam_steps: 0,
            updates: 0,
            ws: Workspace::new(),
            y: Vec::new(),
            dv: Vec::new(),
            td: Vec::new(),
        }
    }

    /// |TD error| of each transition of the last update's batch, before the step.
    pub fn td_errors(&self) -> &[f32] {
        &self.td
    }

    /// The weights, configuration and update count of a candle learner (Adam restarts from zero
    /// moments: candle's optimiser state is private).
    pub fn from_learner(learner: &Learner) -> Result<Self, FastNetError> {
        let online = FastNet::from_network(&learner.online)?;
        let target = FastNet::from_network(&learner.target)?;
        if online.layers != target.layers {
            return Err(FastNetError::Architecture("the learner's online and target networks"));
        }
        let mut t = Self::with_target(online, target, TrainerConfig::from(&learner.cfg));
        t.updates = learner.updates();
        Ok(t)
    }

    pub fn online(&self) -> &FastNet {
        &self.online
    }

    pub fn target(&self) -> &FastNet {
        &self.target
    }

    /// The weights to judge and keep: the Polyak average when it is on, else the online ones.
    pub fn averaged(&self) -> &FastNet {
        self.averaged.as_ref().unwrap_or(&self.online)
    }

    /// Replaces the online weights (same architecture), e.g. after loading a checkpoint; the
    /// average restarts from them.
    pub fn set_online(&mut self, net: &FastNet) -> Result<(), FastNetError> {
        if net.layers != self.online.layers {
            return Err(FastNetError::Architecture("the trainer's online network and the one given to set_online"));
        }
        self.online.copy_from(net);
        if let Some(avg) = self.averaged.as_mut() {
            avg.copy_from(net);
        }
        Ok(())
    }

    /// The gradients of the last [`Self::compute_gradients`] or [`Self::update`] (after
    /// clipping), laid out as [`FastNet::params`].
    pub fn grads(&self) -> &[f32] {
        &self.grads
    }

    /// Updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Sets the update counter (after loading a checkpoint).
    pub fn set_updates(&mut self, updates: u64) {
        self.updates = updates;
    }

    /// What this trainer has learned ([`Self::restore`] takes it back).
    pub fn state(&self) -> TrainerState {
        TrainerState {
            online: self.online.params.clone(),
            target: self.target.params.clone(),
            averaged: self.averaged.as_ref().map(|a| a.params.clone()),
            adam_m: self.m.clone(),
            adam_v: self.v.clone(),
            adam_steps: self.adam_steps,
            updates: self.updates,
        }
    }

    /// Takes back a [`Self::state`] of a trainer of the same architecture, after checking every
    /// length and value; on error nothing has changed. Without an average in `state` (it was
    /// saved with `polyak` 0) the average restarts from the online weights.
    pub fn restore(&mut self, state: TrainerState) -> Result<(), FastNetError> {
        let n = self.online.params.len();
        let parts = [
            ("online", Some(&state.online)),
            ("target", Some(&state.target)),
            ("averaged", state.averaged.as_ref()),
            ("adam_m", Some(&state.adam_m)),
            ("adam_v", Some(&state.adam_v)),
        ];
        for (part, values) in parts {
            let Some(values) = values else { continue };
            if values.len() != n {
                return Err(FastNetError::StateLength { part, expected: n, found: values.len() });
            }
            if !values.iter().all(|x| x.is_finite()) {
                return Err(FastNetError::NonFiniteState(part));
            }
        }
        self.online.params = state.online;
        self.target.params = state.target;
        if let Some(avg) = self.averaged.as_mut() {
            avg.params = state.averaged.unwrap_or_else(|| self.online.params.clone());
        }
        (self.m, self.v, self.adam_steps, self.updates) = (state.adam_m, state.adam_v, state.adam_steps, state.updates);
        Ok(())
    }

    /// θ⁻ ← θ.
    pub fn sync_target(&mut self) {
        self.target.copy_from(&self.online);
    }

    /// The loss on `batch` and its gradients (in [`Self::grads`]), without a step.
    pub fn compute_gradients(&mut self, batch: &TransitionBatch) -> Result<f32, FastNetError> {
        let b = batch.len();
        if b == 0 {
            return Err(FastNetError::EmptyBatch);
        }
        // Prioritized replay's weights may be absent (all 1), but not short.
        let weights = if batch.weights.is_empty() { b } else { batch.weights.len() };
        for (part, found) in [
            ("states", batch.states.len()),
            ("next_states", batch.next_states.len()),
            ("discounts", batch.discounts.len()),
            ("weights", weights),
        ] {
            if found != b {
                return Err(FastNetError::BatchPart { part, expected: b, found });
            }
        }
        // y = r·scale + discount·V̂(J'), in candle's f32 operation order.
        self.target.forward(&batch.next_states, &mut self.ws, &mut self.y)?;
        let scale = self.cfg.reward_scale as f32;
        for ((y, r), d) in self.y.iter_mut().zip(&batch.rewards).zip(&batch.discounts) {
            *y = r * scale + d * *y;
        }
        self.online.forward_keep(&batch.states, &mut self.ws)?;
        let v = &self.ws.head[self.online.layers[HEAD].len() - 1][..b];
        let inv = (1.0 / b as f64) as f32;
        self.dv.clear();
        self.td.clear();
        let mut loss = 0.0f64;
        for (k, (v, y)) in v.iter().zip(&self.y).enumerate() {
            let diff = v - y;
            let (l, d) = match self.cfg.loss {
                Loss::Mse => (diff * diff, diff * inv * 2.0),
                Loss::Huber => {
                    let a = diff.abs();
                    let q = a.min(1.0);
                    (0.5 * q * q + (a - q), diff.clamp(-1.0, 1.0) * inv)
                }
            };
            // Prioritized replay scales each term by its importance weight.
            let w = batch.weights.get(k).copied().unwrap_or(1.0);
            loss += (w * l) as f64;
            self.dv.push(w * d);
            self.td.push(diff.abs());
        }
        self.online.backward(&batch.states, &mut self.ws, &self.dv, &mut self.grads);
        Ok((loss / b as f64) as f32)
    }

    /// One gradient step on `batch` (target forward, online forward and backward, optional
    /// clip, Adam); returns the loss. Resets the target every `cfg.target_update` updates.
    pub fn update(&mut self, batch: &TransitionBatch) -> Result<f32, FastNetError> {
        let loss = self.compute_gradients(batch)?;
        let norm = self.grads.iter().map(|g| (*g as f64) * (*g as f64)).sum::<f64>().sqrt();
        // One inf or NaN would reach every weight through Adam, for good: refuse the step.
        if !(loss.is_finite() && norm.is_finite()) {
            return Err(FastNetError::NonFinite { loss, grad_norm: norm, updates: self.updates });
        }
        if self.cfg.grad_clip > 0.0 && norm > self.cfg.grad_clip {
            let s = (self.cfg.grad_clip / norm) as f32;
            self.grads.iter_mut().for_each(|g| *g *= s);
        }
        self.adam_step();
        if let Some(avg) = self.averaged.as_mut() {
            let tau = self.cfg.polyak as f32;
            avg.params.iter_mut().zip(&self.online.params).for_each(|(a, t)| *a += tau * (t - *a));
        }
        self.updates += 1;
        if self.cfg.target_update > 0 && self.updates % self.cfg.target_update == 0 {
            self.sync_target();
        }
        Ok(loss)
    }

    /// candle_nn::AdamW::step with weight_decay 0, operation for operation in f32 (its scalar
    /// constants are f64 cast to f32, bias corrections from f64 powi).
    fn adam_step(&mut self) {
        const B1: f64 = 0.9;
        const B2: f64 = 0.999;
        const EPS: f64 = 1e-8;
        self.adam_steps += 1;
        let t = self.adam_steps.min(i32::MAX as u64) as i32;
        let scale_m = (1.0 / (1.0 - B1.powi(t))) as f32;
        let scale_v = (1.0 / (1.0 - B2.powi(t))) as f32;
        let (b1, nb1, b2, nb2) = (B1 as f32, (1.0 - B1) as f32, B2 as f32, (1.0 - B2) as f32);
        let (eps, lr) = (EPS as f32, self.cfg.learning_rate as f32);
        let it = self.online.params.iter_mut().zip(&self.grads).zip(self.m.iter_mut().zip(self.v.iter_mut()));
        for ((theta, g), (m, v)) in it {
            *m = *m * b1 + g * nb1;
            *v = *v * b2 + (g * g) * nb2;
            let m_hat = *m * scale_m;
            let v_hat = *v * scale_v;
            *theta -= (m_hat / (v_hat.sqrt() + eps)) * lr;
        }
    }
}
