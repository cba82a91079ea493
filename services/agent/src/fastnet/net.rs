//! The network on flat buffers: [`FastNet`] (every weight and bias in one `Vec<f32>`, with the
//! index of each layer), the scratch [`Workspace`] that a forward leaves for the backward pass,
//! and the forward pass itself.

use super::kernels::{add_state_rows, bias_act, gemm, grow, state_sums, View};
use super::FastNetError;
use crate::dqn::Network;
use crate::features::{FeatureLayout, StateBatch};
use candle_core::Tensor;
use std::ops::Range;

/// Indices into [`FastNet::layers`], in the order and with the names of [`crate::model::ValueNet`].
pub(super) const MLP1: usize = 0;
pub(super) const MLP2: usize = 1;
pub(super) const ATT: usize = 2;
pub(super) const HEAD: usize = 3;
pub(super) const MLP_NAMES: [&str; 4] = ["mlp1", "mlp2", "attention", "head"];

/// One linear layer inside the flat parameter buffer: W [out, in] row-major at `w` (candle's
/// layout; sgemm packs its operands, so a transposed copy measured no faster), bias [out] at `b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Layer {
    pub(super) w: usize,
    pub(super) b: usize,
    pub(super) out: usize,
    pub(super) inp: usize,
}

impl Layer {
    /// Wᵀ restricted to input columns `c0..`, as the right operand [in − c0, out] of x·Wᵀ.
    pub(super) fn wt<'a>(&self, p: &'a [f32], c0: usize) -> View<'a> {
        View { d: &p[self.w + c0..self.w + self.out * self.inp], rs: 1, cs: self.inp }
    }

    /// W restricted to input columns `c0..`, as the right operand [out, in − c0] of dy·W.
    pub(super) fn w<'a>(&self, p: &'a [f32], c0: usize) -> View<'a> {
        View { d: &p[self.w + c0..self.w + self.out * self.inp], rs: self.inp, cs: 1 }
    }

    pub(super) fn bias<'a>(&self, p: &'a [f32]) -> &'a [f32] {
        &p[self.b..self.b + self.out]
    }
}

/// Scratch for [`FastNet::forward`] and the backward pass: every activation of the last forward
/// (kept for backward) and the gradient temporaries. Buffers grow to the largest batch seen and
/// are then reused, so a warm call allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    pub(super) states: usize,
    pub(super) rows: usize,
    /// Row range of state s: start[s]..start[s + 1] (real pedestrians only).
    pub(super) start: Vec<usize>,
    /// Packed pedestrian features [R, d_h].
    pub(super) hum: Vec<f32>,
    /// mlp1 layer 0's per-state half W_robot·s + b [S, out].
    pub(super) p1: Vec<f32>,
    /// mlp1 outputs per layer [R, out]; the last is e.
    pub(super) a1: Vec<Vec<f32>>,
    /// Masked mean of e [S, E].
    pub(super) mean: Vec<f32>,
    /// mlp2 outputs except the (folded) last layer [R, out].
    pub(super) a2: Vec<Vec<f32>>,
    /// attention layer 0's per-state half W_m·m + b [S, out].
    pub(super) pm: Vec<f32>,
    /// attention outputs per layer [R, out]; the last is the score.
    pub(super) att: Vec<Vec<f32>>,
    /// Softmax weights [R].
    pub(super) wts: Vec<f32>,
    /// Σ_i w_i h_i [S, H] and Σ_i w_i [S].
    pub(super) z: Vec<f32>,
    pub(super) wsum: Vec<f32>,
    /// Head input [s, attended] [S, d_r + F].
    pub(super) joint: Vec<f32>,
    /// head outputs per layer [S, out]; the last is V.
    pub(super) head: Vec<Vec<f32>>,
    // Backward temporaries.
    pub(super) d0: Vec<f32>,
    pub(super) d1: Vec<f32>,
    pub(super) de: Vec<f32>,
    pub(super) dh: Vec<f32>,
    pub(super) dstate: Vec<f32>,
    pub(super) dm: Vec<f32>,
    pub(super) ga: Vec<f32>,
    pub(super) u: Vec<f32>,
}

impl Workspace {
    /// An empty workspace; it sizes itself on first use.
    pub fn new() -> Self {
        Self::default()
    }

    fn ensure_layers(&mut self, net: &FastNet) {
        let l = &net.layers;
        for (v, n) in [
            (&mut self.a1, l[MLP1].len()),
            (&mut self.a2, l[MLP2].len() - 1),
            (&mut self.att, l[ATT].len()),
            (&mut self.head, l[HEAD].len()),
        ] {
            if v.len() < n {
                v.resize_with(n, Vec::new);
            }
        }
    }
}

