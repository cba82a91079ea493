//! PPO as the reference runs it (`rl/ppo/ppo.py`, `rl/networks/storage.py`): GAE(λ) returns
//! with timeouts treated as terminal (its `use_proper_time_limits` is off), advantages
//! normalised over the whole rollout, then `epochs` passes, each over minibatches of whole
//! environment sequences (the GRU is unrolled from the state each sequence began with), with
//! the clipped surrogate, the clipped value loss, an entropy bonus, gradient-norm clipping and
//! Adam.

use super::features::GraphObs;
use super::net::{entropy, log_prob, GraphBatch, IarlNet, ACTION_DIM};
use super::PpoConfig;
use candle_core::{backprop::GradStore, Device, Result, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// One environment's fixed-length stretch of experience under one policy version: what a
/// worker in rollout mode publishes.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// The GRU state before the first step (before that step's reset, if it starts an episode).
    pub hidden0: Vec<f32>,
    pub obs: Vec<GraphObs>,
    /// 1 where an episode begins at that step.
    pub starts: Vec<f32>,
    pub actions: Vec<[f32; ACTION_DIM]>,
    pub log_probs: Vec<f32>,
    pub values: Vec<f32>,
    pub rewards: Vec<f32>,
    /// The episode ended with that step (success, collision or timeout).
    pub dones: Vec<bool>,
    /// V of the observation after the last step (unused when that step ended an episode).
    pub bootstrap: f32,
    /// The policy version that acted.
    pub version: u64,
}

impl Segment {
    /// Steps held.
    pub fn len(&self) -> usize {
        self.obs.len()
    }

    /// Whether it holds no step.
    pub fn is_empty(&self) -> bool {
        self.obs.is_empty()
    }

    /// Checks that every per-step field has the same length and the values are finite.
    pub fn check(&self, rnn: usize) -> std::result::Result<(), String> {
        let t = self.obs.len();
        let lens = [self.starts.len(), self.actions.len(), self.log_probs.len(), self.values.len()];
        if lens.iter().chain([self.rewards.len(), self.dones.len()].iter()).any(|l| *l != t) {
            return Err(format!("a segment's fields differ in length (steps {t})"));
        }
        if self.hidden0.len() != rnn {
            return Err(format!("a segment's GRU state has {} values, expected {rnn}", self.hidden0.len()));
        }
        let finite = self.hidden0.iter().chain(&self.log_probs).chain(&self.values).chain(&self.rewards);
        if !finite.chain(self.actions.iter().flatten()).all(|v| v.is_finite()) || !self.bootstrap.is_finite() {
            return Err("a segment holds a non-finite value".into());
        }
        Ok(())
    }
}

/// GAE(λ): the advantages and returns (advantage + value) of one segment.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    bootstrap: f32,
    gamma: f64,
    lambda: f64,
) -> (Vec<f32>, Vec<f32>) {
    let t = rewards.len();
    let mut adv = vec![0.0f32; t];
    let mut running = 0.0f64;
    for i in (0..t).rev() {
        let next_value = if i + 1 < t { values[i + 1] } else { bootstrap } as f64;
        let go_on = if dones[i] { 0.0 } else { 1.0 };
        let delta = rewards[i] as f64 + gamma * next_value * go_on - values[i] as f64;
        running = delta + gamma * lambda * go_on * running;
        adv[i] = running as f32;
    }
    let returns = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, returns)
}

/// PPO's losses on one minibatch (all `[M]` tensors but `log_std`).
#[derive(Debug, Clone)]
pub struct Losses {
    /// value_coef · value − entropy_coef · entropy + policy: what is minimised.
    pub total: Tensor,
    /// −mean(min(ρ·A, clip(ρ, 1 ± ε)·A)).
    pub policy: Tensor,
    /// ½ · mean(max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²)).
    pub value: Tensor,
    pub entropy: Tensor,
}

