//! The Social Force Model (SFM) of pedestrian motion, Eq. 8 of the paper:
//!
//! ```text
//! F_total = F_goal + Σ_j F_soc(i, j) + Σ_B F_obs(i, B) + F_group
//! ```
//!
//! Every force is per unit mass (m/s²). The formulation and the default parameters follow
//! PySocialForce (Y. Gao et al., <https://github.com/yuxiang-gao/PySocialForce>, `forces.py` and
//! its default config), which in turn takes
//!
//! * the goal term from D. Helbing, P. Molnár, "Social force model for pedestrian dynamics",
//!   Phys. Rev. E 51 (1995): `F_goal = (v_desired − v) / τ`, τ = 0.5 s, factor 1;
//! * the pedestrian term from M. Moussaïd, D. Helbing et al., "Experimental study of the
//!   behavioural mechanisms underlying self-organization in human crowds", Proc. R. Soc. B 276
//!   (2009). With `e` the unit vector from `i` to `j` at centre distance `d`, the interaction
//!   vector `D = λ (v_i − v_j) + e`, `t = D/|D|`, `n` the left normal of `t`, `B = γ |D|` and
//!   `θ` the signed angle from `e` to `t`:
//!   `F_soc = A e^{−d/B} (−e^{−(n' B θ)²} t + sign(θ) e^{−(n B θ)²} n)`,
//!   A = 5.1 m/s² (PySocialForce's `social_force.factor`), λ = 2.0, γ = 0.35, n = 2, n' = 3;
//! * the obstacle term from Helbing & Molnár (1995) as PySocialForce writes it: for the nearest
//!   boundary point of each obstacle, `F_obs = A_w e^{−d_w/σ} n_w` with `d_w` the distance from
//!   the disc's *edge*, `n_w` the unit vector from the point to the agent, A_w = 10 m/s²,
//!   σ = 0.2 m, ignored beyond 3 m;
//! * the group terms from M. Moussaïd et al., "The walking behaviour of pedestrian social groups
//!   and its impact on crowd dynamics", PLoS ONE 5 (2010), with PySocialForce's forms and
//!   defaults: coherence toward the group's centre of mass (pedsim_ros' softened form, the one
//!   PySocialForce's simulator uses), factor 3; repulsion between members closer than 0.55 m,
//!   factor 1; gaze, slowing a member whose group's centre lies more than 90° from its walking
//!   direction, factor 4. A lone agent (no id, or the only one with its id) feels none of them.
//! * max speed 1.3 × the preferred speed (PySocialForce's `max_speed_multiplier`).
//!
//! # Deviations (each measured, see the tests)
//!
//! * **Body contact.** Moussaïd's term uses centre distances and has no notion of body size; in
//!   a dense crossing it lets discs of radius 0.3 m overlap. We add the short-range body
//!   repulsion of D. Helbing, I. Farkas, T. Vicsek, "Simulating dynamical features of escape
//!   panic", Nature 407 (2000): `A_b e^{(r_ij − d)/B_b}` along `−e` with `r_ij = r_i + r_j`,
//!   the published A_b = 2000 N / 80 kg = 25 m/s² and B_b = 0.08 m, plus a linear contact
//!   spring on actual overlap (see [`SfmParams::contact_stiffness`] for why it is softer than
//!   the published body compression).
//! * **θ is wrapped to (−π, π]** (computed as one `atan2(e × D, e · D)`); PySocialForce subtracts
//!   two `atan2` without wrapping, which mis-weights a few configurations near θ = ±π.
//! * **Exactly head-on** (θ = 0 exactly, where `sign(θ)` = 0 and the two would brake into a
//!   deadlock) both pass on their right; any lateral offset decides as in the model.
//! * **Gaze** uses the preferred (desired) direction and the angle to the other members' centre
//!   (PySocialForce's `GroupGazeForce`, i.e. Moussaïd 2010's `−β₁ α` with unit direction);
//!   PySocialForce's `GroupGazeForceAlt` divides by the distance to the final goal, which our
//!   pedestrians, walking waypoint to waypoint, do not have.
//! * **One nearest point per obstacle polygon** instead of PySocialForce's sum over boundary
//!   samples every 0.1 m (whose strength depends on the sampling), i.e. the original
//!   Helbing–Molnár form.
//! * **Fast math.** θ comes from a polynomial `atan` (error < 3e-10 rad) and the exponentials
//!   from an inlined `exp` (relative error < 1e-13), both tested against libm; trajectories of
//!   the tests agree with the libm versions to the printed precision.
//! * **Cutoffs.** A pair is skipped when `d/B` exceeds [`SfmParams::social_cutoff`] (the
//!   pedestrian force is then below `A e^{−cutoff}`) and beyond the body-term range.
//!
//! # Integration
//!
//! Semi-implicit Euler per sub-step: `v += F dt`, `|v|` clamped to `max_speed_factor · v_pref`,
//! `p += v dt`. Pairwise terms obey Newton's third law and are evaluated once per unordered pair.
//! Nothing allocates in [`SocialForce::step`] after the first call with a given crowd size.
//!
//! The sub-step must stay short for stability, not only accuracy: at contact the body term
//! `A_b e^{(r_ij − d)/B_b}` stiffens like a spring of `A_b/B_b` = 312 s⁻² and the contact spring
//! adds 300 s⁻², so two discs in contact oscillate at ω = √(2 · 612) ≈ 35 s⁻¹, and semi-implicit
//! Euler needs ω dt < 2: dt = 0.05 s gives 1.75, while 4 sub-steps of a 0.25 s decision (0.0625 s)
//! would give 2.19 — unstable. Hence [`crate::crowd::MAX_SUBSTEP`].
//!
//! # Speed
//!
//! [`SocialForce::step`] keeps the agents in structure-of-arrays lanes and evaluates the pair,
//! obstacle and integration terms with branch-free lane kernels (the private `lanes` module)
//! that the compiler vectorises, compiled for the baseline target and again for AVX2 and
//! AVX-512, chosen at run time. Each lane does exactly the operations of the scalar functions
//! ([`SocialForce::force`] and its helpers, which remain the reference), in the same order and
//! without fused multiply-adds, so every instruction set gives the same bits as the scalar code
//! (tested, down to whole trajectories).
//!
//! The parameters are in `params`, the stepper and its scalar reference in `step`, the lane
//! kernels in `lanes` and the fast math both share in `fast_math`; the force terms stay here.

