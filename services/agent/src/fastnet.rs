//! A hand-written CPU path for the SARL value network ([`crate::model::ValueNet`]): forward,
//! backward and Adam on plain `f32` buffers with the one-threaded `gemm` crate (the matrix kernels
//! candle itself uses, with their AVX-512 variants enabled and chosen at run time).
//!
//! Why: the matrices here are small (≤ 567 rows × 150 columns), so candle spends most of its time
//! in per-op overhead (allocating every intermediate, broadcasts, `cat`, the autograd graph)
//! rather than in arithmetic. Measured with candle on the 2-core machine we first ran on (Zen 1):
//! ~4 ms per decision (81 states × 7 pedestrians) and ~16 ms per learner update (batch 64 × 7).
//! This path does the same mathematics in place, in buffers that are reused from call to call,
//! and skips work that the structure makes unnecessary:
//!
//! * mlp1's first layer splits into W_robot·s (once per state) + W_human·o_i (per pedestrian), and
//!   the attention's first layer into W_e·e_i (per pedestrian) + W_m·m (once per state);
//! * only real pedestrians are packed into rows: padding costs nothing, and a state without
//!   pedestrians attends to exactly 0;
//! * mlp2's last layer is linear and Σ_i w_i = 1, so Σ_i w_i f_i = W (Σ_i w_i h_i) + b Σ_i w_i runs
//!   once per state instead of once per pedestrian.
//!
//! What remains is ~46k multiply-adds per pedestrian row (30M per decision, 95M per update at
//! default widths), all in the matrix kernel. Measured (`benches/fastnet.rs`, one thread, see
//! BENCHMARKS.md for the machine): a decision's forward ~0.6 ms, an update ~3 ms. `gemm` beat
//! `matrixmultiply` (AVX2 kernels only) by ~15–20 % on this AVX-512 core at these shapes.
//! The results equal candle's to float rounding (`tests/fastnet.rs` checks forward, every
//! gradient and five Adam steps against candle).
//!
//! The mask is read as binary (> 0.5 = a real pedestrian), as [`StateBatch`] writes it.

use crate::dqn::{DqnConfig, Learner, Loss, Network};
use crate::features::{FeatureLayout, StateBatch};
use crate::replay::TransitionBatch;
use candle_core::{Error, Result, Tensor};
use std::ops::Range;

/// Indices into [`FastNet::layers`], in the order and with the names of [`crate::model::ValueNet`].
const MLP1: usize = 0;
const MLP2: usize = 1;
const ATT: usize = 2;
const HEAD: usize = 3;
const MLP_NAMES: [&str; 4] = ["mlp1", "mlp2", "attention", "head"];

/// One linear layer inside the flat parameter buffer: W [out, in] row-major at `w` (candle's
/// layout; sgemm packs its operands, so a transposed copy measured no faster), bias [out] at `b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Layer {
    w: usize,
    b: usize,
    out: usize,
    inp: usize,
}

impl Layer {
    /// Wᵀ restricted to input columns `c0..`, as the right operand [in − c0, out] of x·Wᵀ.
    fn wt<'a>(&self, p: &'a [f32], c0: usize) -> View<'a> {
        View { d: &p[self.w + c0..self.w + self.out * self.inp], rs: 1, cs: self.inp }
    }

    /// W restricted to input columns `c0..`, as the right operand [out, in − c0] of dy·W.
    fn w<'a>(&self, p: &'a [f32], c0: usize) -> View<'a> {
        View { d: &p[self.w + c0..self.w + self.out * self.inp], rs: self.inp, cs: 1 }
    }

    fn bias<'a>(&self, p: &'a [f32]) -> &'a [f32] {
        &p[self.b..self.b + self.out]
    }
}

/// A strided read-only matrix operand for [`gemm`].
#[derive(Clone, Copy)]
struct View<'a> {
    d: &'a [f32],
    rs: usize,
    cs: usize,
}

