//! The social force's hot loops as branch-free kernels over lanes (structure of arrays), so the
//! compiler vectorises them: one lane per unordered pedestrian pair for the pairwise term, one lane
//! per pedestrian for each obstacle polygon.
//!
//! Every lane computes exactly the operations of the scalar reference ([`SocialForce::pair`],
//! [`SocialForce::obstacle_force`]) in the same order, with branches turned into selects. There
//! is no fused multiply-add and no reassociation, and IEEE division and square root are
//! correctly rounded, so each lane is **bit-identical** to the scalar path whichever instruction
//! set runs it (the tests check this). Lanes that need a rare branch of the reference (coincident
//! agents, an agent exactly on an obstacle's boundary) are counted, and the caller recomputes
//! them with the scalar function.
//!
//! The kernels are compiled three times: for the baseline target (SSE2, two `f64` per register)
//! and, chosen at run time with `is_x86_feature_detected!`, with AVX2 (four per register) and
//! AVX-512 (eight) enabled.
//! FMA is deliberately not used: it would change the rounding, so a trajectory would depend on
//! the CPU it ran on.

use super::fast_math::{abs_atan2_lane, exp_lane, MAX_EXPONENT};
use super::{Derived, SocialForce};
use crate::geometry::Vec2;
use crate::obstacles::Polygon;

/// Lanes are padded to a multiple of this (one AVX-512 register, two AVX2 ones).
pub(super) const PAD: usize = 8;

/// The instruction set the kernels run with. The results are the same bits with every one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Isa {
    /// Whatever the crate was compiled for (SSE2 on a default x86-64 build).
    Baseline,
    /// AVX2 (four `f64` per register), detected at run time.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// AVX-512 F + VL + DQ (eight per register), detected at run time.
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Isa {
    /// Every instruction set this CPU can run, the baseline first.
    pub(super) fn available() -> Vec<Self> {
        let mut all = vec![Isa::Baseline];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                all.push(Isa::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512dq")
            {
                all.push(Isa::Avx512);
            }
        }
        all
    }

    /// The widest instruction set this CPU offers.
    pub(super) fn detect() -> Self {
        Self::available().pop().unwrap_or(Isa::Baseline)
    }
}

/// Inputs (`rx` … `rsum`) and outputs (`fx`, `fy`) of the pair kernel, one lane per pair.
#[derive(Debug, Clone, Default)]
pub(super) struct PairLanes {
    /// The agents of each pair, `i < j`, row by row: (0, 1), (0, 2) … (0, n−1), (1, 2) …; the
    /// padding lanes repeat the first pair (their results are never read).
    pub i: Vec<u32>,
    pub j: Vec<u32>,
    /// The agent count the pairs were made for.
    n: usize,
    /// Force on `i` (the force on `j` is minus it).
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
}

impl PairLanes {
    /// Makes the pairs of `n` agents, in [`PAD`]-lane blocks.
    pub(super) fn resize(&mut self, n: usize) {
        if self.n == n && !self.i.is_empty() || n < 2 {
            self.n = n;
            if n < 2 {
                self.i.clear();
                self.j.clear();
                self.fx.clear();
                self.fy.clear();
            }
            return;
        }
        self.n = n;
        self.i.clear();
        self.j.clear();
        for i in 0..n {
            for j in i + 1..n {
                self.i.push(i as u32);
                self.j.push(j as u32);
            }
        }
        let len = self.i.len().div_ceil(PAD) * PAD;
        self.i.resize(len, 0);
        self.j.resize(len, 1);
        self.fx.resize(len, 0.0);
        self.fy.resize(len, 0.0);
    }

    /// The number of real pairs.
    pub(super) fn count(&self) -> usize {
        self.n * self.n.saturating_sub(1) / 2
    }
}

/// One lane per agent: its state and the forces on it.
#[derive(Debug, Clone, Default)]
pub(super) struct AgentLanes {
    pub px: Vec<f64>,
    pub py: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    /// Sanitised radius.
    pub r: Vec<f64>,
    /// Speed limit `max_speed_factor · v_pref`.
    pub vmax: Vec<f64>,
    /// Total force.
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    /// Obstacle force.
    pub ox: Vec<f64>,
    pub oy: Vec<f64>,
}

