//! IARL's network (the reference's `selfAttn_merge_SRNN` with a `DiagGaussian` head), layer by
//! layer:
//!
//! 1. robot: `[node, temporal edge]` (9) → Linear → ReLU (256);
//! 2. human–human self-attention over the spatial edges: Linear → ReLU → Linear → ReLU (12 →
//!    128 → 512), q/k/v Linear, then an 8-head attention (its own in- and out-projections)
//!    whose keys are masked to the observed people; → Linear → ReLU (256);
//! 3. robot–human attention: dot products of the embedded robot feature with each embedded
//!    person (64), scaled by `max_humans / √64`, a softmax masked to the observed people,
//!    weighting the people's 256-wide features;
//! 4. a GRU (128) over `[ReLU(Linear(robot)), ReLU(Linear(attended))]` (64 + 64), reset at
//!    episode starts, then Linear (256);
//! 5. actor and critic: Linear → tanh → Linear → tanh each (256); the value is a Linear of the
//!    critic's, the Gaussian's mean a Linear of the actor's, its log-std a free parameter.
//!
//! Everything before the GRU depends only on the observation, so training runs it once over
//! a whole `[T, N]` rollout and loops only the GRU over time.

use super::features::{GraphObs, ROBOT_DIM};
use super::IarlNetConfig;
use crate::model::masked_softmax;
use candle_core::{DType, Device, Module, Result, Tensor, D};
use candle_nn::rnn::{GRUConfig, GRUState, GRU, RNN};
use candle_nn::{linear, Linear, VarBuilder, VarMap};

/// Width of the velocity command the Gaussian is over.
pub const ACTION_DIM: usize = 2;

/// A batch of graph observations as tensors: robot `[M, 9]`, edges `[M, H, E]`, mask `[M, H]`.
#[derive(Debug, Clone)]
pub struct GraphBatch {
    pub robot: Tensor,
    pub edges: Tensor,
    pub mask: Tensor,
}

impl GraphBatch {
    /// Stacks `obs` (all built with the same configuration) in order.
    pub fn of(obs: &[&GraphObs], cfg: &IarlNetConfig, device: &Device) -> Result<Self> {
        Self::of_slots(obs, cfg.max_humans, cfg, device)
    }

    /// As [`Self::of`] with only the first `slots` person slots of each observation. Slots
    /// past every observation's last readable one change nothing (padding is never a key, and
    /// the attention's scale is `max_humans`, not the slots given), so a decision need not pay
    /// for them.
    pub fn of_slots(obs: &[&GraphObs], slots: usize, cfg: &IarlNetConfig, device: &Device) -> Result<Self> {
        let (m, h, e) = (obs.len(), slots.min(cfg.max_humans), cfg.edge_dim());
        let mut robot = Vec::with_capacity(m * ROBOT_DIM);
        let mut edges = Vec::with_capacity(m * h * e);
        let mut mask = Vec::with_capacity(m * h);
        for o in obs {
            let full = cfg.max_humans;
            if o.robot.len() != ROBOT_DIM || o.edges.len() != full * e || o.mask.len() != full {
                return Err(candle_core::Error::Msg(format!(
                    "a graph observation of {} / {} / {} values, expected {ROBOT_DIM} / {} / {full}",
                    o.robot.len(),
                    o.edges.len(),
                    o.mask.len(),
                    full * e
                )));
            }
            robot.extend_from_slice(&o.robot);
            edges.extend_from_slice(&o.edges[..h * e]);
            mask.extend_from_slice(&o.mask[..h]);
        }
        Ok(Self {
            robot: Tensor::from_vec(robot, (m, ROBOT_DIM), device)?,
            edges: Tensor::from_vec(edges, (m, h, e), device)?,
            mask: Tensor::from_vec(mask, (m, h), device)?,
        })
    }
}

/// What one pass gives: value `[M]`, the Gaussian's mean `[M, 2]`, and the GRU's new state.
#[derive(Debug, Clone)]
pub struct Output {
    pub value: Tensor,
    pub mean: Tensor,
    pub hidden: Tensor,
}

/// The IARL actor-critic.
pub struct IarlNet {
    cfg: IarlNetConfig,
    vars: VarMap,
    robot_linear: Linear,
    edge_embed: [Linear; 2],
    qkv: [Linear; 3],
    in_proj: [Linear; 3],
    out_proj: Linear,
    spatial_linear: Linear,
    robot_attention: Linear,
    spatial_attention: Linear,
    robot_encoder: Linear,
    attended_encoder: Linear,
    gru: GRU,
    output_linear: Linear,
    actor: [Linear; 2],
    critic: [Linear; 2],
    value_head: Linear,
    mean_head: Linear,
    log_std: Tensor,
}