/// The value network's weights as one flat `f32` buffer (candle's [out, in] weights followed by
/// the bias, layer after layer in `mlp1, mlp2, attention, head` order), with the feature layout
/// whose input widths the first layers have.
#[derive(Debug, Clone, PartialEq)]
pub struct FastNet {
    pub(super) layout: FeatureLayout,
    pub(super) layers: [Vec<Layer>; 4],
    pub(super) params: Vec<f32>,
}

impl FastNet {
    /// Reads the weights of `network` (any layer widths).
    pub fn from_network(network: &Network) -> Result<Self, FastNetError> {
        let net = &network.net;
        let mlps = [&net.mlp1, &net.mlp2, &net.attention, &net.head];
        if !net.mlp1.last_relu() || mlps[1..].iter().any(|m| m.last_relu()) {
            return Err(FastNetError::ReluPlacement);
        }
        let mut layers: [Vec<Layer>; 4] = Default::default();
        let mut params = Vec::new();
        for (k, mlp) in mlps.iter().enumerate() {
            for (i, lin) in mlp.layers().iter().enumerate() {
                let (out, inp) = lin.weight().dims2()?;
                let name = |part: &str| format!("{}.{i}.{part}", MLP_NAMES[k]);
                let bias = lin.bias().ok_or_else(|| FastNetError::MissingBias(name("bias")))?;
                let b = bias.to_vec1::<f32>()?;
                if b.len() != out {
                    return Err(FastNetError::Shape {
                        tensor: name("bias"),
                        expected: vec![out],
                        found: vec![b.len()],
                    });
                }
                let w = params.len();
                params.extend(lin.weight().flatten_all()?.to_vec1::<f32>()?);
                layers[k].push(Layer { w, b: w + out * inp, out, inp });
                params.extend(b);
            }
        }
        let fast = Self { layout: net.layout(), layers, params };
        fast.check()?;
        Ok(fast)
    }

    /// Checks that the layers chain as in `ValueNet` (every index the passes use then exists).
    fn check(&self) -> Result<(), FastNetError> {
        let l = &self.layers;
        if let Some(k) = l.iter().position(|m| m.is_empty()) {
            return Err(FastNetError::EmptyMlp(MLP_NAMES[k]));
        }
        for (k, m) in l.iter().enumerate() {
            if m.windows(2).any(|w| w[1].inp != w[0].out) || m.iter().any(|x| x.out == 0) {
                return Err(FastNetError::Unchained(MLP_NAMES[k]));
            }
        }
        let (e, f) = (self.embed_dim(), self.feature_dim());
        let (rd, hw) = (self.layout.robot_dim(), self.layout.human_dim());
        let last_out = |k: usize| l[k].last().map_or(0, |x| x.out);
        let widths = [
            (MLP1, "input", rd + hw, l[MLP1][0].inp),
            (MLP2, "input", e, l[MLP2][0].inp),
            (ATT, "input", 2 * e, l[ATT][0].inp),
            (HEAD, "input", rd + f, l[HEAD][0].inp),
            (ATT, "output", 1, last_out(ATT)),
            (HEAD, "output", 1, last_out(HEAD)),
        ];
        match widths.into_iter().find(|&(_, _, expected, found)| expected != found) {
            Some((k, side, expected, found)) => Err(FastNetError::Width { mlp: MLP_NAMES[k], side, expected, found }),
            None => Ok(()),
        }
    }

    /// The feature layout the network reads.
    pub fn layout(&self) -> FeatureLayout {
        self.layout
    }

    /// Width of the embedding e_i.
    pub fn embed_dim(&self) -> usize {
        self.layers[MLP1].last().map_or(0, |l| l.out)
    }

    /// Width of the feature f_i.
    pub fn feature_dim(&self) -> usize {
        self.layers[MLP2].last().map_or(0, |l| l.out)
    }

    /// All weights and biases, flat.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// Each tensor's candle variable name ("mlp1.0.weight", …) and its range in [`Self::params`].
    pub fn named_ranges(&self) -> Vec<(String, Range<usize>)> {
        self.tensors().into_iter().map(|(name, range, _)| (name, range)).collect()
    }