impl<'a> View<'a> {
    /// A row-major matrix with `cols` columns.
    fn rows(d: &'a [f32], cols: usize) -> Self {
        Self { d, rs: cols, cs: 1 }
    }

    fn t(self) -> Self {
        Self { d: self.d, rs: self.cs, cs: self.rs }
    }

    fn fits(&self, r: usize, c: usize) -> bool {
        r == 0 || c == 0 || (r - 1) * self.rs + (c - 1) * self.cs < self.d.len()
    }
}

/// C[m×n] (row stride `rsc`) ← A[m×k]·B[k×n] + β·C on the calling thread. β = 0 never reads C.
fn gemm((m, k, n): (usize, usize, usize), a: View, b: View, beta: f32, c: &mut [f32], rsc: usize) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(a.fits(m, k) && b.fits(k, n) && (m - 1) * rsc + n <= c.len(), "gemm operand out of bounds");
    if k == 0 {
        for i in 0..m {
            let row = &mut c[i * rsc..i * rsc + n];
            if beta == 0.0 {
                row.fill(0.0);
            } else {
                row.iter_mut().for_each(|x| *x *= beta);
            }
        }
        return;
    }
    // SAFETY: the assert above keeps every element the kernel touches inside its slice; `c` is a
    // unique borrow, so it cannot alias `a` or `b`. `gemm` computes dst ← α·dst + β·lhs·rhs and
    // reads dst only when asked, so our β becomes its α.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            rsc as isize,
            beta != 0.0,
            a.d.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.d.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            beta,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The first `n` elements of `v`, growing it if needed (contents unspecified: callers overwrite).
fn grow(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if v.len() < n {
        v.resize(n, 0.0);
    }
    &mut v[..n]
}

/// y ← y + b per row, then ReLU if asked (one pass after sgemm instead of a broadcast op).
fn bias_act(y: &mut [f32], b: &[f32], relu: bool) {
    for row in y.chunks_exact_mut(b.len()) {
        if relu {
            row.iter_mut().zip(b).for_each(|(v, b)| *v = (*v + b).max(0.0));
        } else {
            row.iter_mut().zip(b).for_each(|(v, b)| *v += b);
        }
    }
}

/// Zeroes gradient entries whose forward ReLU output `x` was not positive (a select, not a
/// branch, so that it vectorises: a conditional store here cost ~9% of an update).
fn relu_mask(d: &mut [f32], x: &[f32]) {
    d.iter_mut().zip(x).for_each(|(d, x)| *d = if *x > 0.0 { *d } else { 0.0 });
}

/// out[j] = Σ_r d[r, j] over `d`'s rows of `out.len()` columns.
fn col_sums(d: &[f32], out: &mut [f32]) {
    out.fill(0.0);
    for row in d.chunks_exact(out.len()) {
        out.iter_mut().zip(row).for_each(|(o, x)| *o += x);
    }
}

