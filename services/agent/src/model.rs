//! The value network: SARL's attention architecture (CrowdNav `sarl.py`). Its input widths are
//! those of the configured [`FeatureLayout`]: Social A*'s state (6 robot features with v_pref,
//! 5 per pedestrian) or SARL*'s CrowdNav state (6 + 7).
//!
//! Per pedestrian, e_i = mlp1([s, o_i]) (11 or 13→150→100, ReLU) and f_i = mlp2(e_i) (100→100→50);
//! attention scores α_i = mlp_att([e_i, mean_j e_j]) (200→100→100→1) go through a softmax masked
//! to the real pedestrians; the head reads [s, Σ softmax(α)_i f_i] (56→150→100→100→1). With no
//! pedestrian the attended feature is 0, never NaN.

use crate::features::{FeatureLayout, StateBatch};
use candle_core::{DType, Device, Module, Result, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

/// Layer widths and the input layout. The defaults are SARL's widths on Social A*'s state.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// What the network reads (default `social_astar`; `sarl_star` for the SARL* baseline).
    /// Records written before the field existed are Social A*'s.
    pub layout: FeatureLayout,
    /// mlp1 hidden widths; the last is the embedding e_i (default [150, 100]).
    pub embed: Vec<usize>,
    /// mlp2 widths; the last is the feature f_i (default [100, 50]).
    pub feature: Vec<usize>,
    /// Attention MLP hidden widths before the score (default [100, 100]).
    pub attention: Vec<usize>,
    /// Head hidden widths before the value (default [150, 100, 100]).
    pub head: Vec<usize>,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            layout: FeatureLayout::SocialAStar,
            embed: vec![150, 100],
            feature: vec![100, 50],
            attention: vec![100, 100],
            head: vec![150, 100, 100],
        }
    }
}

impl NetworkConfig {
    /// Checks that every MLP has at least one layer and no zero width.
    pub fn validate(&self) -> std::result::Result<(), String> {
        for (name, w) in
            [("embed", &self.embed), ("feature", &self.feature), ("attention", &self.attention), ("head", &self.head)]
        {
            if w.is_empty() && name != "attention" && name != "head" {
                return Err(format!("`network.{name}` needs at least one layer"));
            }
            if w.iter().any(|x| *x == 0 || *x > 4096) {
                return Err(format!("`network.{name}` widths must be in 1..=4096"));
            }
        }
        Ok(())
    }
}

/// A stack of linear layers with ReLU between them (and after the last if `last_relu`).
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Linear>,
    last_relu: bool,
}

impl Mlp {
    fn new(input: usize, widths: &[usize], last_relu: bool, vb: VarBuilder) -> Result<Self> {
        let mut layers = Vec::with_capacity(widths.len());
        let mut width = input;
        for (i, &w) in widths.iter().enumerate() {
            layers.push(linear(width, w, vb.pp(i.to_string()))?);
            width = w;
        }
        Ok(Self { layers, last_relu })
    }

    /// The layers (weights [out, in], biases [out]).
    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }

    /// Whether a ReLU follows the last layer.
    pub fn last_relu(&self) -> bool {
        self.last_relu
    }
}

impl Module for Mlp {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut x = x.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(&x)?;
            if i + 1 < self.layers.len() || self.last_relu {
                x = x.relu()?;
            }
        }
        Ok(x)
    }
}

/// The SARL value network V(J).
#[derive(Debug, Clone)]
pub struct ValueNet {
    pub mlp1: Mlp,
    pub mlp2: Mlp,
    pub attention: Mlp,
    pub head: Mlp,
    layout: FeatureLayout,
    embed_dim: usize,
    feature_dim: usize,
}

impl ValueNet {
    /// Builds the network's variables under `vb` (names: mlp1.*, mlp2.*, attention.*, head.*).
    pub fn new(cfg: &NetworkConfig, vb: VarBuilder) -> Result<Self> {
        let embed_dim = *cfg.embed.last().unwrap_or(&1);
        let feature_dim = *cfg.feature.last().unwrap_or(&1);
        let mut att = cfg.attention.clone();
        att.push(1);
        let mut head = cfg.head.clone();
        head.push(1);
        let (rd, hd) = (cfg.layout.robot_dim(), cfg.layout.human_dim());
        Ok(Self {
            mlp1: Mlp::new(rd + hd, &cfg.embed, true, vb.pp("mlp1"))?,
            mlp2: Mlp::new(embed_dim, &cfg.feature, false, vb.pp("mlp2"))?,
            attention: Mlp::new(2 * embed_dim, &att, false, vb.pp("attention"))?,
            head: Mlp::new(rd + feature_dim, &head, false, vb.pp("head"))?,
            layout: cfg.layout,
            embed_dim,
            feature_dim,
        })
    }