    /// [`Self::named_ranges`] with each tensor's shape ([out, in] or [out]).
    fn tensors(&self) -> Vec<(String, Range<usize>, Vec<usize>)> {
        let mut out = Vec::new();
        for (k, name) in MLP_NAMES.iter().enumerate() {
            for (i, l) in self.layers[k].iter().enumerate() {
                out.push((format!("{name}.{i}.weight"), l.w..l.w + l.out * l.inp, vec![l.out, l.inp]));
                out.push((format!("{name}.{i}.bias"), l.b..l.b + l.out, vec![l.out]));
            }
        }
        out
    }

    /// Writes these weights into the variables of `network` (same architecture).
    pub fn write_into(&self, network: &Network) -> Result<(), FastNetError> {
        let net = &network.net;
        let counts =
            [net.mlp1.layers().len(), net.mlp2.layers().len(), net.attention.layers().len(), net.head.layers().len()];
        if let Some(k) = (0..4).find(|&k| counts[k] != self.layers[k].len()) {
            let (mlp, expected, found) = (MLP_NAMES[k], self.layers[k].len(), counts[k]);
            return Err(FastNetError::LayerCount { mlp, expected, found });
        }
        let vars = network.vars.data().lock().map_err(|_| FastNetError::PoisonedLock)?;
        for (name, range, shape) in self.tensors() {
            let var = vars.get(&name).ok_or_else(|| FastNetError::MissingWeight(name.clone()))?;
            // The count is what Tensor::from_slice checks; naming the tensor here says which one.
            if var.elem_count() != range.len() {
                return Err(FastNetError::Shape { tensor: name, expected: shape, found: var.dims().to_vec() });
            }
            let t = Tensor::from_slice(&self.params[range], var.shape(), var.device())?;
            var.set(&t)?;
        }
        Ok(())
    }

    /// Copies `other`'s weights (no allocation when the architectures match).
    pub fn copy_from(&mut self, other: &FastNet) {
        if self.layers != other.layers {
            self.layers = other.layers.clone();
        }
        self.layout = other.layout;
        self.params.clone_from(&other.params);
    }

    /// V for every state of `batch` into `out` (cleared first). Fails only on a batch whose
    /// buffers disagree with its length and slot count.
    pub fn forward(&self, batch: &StateBatch, ws: &mut Workspace, out: &mut Vec<f32>) -> Result<(), FastNetError> {
        self.forward_keep(batch, ws)?;
        out.clear();
        if let Some(v) = ws.head.get(self.layers[HEAD].len() - 1) {
            out.extend_from_slice(&v[..ws.states]);
        }
        Ok(())
    }