/// The clipped surrogate and clipped value losses.
#[allow(
    clippy::too_many_arguments,
    reason = "the losses read six tensors of one minibatch and the config; a struct would only rename them"
)]
pub fn losses(
    new_log_probs: &Tensor,
    old_log_probs: &Tensor,
    advantages: &Tensor,
    new_values: &Tensor,
    old_values: &Tensor,
    returns: &Tensor,
    entropy: &Tensor,
    cfg: &PpoConfig,
) -> Result<Losses> {
    let ratio = (new_log_probs - old_log_probs)?.exp()?;
    let surr1 = (&ratio * advantages)?;
    let surr2 = (ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip)? * advantages)?;
    let policy = surr1.minimum(&surr2)?.mean_all()?.neg()?;
    let clipped = (old_values + (new_values - old_values)?.clamp(-cfg.clip, cfg.clip)?)?;
    let unclipped_sq = (new_values - returns)?.sqr()?;
    let clipped_sq = (clipped - returns)?.sqr()?;
    let value = (unclipped_sq.maximum(&clipped_sq)?.mean_all()? * 0.5)?;
    let total = ((&value * cfg.value_coef)? + &policy)?.sub(&(entropy * cfg.entropy_coef)?)?;
    Ok(Losses { total, policy, value, entropy: entropy.clone() })
}

/// Scales `grads` of `vars` so that their joint L2 norm is at most `max_norm`; returns the norm
/// before clipping (PyTorch's `clip_grad_norm_`).
pub fn clip_grad_norm(grads: &mut GradStore, vars: &[candle_core::Var], max_norm: f64) -> Result<f64> {
    let mut sq = 0.0f64;
    for v in vars {
        if let Some(g) = grads.get(v.as_tensor()) {
            sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
    }
    let norm = sq.sqrt();
    if norm > max_norm {
        let scale = max_norm / (norm + 1e-6);
        for v in vars {
            if let Some(g) = grads.remove(v.as_tensor()) {
                grads.insert(v.as_tensor(), (g * scale)?);
            }
        }
    }
    Ok(norm)
}

/// What one update did, averaged over its minibatch steps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    /// The gradient norm before clipping.
    pub grad_norm: f64,
    /// Share of samples whose ratio left [1 − ε, 1 + ε].
    pub clip_fraction: f64,
    /// Mean of old − new log-probability (an estimate of the KL divergence).
    pub approx_kl: f64,
    pub samples: usize,
}

/// The learner's side of PPO: the network, Adam, and the shuffling seed.
pub struct Ppo {
    pub net: IarlNet,
    cfg: PpoConfig,
    opt: AdamW,
    rng: ChaCha8Rng,
    device: Device,
}

impl Ppo {
    /// PPO on `net` with `cfg`; minibatch order is drawn from `seed`.
    pub fn new(net: IarlNet, cfg: PpoConfig, seed: u64, device: &Device) -> Result<Self> {
        let params =
            ParamsAdamW { lr: cfg.learning_rate, beta1: 0.9, beta2: 0.999, eps: cfg.adam_eps, weight_decay: 0.0 };
        let opt = AdamW::new(net.vars().all_vars(), params)?;
        Ok(Self { net, cfg, opt, rng: ChaCha8Rng::seed_from_u64(seed), device: device.clone() })
    }