impl IarlNet {
    /// A freshly initialised network (candle's default initialisation; the reference uses
    /// orthogonal initialisation for some layers, which candle does not offer).
    pub fn new(cfg: &IarlNetConfig, device: &Device) -> Result<Self> {
        Self::with_dtype(cfg, DType::F32, device)
    }

    /// As [`Self::new`] in `dtype` (F64 lets the gradient tests compare with finite differences).
    pub fn with_dtype(cfg: &IarlNetConfig, dtype: DType, device: &Device) -> Result<Self> {
        let vars = VarMap::new();
        let vb = VarBuilder::from_varmap(&vars, dtype, device);
        let (sa, hid, att, emb) = (cfg.self_attention, cfg.hidden, cfg.attention, cfg.embedding);
        let lin = |i: usize, o: usize, name: &str| linear(i, o, vb.pp(name));
        // The var map's tensor shares the variable's id, so gradients reach it.
        let log_std = vars.get((ACTION_DIM,), "log_std", candle_nn::Init::Const(0.0), dtype, device)?;
        Ok(Self {
            robot_linear: lin(ROBOT_DIM, hid, "robot_linear")?,
            edge_embed: [lin(cfg.edge_dim(), 128, "edge_embed.0")?, lin(128, sa, "edge_embed.1")?],
            qkv: [lin(sa, sa, "q")?, lin(sa, sa, "k")?, lin(sa, sa, "v")?],
            in_proj: [lin(sa, sa, "mha.in_q")?, lin(sa, sa, "mha.in_k")?, lin(sa, sa, "mha.in_v")?],
            out_proj: lin(sa, sa, "mha.out")?,
            spatial_linear: lin(sa, hid, "spatial_linear")?,
            robot_attention: lin(hid, att, "robot_attention")?,
            spatial_attention: lin(hid, att, "spatial_attention")?,
            robot_encoder: lin(hid, emb, "robot_encoder")?,
            attended_encoder: lin(hid, emb, "attended_encoder")?,
            gru: candle_nn::rnn::gru(2 * emb, cfg.rnn, GRUConfig::default(), vb.pp("gru"))?,
            output_linear: lin(cfg.rnn, hid, "output_linear")?,
            actor: [lin(hid, hid, "actor.0")?, lin(hid, hid, "actor.1")?],
            critic: [lin(hid, hid, "critic.0")?, lin(hid, hid, "critic.1")?],
            value_head: lin(hid, 1, "value")?,
            mean_head: lin(hid, ACTION_DIM, "mean")?,
            log_std,
            cfg: cfg.clone(),
            vars,
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &IarlNetConfig {
        &self.cfg
    }

    /// Every trainable variable (for the optimiser and checkpoints).
    pub fn vars(&self) -> &VarMap {
        &self.vars
    }

    /// The Gaussian's log standard deviation `[2]`.
    pub fn log_std(&self) -> &Tensor {
        &self.log_std
    }

    /// A zero GRU state for `n` streams.
    pub fn zero_hidden(&self, n: usize, device: &Device) -> Result<Tensor> {
        Tensor::zeros((n, self.cfg.rnn), self.log_std.dtype(), device)
    }

    /// Everything before the GRU: `[M, 2·embedding]`, and the robot–human attention weights
    /// `[M, H]` (for inspection).
    pub fn encode(&self, batch: &GraphBatch) -> Result<(Tensor, Tensor)> {
        let (m, h, _) = batch.edges.dims3()?;
        let robot = self.robot_linear.forward(&batch.robot)?.relu()?; // [M, hid]
        let spatial = self.self_attention(&batch.edges, &batch.mask)?; // [M, H, sa]
        let spatial = self.spatial_linear.forward(&spatial)?.relu()?; // [M, H, hid]
                                                                      // Robot–human attention, the reference's EdgeAttention_M with one head.
        let r = self.robot_attention.forward(&robot)?.unsqueeze(1)?; // [M, 1, att]
        let s = self.spatial_attention.forward(&spatial)?; // [M, H, att]
        let temperature = self.cfg.max_humans as f64 / (self.cfg.attention as f64).sqrt();
        let scores = (s.broadcast_mul(&r)?.sum(D::Minus1)? * temperature)?; // [M, H]
        let weights = masked_softmax(&scores, &batch.mask)?;
        let attended = weights.unsqueeze(2)?.broadcast_mul(&spatial)?.sum(1)?; // [M, hid]
        let x = Tensor::cat(
            &[&self.robot_encoder.forward(&robot)?.relu()?, &self.attended_encoder.forward(&attended)?.relu()?],
            1,
        )?;
        debug_assert_eq!(weights.dims(), &[m, h]);
        Ok((x, weights))
    }

    /// Masked multi-head self-attention over the people: `[M, H, E]` → `[M, H, sa]`. A padded
    /// slot is never a key, so what it holds cannot change any output row of a real person.
    fn self_attention(&self, edges: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (m, h, _) = edges.dims3()?;
        let (sa, heads) = (self.cfg.self_attention, self.cfg.heads);
        let hd = sa / heads;
        let x = self.edge_embed[1].forward(&self.edge_embed[0].forward(edges)?.relu()?)?.relu()?;
        let split = |i: usize| -> Result<Tensor> {
            let t = self.in_proj[i].forward(&self.qkv[i].forward(&x)?)?; // [M, H, sa]
            t.reshape((m, h, heads, hd))?.transpose(1, 2)?.contiguous() // [M, heads, H, hd]
        };
        let (q, k, v) = (split(0)?, split(1)?, split(2)?);
        let scores = (q.matmul(&k.transpose(2, 3)?.contiguous()?)? / (hd as f64).sqrt())?; // [M, heads, H, H]
        let key_mask = mask.reshape((m, 1, 1, h))?.broadcast_as((m, heads, h, h))?.contiguous()?;
        let weights = masked_softmax(&scores, &key_mask)?;
        let z = weights.matmul(&v)?.transpose(1, 2)?.reshape((m, h, sa))?; // [M, H, sa]
        self.out_proj.forward(&z)
    }

    /// The heads on the GRU's output `[M, rnn]`: value `[M]` and mean `[M, 2]`.
    fn heads(&self, hidden: &Tensor) -> Result<(Tensor, Tensor)> {
        let x = self.output_linear.forward(hidden)?;
        let critic = self.critic[1].forward(&self.critic[0].forward(&x)?.tanh()?)?.tanh()?;
        let actor = self.actor[1].forward(&self.actor[0].forward(&x)?.tanh()?)?.tanh()?;
        Ok((self.value_head.forward(&critic)?.squeeze(D::Minus1)?, self.mean_head.forward(&actor)?))
    }

    /// One decision for `B` streams: `hidden` `[B, rnn]` is each stream's GRU state, `starts`
    /// `[B]` is 1 where an episode begins (its state is reset to zero first).
    pub fn step(&self, batch: &GraphBatch, hidden: &Tensor, starts: &Tensor) -> Result<Output> {
        let (x, _) = self.encode(batch)?;
        let keep = starts.affine(-1.0, 1.0)?.unsqueeze(1)?;
        let h = self.gru.step(&x, &GRUState { h: hidden.broadcast_mul(&keep)? })?.h;
        let (value, mean) = self.heads(&h)?;
        Ok(Output { value, mean, hidden: h })
    }

    /// A whole rollout of `T` steps of `N` streams, time-major (row `t·N + n`), from the GRU
    /// states `hidden0` `[N, rnn]` at its start, with `starts` `[T, N]` as in [`Self::step`]:
    /// values `[T·N]` and means `[T·N, 2]`, with gradients.
    pub fn unroll(&self, batch: &GraphBatch, hidden0: &Tensor, starts: &Tensor) -> Result<Output> {
        let (t, n) = starts.dims2()?;
        let (x, _) = self.encode(batch)?; // [T·N, 2·emb]
        let mut h = hidden0.clone();
        let mut outs = Vec::with_capacity(t);
        for step in 0..t {
            let keep = starts.get(step)?.affine(-1.0, 1.0)?.unsqueeze(1)?;
            let xt = x.narrow(0, step * n, n)?;
            h = self.gru.step(&xt, &GRUState { h: h.broadcast_mul(&keep)? })?.h;
            outs.push(h.clone());
        }
        let all = Tensor::cat(&outs, 0)?;
        let (value, mean) = self.heads(&all)?;
        Ok(Output { value, mean, hidden: h })
    }
}

/// log π(a) of a diagonal Gaussian, summed over the action's dimensions: `[M]`.
pub fn log_prob(mean: &Tensor, log_std: &Tensor, actions: &Tensor) -> Result<Tensor> {
    let var = (log_std * 2.0)?.exp()?; // [2]
    let sq = actions.sub(mean)?.sqr()?.broadcast_div(&(var * 2.0)?)?;
    let per_dim = sq.neg()?.broadcast_sub(log_std)? - 0.5 * (2.0 * std::f64::consts::PI).ln();
    per_dim?.sum(D::Minus1)
}

/// The diagonal Gaussian's entropy (it does not depend on the mean): a scalar.
pub fn entropy(log_std: &Tensor) -> Result<Tensor> {
    (log_std + 0.5 * (1.0 + (2.0 * std::f64::consts::PI).ln()))?.sum_all()
}
