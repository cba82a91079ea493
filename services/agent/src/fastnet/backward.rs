//! The backward pass: the gradient of Σ_s dv[s]·V(s) with respect to every weight, from the
//! activations a forward left in the [`Workspace`], written into a buffer laid out as
//! [`FastNet::params`]. It walks the forward's split layers and folded mlp2 layer (see
//! [`super`]) in reverse; `tests/fastnet.rs` checks every gradient against candle's autograd.

use super::kernels::{col_sums, dot, gemm, grow, relu_mask, state_sums, View};
use super::net::{FastNet, Layer, Workspace};
use crate::features::StateBatch;

impl FastNet {
    /// Gradients of Σ_s dv[s]·V(s) with respect to every parameter, written (not added) into
    /// `g` (same layout as [`Self::params`]). `ws` must hold this net's forward of `batch`.
    pub(super) fn backward(&self, batch: &StateBatch, ws: &mut Workspace, dv: &[f32], g: &mut [f32]) {
        let p = &self.params[..];
        let [m1, m2, at, hd] = &self.layers;
        let (ns, r) = (ws.states, ws.rows);
        let e_dim = self.embed_dim();
        let l2 = m2[m2.len() - 1];
        let (hh, ff) = (l2.inp, l2.out);
        let (rd, hw) = (self.layout.robot_dim(), self.layout.human_dim());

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