    /// The configuration.
    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }

    /// One PPO update on `segments`, which must all be of the same length.
    pub fn update(&mut self, segments: &[Segment]) -> Result<UpdateStats> {
        self.update_observed(segments, &mut || {})
    }

    /// [`Self::update`], calling `after_minibatch` after every optimiser step (a long update
    /// can show it is alive).
    pub fn update_observed(&mut self, segments: &[Segment], after_minibatch: &mut dyn FnMut()) -> Result<UpdateStats> {
        let Some(first) = segments.first() else { return Ok(UpdateStats::default()) };
        let t = first.len();
        let rnn = self.net.config().rnn;
        for s in segments {
            if s.len() != t || t == 0 {
                return Err(candle_core::Error::Msg(format!("segments of {} and {t} steps in one update", s.len())));
            }
            s.check(rnn).map_err(candle_core::Error::Msg)?;
        }
        // Advantages, normalised over the whole rollout as the reference does.
        let (mut advs, mut rets) = (Vec::new(), Vec::new());
        for s in segments {
            let (a, r) = gae(&s.rewards, &s.values, &s.dones, s.bootstrap, self.cfg.gamma, self.cfg.gae_lambda);
            advs.push(a);
            rets.push(r);
        }
        let all: Vec<f64> = advs.iter().flatten().map(|a| *a as f64).collect();
        let mean = all.iter().sum::<f64>() / all.len() as f64;
        let std = (all.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (all.len().max(2) - 1) as f64).sqrt();
        for a in advs.iter_mut().flatten() {
            *a = ((*a as f64 - mean) / (std + 1e-5)) as f32;
        }
        let per_batch = segments.len().div_ceil(self.cfg.minibatches.max(1));
        let vars = self.net.vars().all_vars();
        let mut stats = UpdateStats::default();
        let mut steps = 0usize;
        let mut order: Vec<usize> = (0..segments.len()).collect();
        for _ in 0..self.cfg.epochs {
            order.shuffle(&mut self.rng);
            for chunk in order.chunks(per_batch) {
                let mb = self.minibatch(segments, &advs, &rets, chunk)?;
                let out = self.net.unroll(&mb.batch, &mb.hidden0, &mb.starts)?;
                let new_lp = log_prob(&out.mean, self.net.log_std(), &mb.actions)?;
                let ent = entropy(self.net.log_std())?;
                let l = losses(
                    &new_lp,
                    &mb.log_probs,
                    &mb.advantages,
                    &out.value,
                    &mb.values,
                    &mb.returns,
                    &ent,
                    &self.cfg,
                )?;
                let mut grads = l.total.backward()?;
                stats.grad_norm += clip_grad_norm(&mut grads, &vars, self.cfg.max_grad_norm)?;
                self.opt.step(&grads)?;
                let ratio = (&new_lp - &mb.log_probs)?.exp()?.to_vec1::<f32>()?;
                let clipped = ratio.iter().filter(|r| (**r as f64 - 1.0).abs() > self.cfg.clip).count();
                stats.clip_fraction += clipped as f64 / ratio.len() as f64;
                stats.approx_kl += (&mb.log_probs - &new_lp)?.mean_all()?.to_scalar::<f32>()? as f64;
                stats.policy_loss += l.policy.to_scalar::<f32>()? as f64;
                stats.value_loss += l.value.to_scalar::<f32>()? as f64;
                stats.entropy += l.entropy.to_scalar::<f32>()? as f64;
                steps += 1;
                after_minibatch();
            }
        }
        let n = steps.max(1) as f64;
        Ok(UpdateStats {
            policy_loss: stats.policy_loss / n,
            value_loss: stats.value_loss / n,
            entropy: stats.entropy / n,
            grad_norm: stats.grad_norm / n,
            clip_fraction: stats.clip_fraction / n,
            approx_kl: stats.approx_kl / n,
            samples: segments.len() * t,
        })
    }

    /// The time-major tensors of the segments `chunk` (row `t·N + n`).
    fn minibatch(
        &self,
        segments: &[Segment],
        advs: &[Vec<f32>],
        rets: &[Vec<f32>],
        chunk: &[usize],
    ) -> Result<Minibatch> {
        let (n, t) = (chunk.len(), segments[chunk[0]].len());
        let d = &self.device;
        let at = |f: &dyn Fn(&Segment, usize, usize) -> f32| -> Vec<f32> {
            (0..t).flat_map(|s| chunk.iter().map(move |&i| (i, s))).map(|(i, s)| f(&segments[i], i, s)).collect()
        };
        let obs: Vec<&GraphObs> =
            (0..t).flat_map(|s| chunk.iter().map(move |&i| (i, s))).map(|(i, s)| &segments[i].obs[s]).collect();
        let actions: Vec<f32> =
            (0..t).flat_map(|s| chunk.iter().map(move |&i| (i, s))).flat_map(|(i, s)| segments[i].actions[s]).collect();
        let hidden0: Vec<f32> = chunk.iter().flat_map(|&i| segments[i].hidden0.iter().copied()).collect();
        let rnn = self.net.config().rnn;
        // Slots past every observation's last readable one change nothing: leave them out.
        let slots = obs.iter().filter_map(|o| o.mask.iter().rposition(|m| *m != 0.0)).max().map_or(1, |i| i + 1);
        Ok(Minibatch {
            batch: GraphBatch::of_slots(&obs, slots, self.net.config(), d)?,
            hidden0: Tensor::from_vec(hidden0, (n, rnn), d)?,
            starts: Tensor::from_vec(at(&|g, _, s| g.starts[s]), (t, n), d)?,
            actions: Tensor::from_vec(actions, (t * n, ACTION_DIM), d)?,
            log_probs: Tensor::from_vec(at(&|g, _, s| g.log_probs[s]), t * n, d)?,
            values: Tensor::from_vec(at(&|g, _, s| g.values[s]), t * n, d)?,
            advantages: Tensor::from_vec(at(&|_, i, s| advs[i][s]), t * n, d)?,
            returns: Tensor::from_vec(at(&|_, i, s| rets[i][s]), t * n, d)?,
        })
    }
}

struct Minibatch {
    batch: GraphBatch,
    hidden0: Tensor,
    starts: Tensor,
    actions: Tensor,
    log_probs: Tensor,
    values: Tensor,
    advantages: Tensor,
    returns: Tensor,
}