mod fast_math;
mod lanes;
mod params;
mod step;
#[cfg(test)]
mod tests;

pub use params::SfmParams;

use crate::crowd::Agent;
use crate::geometry::Vec2;
use crate::obstacles::ObstacleSet;
use fast_math::{abs_atan2, fast_exp, MAX_EXPONENT};
use params::nonneg;

/// Sanitised constants derived once from [`SfmParams`] (by `params`). Declared here so that the
/// force terms, the stepper and the lane kernels all read its fields directly.
#[derive(Debug, Clone, Copy)]
struct Derived {
    /// goal_factor / τ (s⁻¹).
    goal_gain: f64,
    a: f64,
    lambda: f64,
    gamma: f64,
    /// 1/γ, n², n'².
    inv_gamma: f64,
    n2: f64,
    n_prime2: f64,
    cutoff: f64,
    /// (cutoff γ)², 2 λ²: the pair is skipped when d² > cut_gamma2 · 2 (λ²|Δv|² + 1).
    cut_gamma2: f64,
    lambda2: f64,
    body_a: f64,
    inv_body_b: f64,
    /// Beyond r_i + r_j + body_reach the body term is below 1e-5 A_b and skipped (m).
    body_reach: f64,
    contact_k: f64,
    obs_a: f64,
    inv_obs_sigma: f64,
    obs_threshold: f64,
    coh: f64,
    grep: f64,
    grep_thr2: f64,
    gaze: f64,
    gaze_fov: f64,
    cos_gaze_fov: f64,
    max_speed_factor: f64,
}

/// A disc's radius, or 0 when it is not a finite non-negative number.
#[inline]
fn radius(a: &Agent) -> f64 {
    nonneg(a.radius, 0.0)
}

/// A vector, or zero when it is not finite.
#[inline]
fn finite_or_zero(v: Vec2) -> Vec2 {
    if v.x.is_finite() && v.y.is_finite() {
        v
    } else {
        Vec2::zeros()
    }
}

/// The social force model with its scratch buffers.
#[derive(Debug, Clone)]
pub struct SocialForce {
    /// The parameters and the constants derived from them, boxed to keep the model small.
    consts: Box<(SfmParams, Derived)>,
    /// The instruction set the lane kernels run with (detected once).
    isa: lanes::Isa,
    /// Per agent: sum of its group's member positions (itself included) and the member count.
    group_sum: Vec<(Vec2, u32)>,
    /// One lane per unordered pair (scratch).
    pair_lanes: Box<lanes::PairLanes>,
    /// One lane per agent: its state and the forces on it (scratch).
    agent_lanes: Box<lanes::AgentLanes>,
}

impl SocialForce {
    pub fn new(params: SfmParams) -> Self {
        Self {
            consts: Box::new((params, Derived::new(&params))),
            isa: lanes::Isa::detect(),
            group_sum: Vec::new(),
            pair_lanes: Box::default(),
            agent_lanes: Box::default(),
        }
    }

    /// The parameters this model was built with.
    pub fn params(&self) -> &SfmParams {
        &self.consts.0
    }