    /// The input layout.
    pub fn layout(&self) -> FeatureLayout {
        self.layout
    }

    /// Width of the per-pedestrian embedding e_i.
    pub fn embed_dim(&self) -> usize {
        self.embed_dim
    }

    /// Width of the per-pedestrian feature f_i.
    pub fn feature_dim(&self) -> usize {
        self.feature_dim
    }

    /// V for every state of `batch`, shape [B]; the batch must be in the network's layout.
    pub fn values(&self, batch: &StateBatch, device: &Device) -> Result<Tensor> {
        if batch.layout() != self.layout {
            return Err(candle_core::Error::Msg(format!(
                "a {:?} state batch given to a {:?} network",
                batch.layout(),
                self.layout
            )));
        }
        let b = batch.len();
        let n = batch.slots();
        let robot = Tensor::from_slice(&batch.robot, (b, batch.robot_dim()), device)?;
        let humans = Tensor::from_slice(&batch.humans, (b, n, batch.human_dim()), device)?;
        let mask = Tensor::from_slice(&batch.mask, (b, n), device)?;
        self.forward(&robot, &humans, &mask)
    }

    /// V for robot features [B, d_r], pedestrian features [B, n, d_h] and mask [B, n]; shape [B].
    pub fn forward(&self, robot: &Tensor, humans: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (b, n, hd) = humans.dims3()?;
        let (_, rd) = robot.dims2()?;
        let attended = if n == 0 {
            Tensor::zeros((b, self.feature_dim), DType::F32, robot.device())?
        } else {
            let s = robot.unsqueeze(1)?.broadcast_as((b, n, rd))?;
            let x = Tensor::cat(&[&s, humans], 2)?.reshape((b * n, rd + hd))?;
            let e = self.mlp1.forward(&x)?; // [B·n, E]
            let f = self.mlp2.forward(&e)?.reshape((b, n, self.feature_dim))?;
            let e = e.reshape((b, n, self.embed_dim))?;
            let m = mask.unsqueeze(2)?; // [B, n, 1]
            let count = mask.sum_keepdim(1)?.clamp(1.0, f64::INFINITY)?; // [B, 1]
            let mean = e.broadcast_mul(&m)?.sum(1)?.broadcast_div(&count)?; // [B, E]
            let mean = mean.unsqueeze(1)?.broadcast_as((b, n, self.embed_dim))?;
            let att_in = Tensor::cat(&[&e, &mean], 2)?.reshape((b * n, 2 * self.embed_dim))?;
            let scores = self.attention.forward(&att_in)?.reshape((b, n))?;
            let weights = masked_softmax(&scores, mask)?; // [B, n]
            weights.unsqueeze(2)?.broadcast_mul(&f)?.sum(1)? // [B, F]
        };
        let joint = Tensor::cat(&[robot, &attended], 1)?;
        self.head.forward(&joint)?.squeeze(D::Minus1)
    }
}

/// Softmax over the last axis restricted to entries where `mask` is 1; all-zero weights for a
/// row with no entry (so an empty crowd attends to nothing instead of producing NaN).
pub fn masked_softmax(scores: &Tensor, mask: &Tensor) -> Result<Tensor> {
    // Push masked scores far down before the max so they never set it.
    let shifted = (scores.broadcast_mul(mask)? + ((mask - 1.0)? * 1e9)?)?;
    let max = shifted.max_keepdim(D::Minus1)?;
    let e = shifted.broadcast_sub(&max)?.exp()?.broadcast_mul(mask)?;
    // A row with anyone in it sums to ≥ 1 (its maximum contributes e⁰); an empty row sums to 0
    // and is divided by 1. Clamping instead of adding an epsilon keeps the gradient finite.
    let sum = e.sum_keepdim(D::Minus1)?.clamp(1.0, f64::INFINITY)?;
    e.broadcast_div(&sum)
}