/// out[s] = Σ of the rows `start[s]..start[s + 1]` of `d` (width `w`): a per-pedestrian
/// gradient summed back onto the state-level half of a split layer.
fn state_sums(d: &[f32], start: &[usize], w: usize, out: &mut [f32]) {
    for (s, o) in out.chunks_exact_mut(w).enumerate() {
        o.fill(0.0);
        for row in d[start[s] * w..start[s + 1] * w].chunks_exact(w) {
            o.iter_mut().zip(row).for_each(|(o, x)| *o += x);
        }
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

/// Scratch for [`FastNet::forward`] and the backward pass: every activation of the last forward
/// (kept for backward) and the gradient temporaries. Buffers grow to the largest batch seen and
/// are then reused, so a warm call allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    states: usize,
    rows: usize,
    /// Row range of state s: start[s]..start[s + 1] (real pedestrians only).
    start: Vec<usize>,
    /// Packed pedestrian features [R, d_h].
    hum: Vec<f32>,
    /// mlp1 layer 0's per-state half W_robot·s + b [S, out].
    p1: Vec<f32>,
    /// mlp1 outputs per layer [R, out]; the last is e.
    a1: Vec<Vec<f32>>,
    /// Masked mean of e [S, E].
    mean: Vec<f32>,
    /// mlp2 outputs except the (folded) last layer [R, out].
    a2: Vec<Vec<f32>>,
    /// attention layer 0's per-state half W_m·m + b [S, out].
    pm: Vec<f32>,
    /// attention outputs per layer [R, out]; the last is the score.
    att: Vec<Vec<f32>>,
    /// Softmax weights [R].
    wts: Vec<f32>,
    /// Σ_i w_i h_i [S, H] and Σ_i w_i [S].
    z: Vec<f32>,
    wsum: Vec<f32>,
    /// Head input [s, attended] [S, d_r + F].
    joint: Vec<f32>,
    /// head outputs per layer [S, out]; the last is V.
    head: Vec<Vec<f32>>,
    // Backward temporaries.
    d0: Vec<f32>,
    d1: Vec<f32>,
    de: Vec<f32>,
    dh: Vec<f32>,
    dstate: Vec<f32>,
    dm: Vec<f32>,
    ga: Vec<f32>,
    u: Vec<f32>,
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
    layout: FeatureLayout,
    layers: [Vec<Layer>; 4],
    params: Vec<f32>,
}

impl FastNet {
    /// Reads the weights of `network` (any layer widths).
    pub fn from_network(network: &Network) -> Result<Self> {
        let net = &network.net;
        let mlps = [&net.mlp1, &net.mlp2, &net.attention, &net.head];
        if !net.mlp1.last_relu() || mlps[1..].iter().any(|m| m.last_relu()) {
            return Err(Error::Msg("fastnet: unexpected ReLU placement in the value network".into()));
        }
        let mut layers: [Vec<Layer>; 4] = Default::default();
        let mut params = Vec::new();
        for (k, mlp) in mlps.iter().enumerate() {
            for lin in mlp.layers() {
                let (out, inp) = lin.weight().dims2()?;
                let bias = lin.bias().ok_or_else(|| Error::Msg("fastnet: a linear layer has no bias".into()))?;
                let b = bias.to_vec1::<f32>()?;
                if b.len() != out {
                    return Err(Error::Msg(format!(
                        "fastnet: bias of {} has {} entries, not {out}",
                        MLP_NAMES[k],
                        b.len()
                    )));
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
    fn check(&self) -> Result<()> {
        let l = &self.layers;
        let bad = |what: &str| Err(Error::Msg(format!("fastnet: {what}")));
        if l.iter().any(|m| m.is_empty()) {
            return bad("every MLP needs at least one layer");
        }
        for (k, m) in l.iter().enumerate() {
            if m.windows(2).any(|w| w[1].inp != w[0].out) || m.iter().any(|x| x.out == 0) {
                return bad(&format!("{} layers do not chain", MLP_NAMES[k]));
            }
        }
        let (e, f) = (self.embed_dim(), self.feature_dim());
        let (rd, hw) = (self.robot_dim(), self.human_dim());
        if l[MLP1][0].inp != rd + hw
            || l[MLP2][0].inp != e
            || l[ATT][0].inp != 2 * e
            || l[HEAD][0].inp != rd + f
            || l[ATT].last().map(|x| x.out) != Some(1)
            || l[HEAD].last().map(|x| x.out) != Some(1)
        {
            return bad("layer shapes do not match the SARL value network");
        }
        Ok(())
    }

    /// The feature layout the network reads.
    pub fn layout(&self) -> FeatureLayout {
        self.layout
    }

    /// Robot features per state.
    pub fn robot_dim(&self) -> usize {
        self.layout.robot_dim()
    }

    /// Input floats per pedestrian.
    pub fn human_dim(&self) -> usize {
        self.layout.human_dim()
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
        let mut out = Vec::new();
        for (k, name) in MLP_NAMES.iter().enumerate() {
            for (i, l) in self.layers[k].iter().enumerate() {
                out.push((format!("{name}.{i}.weight"), l.w..l.w + l.out * l.inp));
                out.push((format!("{name}.{i}.bias"), l.b..l.b + l.out));
            }
        }
        out
    }

    /// Writes these weights into the variables of `network` (same architecture).
    pub fn write_into(&self, network: &Network) -> Result<()> {
        let net = &network.net;
        let counts =
            [net.mlp1.layers().len(), net.mlp2.layers().len(), net.attention.layers().len(), net.head.layers().len()];
        if counts.iter().zip(&self.layers).any(|(n, l)| *n != l.len()) {
            return Err(Error::Msg("fastnet: network has a different number of layers".into()));
        }
        let vars = network.vars.data().lock().map_err(|_| Error::Msg("poisoned weights lock".into()))?;
        for (name, range) in self.named_ranges() {
            let var = vars.get(&name).ok_or_else(|| Error::Msg(format!("fastnet: no variable {name}")))?;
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
    pub fn forward(&self, batch: &StateBatch, ws: &mut Workspace, out: &mut Vec<f32>) -> Result<()> {
        self.forward_keep(batch, ws)?;
        out.clear();
        if let Some(v) = ws.head.get(self.layers[HEAD].len() - 1) {
            out.extend_from_slice(&v[..ws.states]);
        }
        Ok(())
    }

    /// The forward pass, leaving every activation in `ws` for [`Self::backward`].
    fn forward_keep(&self, batch: &StateBatch, ws: &mut Workspace) -> Result<()> {
        let (ns, n) = (batch.len(), batch.slots());
        if batch.layout() != self.layout {
            return Err(Error::Msg(format!(
                "fastnet: a {:?} state batch given to a {:?} network",
                batch.layout(),
                self.layout
            )));
        }
        let (rd, hw) = (self.robot_dim(), self.human_dim());
        if batch.robot.len() != ns * rd || batch.humans.len() != ns * n * hw || batch.mask.len() != ns * n {
            return Err(Error::Msg("fastnet: state batch buffers do not match its length".into()));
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

    /// Gradients of Σ_s dv[s]·V(s) with respect to every parameter, written (not added) into
    /// `g` (same layout as [`Self::params`]). `ws` must hold this net's forward of `batch`.
    fn backward(&self, batch: &StateBatch, ws: &mut Workspace, dv: &[f32], g: &mut [f32]) {
        let p = &self.params[..];
        let [m1, m2, at, hd] = &self.layers;
        let (ns, r) = (ws.states, ws.rows);
        let e_dim = self.embed_dim();
        let l2 = m2[m2.len() - 1];
        let (hh, ff) = (l2.inp, l2.out);
        let (rd, hw) = (self.robot_dim(), self.human_dim());

        // Head, down to the gradient of the attended feature ga [S, F].
        grow(&mut ws.d0, ns).copy_from_slice(&dv[..ns]);
        self.back_stack(hd, &ws.head, ns, &mut ws.d0, &mut ws.d1, g);
        let l = hd[0];
        let d = &ws.d0[..ns * l.out];
        weight_grad(l, 0, l.inp, &ws.joint[..ns * l.inp], d, ns, g);
        col_sums(d, &mut g[l.b..l.b + l.out]);
        let ga = grow(&mut ws.ga, ns * ff);
        gemm((ns, l.out, ff), View::rows(d, l.out), l.w(p, rd), 0.0, ga, ff);

        // Folded mlp2 last layer: attended = W2·z + b·Σw.
        let z = &ws.z[..ns * hh];
        let wsum = &ws.wsum[..ns];
        weight_grad(l2, 0, hh, z, ga, ns, g);
        let db = &mut g[l2.b..l2.b + ff];
        db.fill(0.0);
        for (gs, t) in ga.chunks_exact(ff).zip(wsum) {
            db.iter_mut().zip(gs).for_each(|(d, x)| *d += t * x);
        }
        let u = grow(&mut ws.u, ns * hh); // u_s = W2ᵀ ga_s
        gemm((ns, ff, hh), View::rows(ga, ff), l2.w(p, 0), 0.0, u, hh);

        // Per row: dL/dw_i = ga_s·f_i = u_s·h_i + ga_s·b2, dh_i = w_i u_s; then the softmax
        // Jacobian dscore_i = w_i (dw_i − Σ_j w_j dw_j).
        let start = &ws.start[..];
        let e = &ws.a1[m1.len() - 1][..r * e_dim];
        let h: &[f32] = if m2.len() > 1 { &ws.a2[m2.len() - 2][..r * hh] } else { e };
        let w = &ws.wts[..r];
        let b2 = l2.bias(p);
        let dh = grow(&mut ws.dh, r * hh);
        let dsc = grow(&mut ws.d0, r);
        for s in 0..ns {
            let us = &u[s * hh..(s + 1) * hh];
            let gb = dot(&ga[s * ff..(s + 1) * ff], b2);
            let mut acc = 0.0;
            for i in start[s]..start[s + 1] {
                let dw = dot(&h[i * hh..(i + 1) * hh], us) + gb;
                dsc[i] = dw;
                acc += w[i] * dw;
                dh[i * hh..(i + 1) * hh].iter_mut().zip(us).for_each(|(d, u)| *d = w[i] * u);
            }
            for i in start[s]..start[s + 1] {
                dsc[i] = w[i] * (dsc[i] - acc);
            }
        }

        // Attention, down to layer 0, then its two halves.
        self.back_stack(at, &ws.att, r, &mut ws.d0, &mut ws.d1, g);
        let l = at[0];
        let d = &ws.d0[..r * l.out];
        weight_grad(l, 0, e_dim, e, d, r, g);
        let dstate = grow(&mut ws.dstate, ns * l.out);
        state_sums(d, start, l.out, dstate);
        weight_grad(l, e_dim, e_dim, &ws.mean[..ns * e_dim], dstate, ns, g);
        col_sums(dstate, &mut g[l.b..l.b + l.out]);
        let de = grow(&mut ws.de, r * e_dim);
        gemm((r, l.out, e_dim), View::rows(d, l.out), l.w(p, 0), 0.0, de, e_dim);
        let dm = grow(&mut ws.dm, ns * e_dim);
        gemm((ns, l.out, e_dim), View::rows(dstate, l.out), l.w(p, e_dim), 0.0, dm, e_dim);
        for s in 0..ns {
            let c = (start[s + 1] - start[s]).max(1) as f32;
            let dms = &dm[s * e_dim..(s + 1) * e_dim];
            for row in de[start[s] * e_dim..start[s + 1] * e_dim].chunks_exact_mut(e_dim) {
                row.iter_mut().zip(dms).for_each(|(d, m)| *d += m / c);
            }
        }

        // mlp2's hidden layers feed dh back into de.
        if m2.len() == 1 {
            de.iter_mut().zip(dh.iter()).for_each(|(d, x)| *d += x);
        } else {
            relu_mask(dh, h);
            std::mem::swap(&mut ws.dh, &mut ws.d0);
            self.back_stack(&m2[..m2.len() - 1], &ws.a2, r, &mut ws.d0, &mut ws.d1, g);
            let l = m2[0];
            let d = &ws.d0[..r * l.out];
            weight_grad(l, 0, e_dim, e, d, r, g);
            col_sums(d, &mut g[l.b..l.b + l.out]);
            gemm((r, l.out, e_dim), View::rows(d, l.out), l.w(p, 0), 1.0, &mut ws.de[..r * e_dim], e_dim);
        }

        // mlp1 (e had a ReLU), down to layer 0's two halves; no input gradient needed.
        relu_mask(&mut ws.de[..r * e_dim], e);
        std::mem::swap(&mut ws.de, &mut ws.d0);
        self.back_stack(m1, &ws.a1, r, &mut ws.d0, &mut ws.d1, g);
        let l = m1[0];
        let d = &ws.d0[..r * l.out];
        weight_grad(l, rd, hw, &ws.hum[..r * hw], d, r, g);
        let dstate = grow(&mut ws.dstate, ns * l.out);
        state_sums(d, start, l.out, dstate);
        weight_grad(l, 0, rd, &batch.robot, dstate, ns, g);
        col_sums(dstate, &mut g[l.b..l.b + l.out]);
    }

    /// Backprop through layers[1..] of a stack whose layer-i input is acts[i − 1] (post-ReLU):
    /// on entry `d` holds the gradient at the top layer's output (pre-activation), on return
    /// the gradient at layer 0's pre-activation. Writes those layers' weight and bias gradients.
    fn back_stack(
        &self,
        layers: &[Layer],
        acts: &[Vec<f32>],
        rows: usize,
        d: &mut Vec<f32>,
        tmp: &mut Vec<f32>,
        g: &mut [f32],
    ) {
        let p = &self.params[..];
        for i in (1..layers.len()).rev() {
            let l = layers[i];
            let x = &acts[i - 1][..rows * l.inp];
            let dy = &d[..rows * l.out];
            weight_grad(l, 0, l.inp, x, dy, rows, g);
            col_sums(dy, &mut g[l.b..l.b + l.out]);
            let dx = grow(tmp, rows * l.inp);
            gemm((rows, l.out, l.inp), View::rows(dy, l.out), l.w(p, 0), 0.0, dx, l.inp);
            relu_mask(dx, x);
            std::mem::swap(d, tmp);
        }
    }
}

/// dW[:, c0..c0 + k] = dyᵀ·x for x [rows, k] and dy [rows, out].
fn weight_grad(l: Layer, c0: usize, k: usize, x: &[f32], dy: &[f32], rows: usize, g: &mut [f32]) {
    gemm(
        (l.out, rows, k),
        View::rows(dy, l.out).t(),
        View::rows(x, k),
        0.0,
        &mut g[l.w + c0..l.w + l.out * l.inp],
        l.inp,
    );
}

/// y[i] ← act(y[i] + ps[s]) for every row i of state s: adds a split layer's per-state half.
fn add_state_rows(y: &mut [f32], ps: &[f32], start: &[usize], w: usize, relu: bool) {
    for (s, p) in ps.chunks_exact(w).enumerate() {
        bias_act(&mut y[start[s] * w..start[s + 1] * w], p, relu);
    }
}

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
    pub fn from_learner(learner: &Learner) -> Result<Self> {
        let online = FastNet::from_network(&learner.online)?;
        let target = FastNet::from_network(&learner.target)?;
        if online.layers != target.layers {
            return Err(Error::Msg("fastnet: online and target networks differ in shape".into()));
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
    pub fn set_online(&mut self, net: &FastNet) -> Result<()> {
        if net.layers != self.online.layers {
            return Err(Error::Msg("fastnet: set_online with a different architecture".into()));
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

    /// θ⁻ ← θ.
    pub fn sync_target(&mut self) {
        self.target.copy_from(&self.online);
    }

    /// The loss on `batch` and its gradients (in [`Self::grads`]), without a step.
    pub fn compute_gradients(&mut self, batch: &TransitionBatch) -> Result<f32> {
        let b = batch.len();
        if b == 0 {
            return Err(Error::Msg("fastnet: empty transition batch".into()));
        }
        if batch.states.len() != b
            || batch.next_states.len() != b
            || batch.discounts.len() != b
            || !(batch.weights.is_empty() || batch.weights.len() == b)
        {
            return Err(Error::Msg("fastnet: transition batch parts differ in length".into()));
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
    pub fn update(&mut self, batch: &TransitionBatch) -> Result<f32> {
        let loss = self.compute_gradients(batch)?;
        if self.cfg.grad_clip > 0.0 {
            let norm = self.grads.iter().map(|g| (*g as f64) * (*g as f64)).sum::<f64>().sqrt();
            if norm > self.cfg.grad_clip && norm.is_finite() {
                let s = (self.cfg.grad_clip / norm) as f32;
                self.grads.iter_mut().for_each(|g| *g *= s);
            }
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
