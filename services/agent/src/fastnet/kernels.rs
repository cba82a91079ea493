//! The arithmetic under the network: one call into the `gemm` crate on strided operands, and the
//! element-wise passes (bias, ReLU, its gradient mask, row and per-state sums) written as plain
//! loops over row-major `f32` buffers, so that the compiler vectorises them.

/// A strided read-only matrix operand for [`gemm`].
#[derive(Clone, Copy)]
pub(super) struct View<'a> {
    pub(super) d: &'a [f32],
    pub(super) rs: usize,
    pub(super) cs: usize,
}

impl<'a> View<'a> {
    /// A row-major matrix with `cols` columns.
    pub(super) fn rows(d: &'a [f32], cols: usize) -> Self {
        Self { d, rs: cols, cs: 1 }
    }

    pub(super) fn t(self) -> Self {
        Self { d: self.d, rs: self.cs, cs: self.rs }
    }

    fn fits(&self, r: usize, c: usize) -> bool {
        r == 0 || c == 0 || (r - 1) * self.rs + (c - 1) * self.cs < self.d.len()
    }
}

/// C[m×n] (row stride `rsc`) ← A[m×k]·B[k×n] + β·C on the calling thread. β = 0 never reads C.
pub(super) fn gemm((m, k, n): (usize, usize, usize), a: View, b: View, beta: f32, c: &mut [f32], rsc: usize) {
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
pub(super) fn grow(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if v.len() < n {
        v.resize(n, 0.0);
    }
    &mut v[..n]
}

/// y ← y + b per row, then ReLU if asked (one pass after sgemm instead of a broadcast op).
pub(super) fn bias_act(y: &mut [f32], b: &[f32], relu: bool) {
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
pub(super) fn relu_mask(d: &mut [f32], x: &[f32]) {
    d.iter_mut().zip(x).for_each(|(d, x)| *d = if *x > 0.0 { *d } else { 0.0 });
}

/// out[j] = Σ_r d[r, j] over `d`'s rows of `out.len()` columns.
pub(super) fn col_sums(d: &[f32], out: &mut [f32]) {
    out.fill(0.0);
    for row in d.chunks_exact(out.len()) {
        out.iter_mut().zip(row).for_each(|(o, x)| *o += x);
    }
}

/// out[s] = Σ of the rows `start[s]..start[s + 1]` of `d` (width `w`): a per-pedestrian
/// gradient summed back onto the state-level half of a split layer.
pub(super) fn state_sums(d: &[f32], start: &[usize], w: usize, out: &mut [f32]) {
    for (s, o) in out.chunks_exact_mut(w).enumerate() {
        o.fill(0.0);
        for row in d[start[s] * w..start[s + 1] * w].chunks_exact(w) {
            o.iter_mut().zip(row).for_each(|(o, x)| *o += x);
        }
    }
}

pub(super) fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

/// y[i] ← act(y[i] + ps[s]) for every row i of state s: adds a split layer's per-state half.
pub(super) fn add_state_rows(y: &mut [f32], ps: &[f32], start: &[usize], w: usize, relu: bool) {
    for (s, p) in ps.chunks_exact(w).enumerate() {
        bias_act(&mut y[start[s] * w..start[s + 1] * w], p, relu);
    }
}