    /// Pairwise (pedestrian and body) force on agent `i` at `pi` with velocity `vi` from an
    /// agent at `pj` with velocity `vj`; `rsum` is the sum of radii. The force on `j` is minus
    /// this. Zero when out of range or degenerate.
    #[inline(always)]
    fn pair(k: &Derived, pi: Vec2, vi: Vec2, pj: Vec2, vj: Vec2, rsum: f64) -> Vec2 {
        let r = pj - pi;
        let d2 = r.x * r.x + r.y * r.y;
        let dv = vi - vj;
        let dv2 = dv.x * dv.x + dv.y * dv.y;
        // |D| ≤ λ|Δv| + 1 and (a + b)² ≤ 2(a² + b²): a sqrt-free bound on the pedestrian term.
        let social_in = d2 <= k.cut_gamma2 * 2.0 * (k.lambda2 * dv2 + 1.0);
        let reach = rsum + k.body_reach;
        let body_in = d2 < reach * reach;
        if !(social_in || body_in) {
            // Also true for NaN positions or velocities.
            return Vec2::zeros();
        }
        let d = d2.sqrt();
        let e = if d > 1e-9 {
            r * (1.0 / d)
        } else if dv2 > 1e-18 {
            // Coincident: as if i had run into j along the relative velocity.
            dv * (1.0 / dv2.sqrt())
        } else {
            Vec2::new(1.0, 0.0)
        };
        let mut f = Vec2::zeros();
        if social_in && k.a > 0.0 {
            let dd = dv * k.lambda + e;
            let dl = (dd.x * dd.x + dd.y * dd.y).sqrt();
            let b = k.gamma * dl;
            if b > 1e-12 && d < k.cutoff * b {
                let inv_dl = 1.0 / dl;
                let t = dd * inv_dl;
                let cr = e.x * dd.y - e.y * dd.x;
                let dot = e.x * dd.x + e.y * dd.y;
                // |θ|; the sign comes from `cr`.
                let theta = abs_atan2(cr.abs(), dot);
                let nrm = Vec2::new(-t.y, t.x);
                let base = -d * inv_dl * k.inv_gamma;
                let bt = b * theta;
                let bt2 = bt * bt;
                let fv = fast_exp(base - k.n_prime2 * bt2);
                let fa = fast_exp(base - k.n2 * bt2);
                // sign(θ); exactly head-on, both pass on their right.
                let sgn = if cr > 0.0 { 1.0 } else { -1.0 };
                f += (nrm * (sgn * fa) - t * fv) * k.a;
            }
        }
        if body_in {
            let gap = d - rsum;
            let mut mag = k.body_a * fast_exp((-gap * k.inv_body_b).min(MAX_EXPONENT));
            if gap < 0.0 {
                mag -= k.contact_k * gap;
            }
            f -= e * mag;
        }
        finite_or_zero(f)
    }

    /// Obstacle repulsion on a disc of radius `r` at `p` moving at `v`.
    #[inline]
    fn obstacle_force(k: &Derived, p: Vec2, v: Vec2, r: f64, obstacles: &ObstacleSet) -> Vec2 {
        let mut f = Vec2::zeros();
        if k.obs_a <= 0.0 || obstacles.is_empty() {
            return f;
        }
        obstacles.nearby_points(p, k.obs_threshold + r, |q, dist| {
            let diff = p - q;
            let l = (diff.x * diff.x + diff.y * diff.y).sqrt();
            // Signed centre distance (negative inside) and the outward direction.
            let (signed, dir) = if dist > 0.0 && l > 1e-12 {
                (l, diff * (1.0 / l))
            } else if l > 1e-12 {
                // Inside: the nearest boundary point is the way out.
                (-l, diff * (-1.0 / l))
            } else {
                // Exactly on the boundary: back off the way it came.
                let s = v.norm();
                if s > 1e-12 {
                    (0.0, -v / s)
                } else {
                    return;
                }
            };
            let edge = signed - r;
            if edge < k.obs_threshold {
                f += dir * (k.obs_a * fast_exp((-edge * k.inv_obs_sigma).min(MAX_EXPONENT)));
            }
        });
        finite_or_zero(f)
    }

    /// The goal term toward `preferred`.
    #[inline]
    fn goal_force(k: &Derived, vel: Vec2, preferred: Vec2) -> Vec2 {
        (finite_or_zero(preferred) - vel) * k.goal_gain
    }

    /// The total force on `me` (for the robot's "sfm" policy: the robot driven by the crowd
    /// model): goal, pedestrian/body interaction with every neighbour, and obstacles. No group
    /// term. Always finite.
    pub fn force(&self, me: &Agent, preferred: Vec2, neighbours: &[Agent], obstacles: &ObstacleSet) -> Vec2 {
        let k = &self.consts.1;
        let vel = finite_or_zero(me.vel);
        let r = radius(me);
        let mut f = Self::goal_force(k, vel, preferred);
        f += Self::obstacle_force(k, me.pos, vel, r, obstacles);
        for o in neighbours {
            f += Self::pair(k, me.pos, vel, o.pos, finite_or_zero(o.vel), r + radius(o));
        }
        finite_or_zero(f)
    }
}