impl AgentLanes {
    /// Sizes every array for `n` agents ([`PAD`]-lane blocks) and puts the padding lanes far
    /// away, outside every polygon's bounding box; what they compute is never read.
    pub(super) fn resize(&mut self, n: usize) {
        let len = n.div_ceil(PAD) * PAD;
        if self.px.len() != len {
            self.resize_to(len);
        }
        for p in n..len {
            (self.px[p], self.py[p]) = (1e12, 1e12);
        }
    }

    fn resize_to(&mut self, len: usize) {
        for v in [
            &mut self.px,
            &mut self.py,
            &mut self.vx,
            &mut self.vy,
            &mut self.r,
            &mut self.vmax,
            &mut self.fx,
            &mut self.fy,
            &mut self.ox,
            &mut self.oy,
        ] {
            v.resize(len, 0.0);
        }
    }
}

/// Generates `pub(super) fn $name(isa, args…)`: `$body(args…)` compiled for the baseline target
/// and, on x86-64, once more with AVX2 and once with AVX-512 enabled, the copy run chosen by `isa`.
macro_rules! multiversion {
    ($(#[$meta:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty = $body:ident;) => {
        $(#[$meta])*
        pub(super) fn $name(isa: Isa, $($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            fn avx2($($arg: $ty),*) -> $ret {
                $body($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f,avx512vl,avx512dq")]
            fn avx512($($arg: $ty),*) -> $ret {
                $body($($arg),*)
            }
            match isa {
                Isa::Baseline => $body($($arg),*),
                // SAFETY: `Isa::Avx2` and `Isa::Avx512` are only made by `Isa::detect` (and by
                // tests through `Isa::available`), after `is_x86_feature_detected!` confirmed
                // every feature the copy is compiled with on this CPU.
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => unsafe { avx2($($arg),*) },
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512 => unsafe { avx512($($arg),*) },
            }
        }
    };
}

multiversion! {
    /// Fills the first `n·(n−1)/2` lanes of `l` with the pairs (i, j), i < j, of the first `n`
    /// agent lanes, row by row (the order of the scalar pair loop), and computes
    /// [`SocialForce::pair`] on every lane. Returns how many lanes took the coincident branch
    /// (`d ≤ 1e-9` while in range), which the caller must recompute with the scalar function.
    fn pairs(k: &Derived, a: &AgentLanes, l: &mut PairLanes, n: usize) -> usize = pairs_impl;
}

#[inline(always)]
fn pairs_impl(k: &Derived, a: &AgentLanes, l: &mut PairLanes, n: usize) -> usize {
    let PairLanes { i, j, fx, fy, .. } = l;
    if n < 2 {
        return 0;
    }
    pair_kernel(k, &a.px[..n], &a.py[..n], &a.vx[..n], &a.vy[..n], &a.r[..n], i, j, fx, fy)
}

/// The pair kernel on slices (each its own argument, so the compiler knows they do not overlap).
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    clippy::neg_cmp_op_on_partial_ord,
    reason = "each slice is its own argument so the compiler knows they do not overlap; `!(a > b)` also catches NaN"
)]
fn pair_kernel(
    k: &Derived,
    px: &[f64],
    py: &[f64],
    vx: &[f64],
    vy: &[f64],
    r: &[f64],
    pi: &[u32],
    pj: &[u32],
    fx: &mut [f64],
    fy: &mut [f64],
) -> usize {
    let len = pi.len();
    let (pj, fx, fy) = (&pj[..len], &mut fx[..len], &mut fy[..len]);
    let last = px.len() - 1;
    let (py, vx, vy, r) = (&py[..=last], &vx[..=last], &vy[..=last], &r[..=last]);
    let social_on = k.a > 0.0;
    let mut rare = 0usize;
    for p in 0..len {
        // Clamped (a no-op for the pairs made by `resize`), so the loads need no bounds checks.
        let (i, j) = ((pi[p] as usize).min(last), (pj[p] as usize).min(last));
        let (rx, ry, dvx, dvy, rsum) = (px[j] - px[i], py[j] - py[i], vx[i] - vx[j], vy[i] - vy[j], r[i] + r[j]);
        let d2 = rx * rx + ry * ry;
        let dv2 = dvx * dvx + dvy * dvy;
        let social_in = d2 <= k.cut_gamma2 * 2.0 * (k.lambda2 * dv2 + 1.0);
        let reach = rsum + k.body_reach;
        let body_in = d2 < reach * reach;
        let any = social_in | body_in;
        let d = d2.sqrt();
        let inv_d = 1.0 / d;
        let ex = rx * inv_d;
        let ey = ry * inv_d;

        let ddx = dvx * k.lambda + ex;
        let ddy = dvy * k.lambda + ey;
        let dl = (ddx * ddx + ddy * ddy).sqrt();
        let b = k.gamma * dl;
        let social_ok = social_in & social_on & (b > 1e-12) & (d < k.cutoff * b);
        let inv_dl = 1.0 / dl;
        let tx = ddx * inv_dl;
        let ty = ddy * inv_dl;
        let cr = ex * ddy - ey * ddx;
        let dot = ex * ddx + ey * ddy;
        let theta = abs_atan2_lane(cr.abs(), dot);
        let (nx, ny) = (-ty, tx);
        let base = -d * inv_dl * k.inv_gamma;
        let bt = b * theta;
        let bt2 = bt * bt;
        let fv = exp_lane(base - k.n_prime2 * bt2);
        let fa = exp_lane(base - k.n2 * bt2);
        let sgn = if cr > 0.0 { 1.0 } else { -1.0 };
        let sx = (nx * (sgn * fa) - tx * fv) * k.a;
        let sy = (ny * (sgn * fa) - ty * fv) * k.a;
        let (mut gx, mut gy) = if social_ok { (0.0 + sx, 0.0 + sy) } else { (0.0, 0.0) };

        let gap = d - rsum;
        let arg = -gap * k.inv_body_b;
        let mag = k.body_a * exp_lane(if arg < MAX_EXPONENT { arg } else { MAX_EXPONENT });
        let mag = if gap < 0.0 { mag - k.contact_k * gap } else { mag };
        if body_in {
            gx -= ex * mag;
            gy -= ey * mag;
        }
        let keep = any & gx.is_finite() & gy.is_finite();
        fx[p] = if keep { gx } else { 0.0 };
        fy[p] = if keep { gy } else { 0.0 };
        rare += usize::from(any & !(d > 1e-9));
    }
    rare
}

multiversion! {
    /// The obstacle term of every agent lane, as
    /// [`ObstacleSet::nearby_points`](crate::obstacles::ObstacleSet::nearby_points) and
    /// [`SocialForce::obstacle_force`] compute it (the sum over `polys` in order, made finite),
    /// into `l.ox`, `l.oy`, and added to the force `l.fx`, `l.fy`. Returns how many lanes are
    /// exactly on a boundary (the reference then backs off along the velocity): the caller must
    /// recompute those with the scalar function. `polys` must not be empty.
    fn obstacles(k: &Derived, polys: &[Polygon], l: &mut AgentLanes) -> usize = obstacles_impl;
}

/// One polygon edge from `a`, as `closest_point_on_segment` and `Polygon::contains` use it.
#[derive(Debug, Clone, Copy, Default)]
struct Edge {
    a: Vec2,
    ab: Vec2,
    len2: f64,
    degenerate: bool,
    /// The end point's y.
    by: f64,
}

/// Polygons with up to this many vertices get a kernel with their edge loop unrolled.
const UNROLLED: usize = 8;

#[inline(always)]
fn obstacles_impl(k: &Derived, polys: &[Polygon], l: &mut AgentLanes) -> usize {
    let AgentLanes { px, py, r, fx, fy, ox, oy, .. } = l;
    let mut rare = 0;
    let mut edges = [Edge::default(); UNROLLED];
    let mut many = Vec::new();
    for (i, poly) in polys.iter().enumerate() {
        let pts = poly.points();
        let (first, last) = (i == 0, i + 1 == polys.len());
        let count = pts.len();
        let edges: &mut [Edge] = if count <= UNROLLED {
            &mut edges[..count]
        } else {
            many.resize(count, Edge::default());
            &mut many[..]
        };
        for (e, slot) in edges.iter_mut().enumerate() {
            let a = pts[e];
            let b = if e + 1 < count { pts[e + 1] } else { pts[0] };
            let ab = b - a;
            let len2 = ab.norm_squared();
            *slot = Edge { a, ab, len2, degenerate: len2 <= f64::EPSILON, by: b.y };
        }
        // Only lanes inside the bounding box need the crossing test (and its division); when
        // there are none, a copy without it gives the same result.
        let (min, max) = poly.bounds();
        let any_in_box = px.iter().zip(py.iter()).any(|(&x, &y)| !(x < min.x || y < min.y || x > max.x || y > max.y));
        // A constant number of edges lets the compiler unroll the edge loop and vectorise the
        // lane loop around it; other polygons run the same code on a runtime edge list.
        macro_rules! run {
            ($edges:expr) => {
                if any_in_box {
                    polygon_kernel::<true>(k, poly, $edges, first, last, px, py, r, fx, fy, ox, oy)
                } else {
                    polygon_kernel::<false>(k, poly, $edges, first, last, px, py, r, fx, fy, ox, oy)
                }
            };
        }
        rare += match count {
            3 => run!(&edges[..3]),
            4 => run!(&edges[..4]),
            5 => run!(&edges[..5]),
            6 => run!(&edges[..6]),
            8 => run!(&edges[..8]),
            _ => run!(edges),
        };
    }
    rare
}

/// The repulsion of one polygon on every lane, added to `ox`, `oy` (set, for the `first`
/// polygon); after the `last` one the sum is made finite and added to `fx`, `fy`. Returns the
/// number of lanes exactly on this polygon's boundary. Without `CROSSING` no lane may lie in
/// the polygon's bounding box (there the parity is not counted anyway).
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    clippy::neg_cmp_op_on_partial_ord,
    reason = "each slice is its own argument so the compiler knows they do not overlap; `!(a > b)` also catches NaN"
)]
fn polygon_kernel<const CROSSING: bool>(
    k: &Derived,
    poly: &Polygon,
    edges: &[Edge],
    first: bool,
    last: bool,
    px: &[f64],
    py: &[f64],
    r: &[f64],
    fx: &mut [f64],
    fy: &mut [f64],
    ox: &mut [f64],
    oy: &mut [f64],
) -> usize {
    let len = px.len();
    let (py, r) = (&py[..len], &r[..len]);
    let (fx, fy, ox, oy) = (&mut fx[..len], &mut fy[..len], &mut ox[..len], &mut oy[..len]);
    let (min, max) = poly.bounds();
    let start = poly.points()[0];
    let mut rare = 0usize;
    for p in 0..len {
        let (x, y) = (px[p], py[p]);
        // `Polygon::closest_boundary_point_and_contains`: edges in the order of `edges()`, so
        // ties break the same way; the crossing parity counts inside the bounding box only.
        let in_box = !(x < min.x || y < min.y || x > max.x || y > max.y);
        let (mut best_d, mut best_x, mut best_y) = (f64::INFINITY, start.x, start.y);
        let mut inside = false;
        for e in edges {
            let t = (((x - e.a.x) * e.ab.x + (y - e.a.y) * e.ab.y) / e.len2).clamp(0.0, 1.0);
            let qx = if e.degenerate { e.a.x } else { e.a.x + e.ab.x * t };
            let qy = if e.degenerate { e.a.y } else { e.a.y + e.ab.y * t };
            let dx = qx - x;
            let dy = qy - y;
            let d = dx * dx + dy * dy;
            let better = d < best_d;
            best_d = if better { d } else { best_d };
            best_x = if better { qx } else { best_x };
            best_y = if better { qy } else { best_y };
            if CROSSING {
                let straddles = (e.a.y > y) != (e.by > y);
                let cx = e.a.x + (y - e.a.y) / (e.by - e.a.y) * e.ab.x;
                inside ^= in_box & straddles & (x < cx);
            }
        }
        // `ObstacleSet::nearby_points`
        let range = k.obs_threshold + r[p];
        let bx = (min.x - x).max(0.0).max(x - max.x);
        let by = (min.y - y).max(0.0).max(y - max.y);
        let near = !((bx * bx + by * by).sqrt() > range);
        // |q − p|: the same bits as the distance of `nearby_points` outside the polygon.
        let l_dist = best_d.sqrt();
        let dist = if inside { 0.0 } else { l_dist };
        let in_range = near & (dist <= range);
        // `SocialForce::obstacle_force`
        let off_boundary = l_dist > 1e-12;
        let outside = dist > 0.0;
        let signed = if outside { l_dist } else { -l_dist };
        let inv = 1.0 / l_dist;
        let s = if outside { inv } else { -inv };
        let dirx = (x - best_x) * s;
        let diry = (y - best_y) * s;
        let edge = signed - r[p];
        let arg = -edge * k.inv_obs_sigma;
        let mag = k.obs_a * exp_lane(if arg < MAX_EXPONENT { arg } else { MAX_EXPONENT });
        let apply = in_range & off_boundary & (edge < k.obs_threshold);
        let (sx, sy) = if first { (0.0, 0.0) } else { (ox[p], oy[p]) };
        let (sx, sy) = if apply { (sx + dirx * mag, sy + diry * mag) } else { (sx, sy) };
        rare += usize::from(in_range & !off_boundary);
        if last {
            let finite = sx.is_finite() & sy.is_finite();
            let (sx, sy) = if finite { (sx, sy) } else { (0.0, 0.0) };
            (ox[p], oy[p]) = (sx, sy);
            fx[p] += sx;
            fy[p] += sy;
        } else {
            (ox[p], oy[p]) = (sx, sy);
        }
    }
    rare
}

multiversion! {
    /// Semi-implicit Euler on every agent lane: `v += finite(f) dt`, `|v|` clamped to `vmax`,
    /// `v` made finite, `p += v dt` (as the scalar reference).
    fn integrate(l: &mut AgentLanes, dt: f64) -> () = integrate_impl;
}

#[inline(always)]
fn integrate_impl(l: &mut AgentLanes, dt: f64) {
    let AgentLanes { px, py, vx, vy, vmax, fx, fy, .. } = l;
    integrate_kernel(px, py, vx, vy, vmax, fx, fy, dt);
}

#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "each slice is its own argument so the compiler knows they do not overlap"
)]
fn integrate_kernel(
    px: &mut [f64],
    py: &mut [f64],
    vx: &mut [f64],
    vy: &mut [f64],
    vmax: &[f64],
    fx: &[f64],
    fy: &[f64],
    dt: f64,
) {
    let len = px.len();
    let (py, vx, vy) = (&mut py[..len], &mut vx[..len], &mut vy[..len]);
    let (vmax, fx, fy) = (&vmax[..len], &fx[..len], &fy[..len]);
    for p in 0..len {
        let finite = fx[p].is_finite() & fy[p].is_finite();
        let (gx, gy) = if finite { (fx[p], fy[p]) } else { (0.0, 0.0) };
        let ux = vx[p] + gx * dt;
        let uy = vy[p] + gy * dt;
        let s2 = ux * ux + uy * uy;
        let m = vmax[p];
        let clamp = s2 > m * m;
        let s = s2.sqrt();
        let scalable = s.is_finite() & (s > 0.0);
        let scale = m / s;
        let wx = if clamp {
            if scalable {
                ux * scale
            } else {
                0.0
            }
        } else {
            ux
        };
        let wy = if clamp {
            if scalable {
                uy * scale
            } else {
                0.0
            }
        } else {
            uy
        };
        let finite = wx.is_finite() & wy.is_finite();
        vx[p] = if finite { wx } else { 0.0 };
        vy[p] = if finite { wy } else { 0.0 };
        px[p] += vx[p] * dt;
        py[p] += vy[p] * dt;
    }
}