    /// The forward pass, leaving every activation in `ws` for the backward pass.
    pub(super) fn forward_keep(&self, batch: &StateBatch, ws: &mut Workspace) -> Result<(), FastNetError> {
        let (ns, n) = (batch.len(), batch.slots());
        if batch.layout() != self.layout {
            return Err(FastNetError::Layout { batch: batch.layout(), network: self.layout });
        }
        let (rd, hw) = (self.layout.robot_dim(), self.layout.human_dim());
        for (buffer, expected, found) in [
            ("robot", ns * rd, batch.robot.len()),
            ("humans", ns * n * hw, batch.humans.len()),
            ("mask", ns * n, batch.mask.len()),
        ] {
            if found != expected {
                return Err(FastNetError::StateBuffer { buffer, expected, found });
            }
        }
        ws.ensure_layers(self);
        let p = &self.params[..];
        let [m1, m2, at, hd] = &self.layers;

        // Pack the real pedestrians, state by state.
        ws.start.clear();
        ws.hum.clear();
        ws.start.push(0);
        for s in 0..ns {
            for j in s * n..(s + 1) * n {
                if batch.mask[j] > 0.5 {
                    ws.hum.extend_from_slice(&batch.humans[j * hw..(j + 1) * hw]);
                }
            }
            ws.start.push(ws.hum.len() / hw);
        }
        let r = ws.hum.len() / hw;
        (ws.states, ws.rows) = (ns, r);
        if ns == 0 {
            return Ok(());
        }
        let start = &ws.start[..];

        // mlp1 layer 0 = W_robot·s + b (per state) + W_human·o_i (per row), then ReLU.
        let l = m1[0];
        let p1 = grow(&mut ws.p1, ns * l.out);
        gemm((ns, rd, l.out), View::rows(&batch.robot, rd), l.wt(p, 0), 0.0, p1, l.out);
        bias_act(p1, l.bias(p), false);
        let y = grow(&mut ws.a1[0], r * l.out);
        gemm((r, hw, l.out), View::rows(&ws.hum, hw), l.wt(p, rd), 0.0, y, l.out);
        add_state_rows(y, p1, start, l.out, true);
        {
            let (first, rest) = ws.a1.split_at_mut(1);
            self.dense_stack(&m1[1..], &first[0], rest, r, true);
        }
        let e_dim = self.embed_dim();
        let e = &ws.a1[m1.len() - 1][..r * e_dim];

        // Masked mean of e per state (count clamped to 1, as candle).
        let mean = grow(&mut ws.mean, ns * e_dim);
        state_sums(e, start, e_dim, mean);
        for (s, m) in mean.chunks_exact_mut(e_dim).enumerate() {
            let c = (start[s + 1] - start[s]).max(1) as f32;
            m.iter_mut().for_each(|x| *x /= c);
        }

        // mlp2 up to (not including) its last layer: h_i.
        let l2 = m2[m2.len() - 1];
        self.dense_stack(&m2[..m2.len() - 1], e, &mut ws.a2, r, true);
        let h: &[f32] = if m2.len() > 1 { &ws.a2[m2.len() - 2] } else { e };
        let h = &h[..r * l2.inp];

        // Attention layer 0 = W_e·e_i (per row) + W_m·m + b (per state).
        let l = at[0];
        let pm = grow(&mut ws.pm, ns * l.out);
        gemm((ns, e_dim, l.out), View::rows(mean, e_dim), l.wt(p, e_dim), 0.0, pm, l.out);
        bias_act(pm, l.bias(p), false);
        let y = grow(&mut ws.att[0], r * l.out);
        gemm((r, e_dim, l.out), View::rows(e, e_dim), l.wt(p, 0), 0.0, y, l.out);
        add_state_rows(y, pm, start, l.out, at.len() > 1);
        {
            let (first, rest) = ws.att.split_at_mut(1);
            self.dense_stack(&at[1..], &first[0], rest, r, false);
        }
        let scores = &ws.att[at.len() - 1][..r];

        // Masked softmax per state, as model::masked_softmax.
        let w = grow(&mut ws.wts, r);
        for s in 0..ns {
            let rg = start[s]..start[s + 1];
            let mx = scores[rg.clone()].iter().fold(f32::NEG_INFINITY, |a, b| a.max(*b));
            let mut sum = 0.0;
            for i in rg.clone() {
                w[i] = (scores[i] - mx).exp();
                sum += w[i];
            }
            let denom = sum + 1e-30;
            w[rg].iter_mut().for_each(|x| *x /= denom);
        }

        // z_s = Σ w_i h_i and Σ w_i; attended = W2_last·z + b·Σw goes straight into the head input.
        let hd_in = rd + l2.out;
        let (z, wsum) = (grow(&mut ws.z, ns * l2.inp), grow(&mut ws.wsum, ns));
        for s in 0..ns {
            let zs = &mut z[s * l2.inp..(s + 1) * l2.inp];
            zs.fill(0.0);
            let mut t = 0.0;
            for i in start[s]..start[s + 1] {
                zs.iter_mut().zip(&h[i * l2.inp..(i + 1) * l2.inp]).for_each(|(z, h)| *z += w[i] * h);
                t += w[i];
            }
            wsum[s] = t;
        }
        let joint = grow(&mut ws.joint, ns * hd_in);
        for (j, rb) in joint.chunks_exact_mut(hd_in).zip(batch.robot.chunks_exact(rd)) {
            j[..rd].copy_from_slice(rb);
        }
        gemm((ns, l2.inp, l2.out), View::rows(z, l2.inp), l2.wt(p, 0), 0.0, &mut joint[rd..], hd_in);
        let b2 = l2.bias(p);
        for (j, t) in joint.chunks_exact_mut(hd_in).zip(wsum.iter()) {
            j[rd..].iter_mut().zip(b2).for_each(|(x, b)| *x += t * b);
        }

        self.dense_stack(hd, joint, &mut ws.head, ns, false);
        Ok(())
    }

    /// acts[i] = act(layers[i](input_i)) for a plain stack; input_0 = `x0`, ReLU between layers
    /// and after the last if `relu_last`.
    fn dense_stack(&self, layers: &[Layer], x0: &[f32], acts: &mut [Vec<f32>], rows: usize, relu_last: bool) {
        let p = &self.params[..];
        for (i, l) in layers.iter().enumerate() {
            let (done, rest) = acts.split_at_mut(i);
            let x = if i == 0 { x0 } else { &done[i - 1][..] };
            let y = grow(&mut rest[0], rows * l.out);
            gemm((rows, l.inp, l.out), View::rows(x, l.inp), l.wt(p, 0), 0.0, y, l.out);
            bias_act(y, l.bias(p), i + 1 < layers.len() || relu_last);
        }
    }
}