/// Adds the pair forces of `l` to the agent lanes' forces in the order of the scalar pair loop:
/// row i's forces summed into i, each subtracted from its j as it comes.
pub(super) fn scatter_pairs(l: &PairLanes, a: &mut AgentLanes, n: usize) {
    scatter_kernel(&l.fx, &l.fy, &mut a.fx[..n], &mut a.fy[..n]);
}

#[inline(always)]
fn scatter_kernel(gx: &[f64], gy: &[f64], fx: &mut [f64], fy: &mut [f64]) {
    let n = fx.len();
    let fy = &mut fy[..n];
    let mut p = 0;
    for i in 0..n {
        let m = n - 1 - i;
        let (gx, gy) = (&gx[p..p + m], &gy[p..p + m]);
        let (mut sx, mut sy) = (0.0, 0.0);
        let (fxj, fyj) = (&mut fx[i + 1..], &mut fy[i + 1..]);
        for t in 0..m {
            sx += gx[t];
            sy += gy[t];
            fxj[t] -= gx[t];
            fyj[t] -= gy[t];
        }
        fx[i] += sx;
        fy[i] += sy;
        p += m;
    }
}

/// The scalar reference for one lane of [`PairLanes`] (used for the rare lanes and in tests).
#[inline]
pub(super) fn pair_scalar(k: &Derived, a: &AgentLanes, i: usize, j: usize) -> Vec2 {
    let (pi, vi) = (Vec2::new(a.px[i], a.py[i]), Vec2::new(a.vx[i], a.vy[i]));
    let (pj, vj) = (Vec2::new(a.px[j], a.py[j]), Vec2::new(a.vx[j], a.vy[j]));
    SocialForce::pair(k, pi, vi, pj, vj, a.r[i] + a.r[j])
}
