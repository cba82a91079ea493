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

use crate::crowd::Agent;
use crate::geometry::Vec2;
use crate::obstacles::ObstacleSet;
use serde::{Deserialize, Serialize};

mod lanes;

/// Largest exponent fed to `exp`, so deep overlaps give large but finite forces.
const MAX_EXPONENT: f64 = 30.0;

/// Social-force parameters. Forces are per unit mass (m/s²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SfmParams {
    /// Relaxation time τ toward the preferred velocity (s). Default 0.5 (Helbing & Molnár 1995;
    /// PySocialForce `desired_force.relaxation_time`).
    pub relaxation_time: f64,
    /// Factor of the goal term `(v_desired − v)/τ` (dimensionless). Default 1.0 (PySocialForce
    /// `desired_force.factor`).
    pub goal_factor: f64,
    /// Strength A of the pedestrian interaction (m/s²). Default 5.1 (PySocialForce
    /// `social_force.factor`; Moussaïd et al. 2009 fit A = 4.5).
    pub social_factor: f64,
    /// λ, weight of the relative velocity in the interaction vector (s/m). Default 2.0
    /// (Moussaïd et al. 2009; PySocialForce `lambda_importance`).
    pub lambda_importance: f64,
    /// γ, range of the interaction per unit of |D| (m). Default 0.35 (Moussaïd et al. 2009).
    pub gamma: f64,
    /// n, angular width of the sideways (turning) component (dimensionless). Default 2
    /// (Moussaïd et al. 2009).
    pub n: f64,
    /// n', angular width of the braking component (dimensionless). Default 3 (Moussaïd et al.
    /// 2009).
    pub n_prime: f64,
    /// Pairs with `d/B` above this are skipped (dimensionless): the pedestrian force is then
    /// below `A e^{−cutoff}` (2.3e-5 m/s² at the default). Default 12 (ours, a speed cutoff).
    pub social_cutoff: f64,
    /// Strength A_b of the short-range body repulsion `A_b e^{(r_i + r_j − d)/B_b}` (m/s²).
    /// Default 25 (Helbing, Farkas & Vicsek 2000: 2000 N for 80 kg). 0 disables it.
    pub body_factor: f64,
    /// Range B_b of the body repulsion (m). Default 0.08 (Helbing, Farkas & Vicsek 2000).
    pub body_range: f64,
    /// Spring constant of the contact force `k (r_i + r_j − d)` on actual overlap (s⁻², per unit
    /// mass). Default 300. Helbing, Farkas & Vicsek (2000) use k = 1.2e5 kg/s² / 80 kg =
    /// 1500 s⁻², which is unstable with semi-implicit Euler at our 0.05 s sub-step (two agents
    /// give ω² = 2k, stable only for ω dt < 2, i.e. k < 800 s⁻²); 300 keeps a margin of safety.
    pub contact_stiffness: f64,
    /// Strength of the obstacle repulsion (m/s²). Default 10 (PySocialForce
    /// `obstacle_force.factor`).
    pub obstacle_factor: f64,
    /// Range σ of the obstacle repulsion `e^{−d_w/σ}` (m), d_w measured from the disc's edge.
    /// Default 0.2 (PySocialForce `obstacle_force.sigma`; Helbing & Molnár 1995 R = 0.2 m).
    pub obstacle_sigma: f64,
    /// Obstacles farther than this from the disc's edge are ignored (m). Default 3.0
    /// (PySocialForce `obstacle_force.threshold`).
    pub obstacle_threshold: f64,
    /// Factor of the group coherence (attraction to the group's centre) (s⁻²). Default 3.0
    /// (PySocialForce `group_coherence_force.factor`; Moussaïd et al. 2010 β₂ = 3).
    pub group_coherence_factor: f64,
    /// Factor of the repulsion between members of a group (s⁻²). Default 1.0 (PySocialForce
    /// `group_repulsive_force.factor`; Moussaïd et al. 2010 β₃ = 1).
    pub group_repulsion_factor: f64,
    /// Members closer than this repel each other (m, centre distance). Default 0.55
    /// (PySocialForce `group_repulsive_force.threshold`).
    pub group_repulsion_threshold: f64,
    /// Factor of the group gaze term (m/s² per radian). Default 4.0 (PySocialForce
    /// `group_gaze_force.factor`; Moussaïd et al. 2010 β₁ = 4).
    pub group_gaze_factor: f64,
    /// Half-angle of the vision field in which a member keeps the group's centre (degrees).
    /// Default 90 (PySocialForce `group_gaze_force.fov_phi`; Moussaïd et al. 2010).
    pub group_gaze_fov_deg: f64,
    /// Speeds are clamped to this multiple of the agent's preferred speed (dimensionless).
    /// Default 1.3 (PySocialForce `scene.max_speed_multiplier`).
    pub max_speed_factor: f64,
}

impl Default for SfmParams {
    fn default() -> Self {
        Self {
            relaxation_time: 0.5,
            goal_factor: 1.0,
            social_factor: 5.1,
            lambda_importance: 2.0,
            gamma: 0.35,
            n: 2.0,
            n_prime: 3.0,
            social_cutoff: 12.0,
            body_factor: 25.0,
            body_range: 0.08,
            contact_stiffness: 300.0,
            obstacle_factor: 10.0,
            obstacle_sigma: 0.2,
            obstacle_threshold: 3.0,
            group_coherence_factor: 3.0,
            group_repulsion_factor: 1.0,
            group_repulsion_threshold: 0.55,
            group_gaze_factor: 4.0,
            group_gaze_fov_deg: 90.0,
            max_speed_factor: 1.3,
        }
    }
}

/// Sanitised constants derived once from [`SfmParams`].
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

/// A finite, non-negative value or `fallback`.
fn nonneg(x: f64, fallback: f64) -> f64 {
    // `x.is_finite() && x >= 0.0` in two comparisons.
    if (0.0..f64::INFINITY).contains(&x) {
        x
    } else {
        fallback
    }
}

impl Derived {
    fn new(p: &SfmParams) -> Self {
        let d = SfmParams::default();
        let tau = if p.relaxation_time.is_finite() && p.relaxation_time > 0.0 {
            p.relaxation_time
        } else {
            d.relaxation_time
        };
        let lambda = nonneg(p.lambda_importance, d.lambda_importance);
        let gamma = nonneg(p.gamma, d.gamma);
        let cutoff = nonneg(p.social_cutoff, d.social_cutoff);
        let body_b = if p.body_range.is_finite() && p.body_range > 0.0 { p.body_range } else { d.body_range };
        let body_a = nonneg(p.body_factor, d.body_factor);
        let sigma =
            if p.obstacle_sigma.is_finite() && p.obstacle_sigma > 0.0 { p.obstacle_sigma } else { d.obstacle_sigma };
        let fov = nonneg(p.group_gaze_fov_deg, d.group_gaze_fov_deg).min(180.0).to_radians();
        let grep_thr = nonneg(p.group_repulsion_threshold, d.group_repulsion_threshold);
        Self {
            goal_gain: nonneg(p.goal_factor, d.goal_factor) / tau,
            a: nonneg(p.social_factor, d.social_factor),
            lambda,
            gamma,
            inv_gamma: if gamma > 0.0 { 1.0 / gamma } else { 0.0 },
            n2: nonneg(p.n, d.n).powi(2),
            n_prime2: nonneg(p.n_prime, d.n_prime).powi(2),
            cutoff,
            cut_gamma2: (cutoff * gamma) * (cutoff * gamma),
            lambda2: lambda * lambda,
            body_a,
            inv_body_b: 1.0 / body_b,
            body_reach: if body_a > 0.0 { body_b * (1e5f64).ln() } else { 0.0 },
            contact_k: nonneg(p.contact_stiffness, d.contact_stiffness),
            obs_a: nonneg(p.obstacle_factor, d.obstacle_factor),
            inv_obs_sigma: 1.0 / sigma,
            obs_threshold: nonneg(p.obstacle_threshold, d.obstacle_threshold),
            coh: nonneg(p.group_coherence_factor, d.group_coherence_factor),
            grep: nonneg(p.group_repulsion_factor, d.group_repulsion_factor),
            grep_thr2: grep_thr * grep_thr,
            gaze: nonneg(p.group_gaze_factor, d.group_gaze_factor),
            gaze_fov: fov,
            cos_gaze_fov: fov.cos(),
            max_speed_factor: nonneg(p.max_speed_factor, d.max_speed_factor),
        }
    }
}

/// atan(a) / a on a² ∈ [0, 1]: Chebyshev fit of degree 10 in a², highest power first.
/// |a·P(a²) − atan(a)| < 2.4e-10 on [0, 1] (fitted and checked with mpmath; see the tests).
#[allow(clippy::excessive_precision)]
const ATAN_POLY: [f64; 11] = [
    0.001_057_607_438_057_242_1,
    -0.007_030_669_470_424_213,
    0.021_912_945_865_448_392,
    -0.043_928_410_733_267_464,
    0.066_852_815_178_774_237,
    -0.087_850_432_823_628_451,
    0.110_507_712_758_496_61,
    -0.142_785_760_248_079_84,
    0.199_995_581_003_639_82,
    -0.333_333_224_889_115_91,
    0.999_999_999_553_537_62,
];

/// The angle between the vector (x, y) with y ≥ 0 and the x axis, in [0, π]: `y.atan2(x)` to
/// within 3e-10 rad at less than half the cost (a polynomial instead of libm's `atan2`).
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn abs_atan2(y: f64, x: f64) -> f64 {
    let ax = x.abs();
    let (lo, hi) = if y > ax { (ax, y) } else { (y, ax) };
    // Also true for NaN.
    if !(hi > 0.0) {
        return 0.0;
    }
    let a = lo / hi;
    let u = a * a;
    // Estrin's scheme: a shorter dependency chain than Horner's.
    let c = &ATAN_POLY;
    let u2 = u * u;
    let u4 = u2 * u2;
    let u8 = u4 * u4;
    let p01 = c[10] + c[9] * u;
    let p23 = c[8] + c[7] * u;
    let p45 = c[6] + c[5] * u;
    let p67 = c[4] + c[3] * u;
    let p89 = c[2] + c[1] * u;
    let p03 = p01 + p23 * u2;
    let p47 = p45 + p67 * u2;
    let p8a = p89 + c[0] * u2;
    let p = p03 + p47 * u4 + p8a * u8;
    let mut r = a * p;
    if y > ax {
        r = std::f64::consts::FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = std::f64::consts::PI - r;
    }
    r
}

/// `x.exp()` to within 1e-13 relative (tested), cheaper than libm's, which also handles `errno`:
/// `2^k · e^r` with |r| ≤ ln2/2 and e^r by its Taylor polynomial of degree 11 (truncation
/// below 7e-15), evaluated with Estrin's scheme. 0 for NaN and x < −700; x is capped at 700.
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn fast_exp(x: f64) -> f64 {
    #[allow(clippy::excessive_precision)]
    const LN2_HI: f64 = 0.693_147_180_369_123_8; // ln 2 with the low 32 bits zero
    #[allow(clippy::excessive_precision)]
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5·2^52: adding it rounds to an integer

    // Also true for NaN.
    if !(x > -700.0) {
        return 0.0;
    }
    let x = x.min(700.0);
    let kf = (x * std::f64::consts::LOG2_E + ROUND) - ROUND;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let q0 = 1.0 + r;
    let q1 = 1.0 / 2.0 + r * (1.0 / 6.0);
    let q2 = 1.0 / 24.0 + r * (1.0 / 120.0);
    let q3 = 1.0 / 720.0 + r * (1.0 / 5040.0);
    let q4 = 1.0 / 40_320.0 + r * (1.0 / 362_880.0);
    let q5 = 1.0 / 3_628_800.0 + r * (1.0 / 39_916_800.0);
    let p = (q0 + q1 * r2) + (q2 + q3 * r2) * r4 + (q4 + q5 * r2) * r8;
    // kf ∈ [−1010, 1010]: 2^kf is a normal number or (below −1022) flushes toward 0 via two steps.
    let k = kf as i64;
    let half = k / 2;
    let s1 = f64::from_bits(((half + 1023) as u64) << 52);
    let s2 = f64::from_bits(((k - half + 1023) as u64) << 52);
    p * s1 * s2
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

    /// Advances `agents` by one sub-step `dt` (semi-implicit Euler: v += F dt, clamp |v| to
    /// max_speed_factor * v_pref, p += v dt).
    /// preferred[i]: agent i's desired velocity (desired direction * desired speed; zero = wants
    /// to stand). groups[i]: agents with the same Some(id) form a group (group force). others:
    /// agents that repel but are not moved (the robot when visible).
    pub fn step(
        &mut self,
        agents: &mut [Agent],
        preferred: &[Vec2],
        groups: &[Option<u32>],
        others: &[Agent],
        obstacles: &ObstacleSet,
        dt: f64,
    ) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let k = &self.consts.1;
        let n = agents.len();
        self.agent_lanes.resize(n);
        // Structure of arrays, and the goal term.
        {
            let lanes::AgentLanes { px, py, vx, vy, r, vmax, fx, fy, .. } = &mut *self.agent_lanes;
            let (px, py, vx, vy) = (&mut px[..n], &mut py[..n], &mut vx[..n], &mut vy[..n]);
            let (r, vmax, fx, fy) = (&mut r[..n], &mut vmax[..n], &mut fx[..n], &mut fy[..n]);
            for (i, a) in agents.iter_mut().enumerate() {
                a.vel = finite_or_zero(a.vel);
                (px[i], py[i]) = (a.pos.x, a.pos.y);
                (vx[i], vy[i]) = (a.vel.x, a.vel.y);
                r[i] = radius(a);
                vmax[i] = k.max_speed_factor * nonneg(a.v_pref, 0.0);
                let pref = preferred.get(i).copied().unwrap_or_else(Vec2::zeros);
                let f = Self::goal_force(k, a.vel, pref);
                (fx[i], fy[i]) = (f.x, f.y);
            }
        }
        // Obstacles.
        if k.obs_a > 0.0 && !obstacles.is_empty() {
            self.obstacle_terms(agents, preferred, obstacles);
        }
        let k = &self.consts.1;
        let l = &mut self.agent_lanes;
        // The robot and other unmoved agents.
        if !others.is_empty() {
            for (i, a) in agents.iter().enumerate() {
                let mut f = Vec2::new(l.fx[i], l.fy[i]);
                for o in others {
                    f += Self::pair(k, a.pos, a.vel, o.pos, finite_or_zero(o.vel), l.r[i] + radius(o));
                }
                (l.fx[i], l.fy[i]) = (f.x, f.y);
            }
        }
        // Pairwise terms, once per unordered pair.
        self.pair_forces(n);
        let has_groups = groups.iter().take(n).any(Option::is_some);
        if has_groups {
            self.scatter_pairs::<true>(agents, groups);
            self.group_forces(agents, preferred, groups);
        } else {
            self.scatter_pairs::<false>(agents, groups);
        }
        // Semi-implicit Euler with the speed clamp.
        let l = &mut self.agent_lanes;
        lanes::integrate(self.isa, l, dt);
        let (px, py, vx, vy) = (&l.px[..n], &l.py[..n], &l.vx[..n], &l.vy[..n]);
        for (i, a) in agents.iter_mut().enumerate() {
            a.pos = Vec2::new(px[i], py[i]);
            a.vel = Vec2::new(vx[i], vy[i]);
        }
    }

    /// The obstacle term of every agent (positions, velocities and radii already in the lanes) into
    /// `self.agent_lanes.ox`, `oy`, as [`Self::obstacle_force`] computes it, added to the forces
    /// (which hold the goal term).
    fn obstacle_terms(&mut self, agents: &[Agent], preferred: &[Vec2], obstacles: &ObstacleSet) {
        let k = &self.consts.1;
        let l = &mut self.agent_lanes;
        if lanes::obstacles(self.isa, k, obstacles.polygons(), l) > 0 {
            // Someone exactly on a boundary: the scalar reference backs off along the velocity.
            for (i, a) in agents.iter().enumerate() {
                let o = Self::obstacle_force(k, a.pos, a.vel, l.r[i], obstacles);
                let pref = preferred.get(i).copied().unwrap_or_else(Vec2::zeros);
                let f = Self::goal_force(k, a.vel, pref) + o;
                (l.ox[i], l.oy[i], l.fx[i], l.fy[i]) = (o.x, o.y, f.x, f.y);
            }
        }
    }

    /// The pedestrian and body terms of every unordered pair (i < j, row by row) of the first
    /// `n` agent lanes into `self.pair_lanes.fx`, `fy`, by the lane kernel.
    fn pair_forces(&mut self, n: usize) {
        let k = &self.consts.1;
        let l = &mut self.pair_lanes;
        let a = &self.agent_lanes;
        l.resize(n);
        if lanes::pairs(self.isa, k, a, l, n) > 0 {
            // Coincident agents: the scalar reference picks a direction from the velocities.
            for p in 0..l.count() {
                let f = lanes::pair_scalar(k, a, l.i[p] as usize, l.j[p] as usize);
                (l.fx[p], l.fy[p]) = (f.x, f.y);
            }
        }
    }

    /// Adds the pair forces of `self.pair_lanes` (and, with `GROUPS`, the group repulsion) to the
    /// agents' forces, in the order of the scalar pair loop.
    #[inline(always)]
    fn scatter_pairs<const GROUPS: bool>(&mut self, agents: &[Agent], groups: &[Option<u32>]) {
        let k = &self.consts.1;
        let n = agents.len();
        let l = &mut self.pair_lanes;
        if GROUPS {
            // The group repulsion joins each pair's force before it is accumulated.
            let group_of = |i: usize| groups.get(i).copied().flatten();
            let mut p = 0;
            for i in 0..n {
                let gi = group_of(i);
                for j in i + 1..n {
                    if gi.is_some() && gi == group_of(j) {
                        let r = agents[i].pos - agents[j].pos;
                        if r.norm_squared() <= k.grep_thr2 {
                            let g = finite_or_zero(r * k.grep);
                            l.fx[p] += g.x;
                            l.fy[p] += g.y;
                        }
                    }
                    p += 1;
                }
            }
        }
        lanes::scatter_pairs(l, &mut self.agent_lanes, n);
    }

    /// The scalar reference of [`Self::step`]: every term by [`Self::pair`] and
    /// [`Self::obstacle_force`], the pair loop row by row. The lane kernels must reproduce it bit
    /// for bit.
    #[cfg(test)]
    fn step_scalar(
        &mut self,
        agents: &mut [Agent],
        preferred: &[Vec2],
        groups: &[Option<u32>],
        others: &[Agent],
        obstacles: &ObstacleSet,
        dt: f64,
    ) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let k = self.consts.1;
        let n = agents.len();
        for a in agents.iter_mut() {
            a.vel = finite_or_zero(a.vel);
        }
        let radii: Vec<f64> = agents.iter().map(radius).collect();
        let mut forces: Vec<Vec2> = agents
            .iter()
            .zip(&radii)
            .enumerate()
            .map(|(i, (a, &r))| {
                let pref = preferred.get(i).copied().unwrap_or_else(Vec2::zeros);
                let mut f = Self::goal_force(&k, a.vel, pref);
                f += Self::obstacle_force(&k, a.pos, a.vel, r, obstacles);
                for o in others {
                    f += Self::pair(&k, a.pos, a.vel, o.pos, finite_or_zero(o.vel), r + radius(o));
                }
                f
            })
            .collect();
        let group_of = |i: usize| groups.get(i).copied().flatten();
        for i in 0..n {
            let ai = agents[i];
            let gi = group_of(i);
            let mut fi = Vec2::zeros();
            for j in i + 1..n {
                let aj = &agents[j];
                let mut f = Self::pair(&k, ai.pos, ai.vel, aj.pos, aj.vel, radii[i] + radii[j]);
                if gi.is_some() && gi == group_of(j) {
                    let r = ai.pos - aj.pos;
                    if r.norm_squared() <= k.grep_thr2 {
                        f += finite_or_zero(r * k.grep);
                    }
                }
                fi += f;
                forces[j] -= f;
            }
            forces[i] += fi;
        }
        // The group terms (shared with the fast path) act on the lanes' forces.
        let l = &mut self.agent_lanes;
        l.resize(n);
        for (i, f) in forces.iter().enumerate() {
            (l.fx[i], l.fy[i]) = (f.x, f.y);
        }
        if groups.iter().take(n).any(Option::is_some) {
            self.group_forces(agents, preferred, groups);
        }
        let l = &self.agent_lanes;
        for (i, a) in agents.iter_mut().enumerate() {
            let mut v = a.vel + finite_or_zero(Vec2::new(l.fx[i], l.fy[i])) * dt;
            let vmax = k.max_speed_factor * nonneg(a.v_pref, 0.0);
            let s2 = v.norm_squared();
            if s2 > vmax * vmax {
                let s = s2.sqrt();
                v = if s.is_finite() && s > 0.0 { v * (vmax / s) } else { Vec2::zeros() };
            }
            a.vel = finite_or_zero(v);
            a.pos += a.vel * dt;
        }
    }

    /// Coherence and gaze terms, added to the agents' forces (group repulsion is in the pair loop).
    fn group_forces(&mut self, agents: &[Agent], preferred: &[Vec2], groups: &[Option<u32>]) {
        let k = self.consts.1;
        let n = agents.len();
        let group_of = |i: usize| groups.get(i).copied().flatten();
        self.group_sum.clear();
        self.group_sum.resize(n, (Vec2::zeros(), 0));
        for i in 0..n {
            let Some(g) = group_of(i) else { continue };
            if self.group_sum[i].1 > 0 {
                continue; // Already filled as a member of an earlier agent's group.
            }
            let mut sum = Vec2::zeros();
            let mut count = 0u32;
            for (j, a) in agents.iter().enumerate().skip(i) {
                if group_of(j) == Some(g) {
                    sum += a.pos;
                    count += 1;
                }
            }
            for j in i..n {
                if group_of(j) == Some(g) {
                    self.group_sum[j] = (sum, count);
                }
            }
        }
        for (i, a) in agents.iter().enumerate() {
            let (sum, count) = self.group_sum[i];
            if count < 2 {
                continue;
            }
            let mut f = Vec2::zeros();
            let c = sum / f64::from(count);
            // Coherence: pedsim_ros' softened attraction, active beyond (N − 1)/2 m.
            let to_c = c - a.pos;
            let dist = to_c.norm();
            let threshold = f64::from(count - 1) / 2.0;
            f += to_c * (k.coh * 0.5 * ((dist - threshold).tanh() + 1.0));
            // Gaze: keep the other members' centre within the vision field.
            let pref = finite_or_zero(preferred.get(i).copied().unwrap_or_else(Vec2::zeros));
            let ps = pref.norm();
            if k.gaze > 0.0 && ps > 1e-12 {
                let dir = pref / ps;
                let others = (sum - a.pos) / f64::from(count - 1) - a.pos;
                let ol = others.norm();
                if ol > 1e-12 {
                    let cos = dir.dot(&others) / ol;
                    if cos < k.cos_gaze_fov {
                        let alpha = cos.clamp(-1.0, 1.0).acos() - k.gaze_fov;
                        if alpha > 0.0 {
                            f -= dir * (k.gaze * alpha);
                        }
                    }
                }
            }
            let f = finite_or_zero(f);
            self.agent_lanes.fx[i] += f.x;
            self.agent_lanes.fy[i] += f.y;
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacles::Polygon;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const DT: f64 = 0.05;

    fn agent(x: f64, y: f64) -> Agent {
        Agent { pos: Vec2::new(x, y), vel: Vec2::zeros(), radius: 0.3, v_pref: 1.0 }
    }

    /// Preferred velocity toward `goal`, slowing within 0.5 m as `Human::preferred_velocity`.
    fn toward(a: &Agent, goal: Vec2) -> Vec2 {
        let to = goal - a.pos;
        let d = to.norm();
        if d < 1e-3 {
            Vec2::zeros()
        } else {
            to / d * a.v_pref.min(d / 0.5)
        }
    }

    /// What one simulated run measured.
    #[derive(Debug, Default)]
    struct Run {
        /// Smallest centre distance minus sum of radii over all pairs and sub-steps (m).
        min_gap: f64,
        /// Largest |v| / v_pref seen.
        max_speed_ratio: f64,
        /// Largest distance of any agent to its goal at the end (m).
        max_goal_dist: f64,
        /// Mean pairwise centre distance over the run (m).
        mean_pair_dist: f64,
    }

    /// Runs `agents` toward `goals` for `duration` seconds in sub-steps of `DT`.
    fn simulate(
        model: &mut SocialForce,
        agents: &mut [Agent],
        goals: &[Vec2],
        groups: &[Option<u32>],
        obstacles: &ObstacleSet,
        duration: f64,
    ) -> Run {
        let mut run = Run { min_gap: f64::INFINITY, ..Run::default() };
        let mut preferred = vec![Vec2::zeros(); agents.len()];
        let steps = (duration / DT).round() as usize;
        let (mut pair_sum, mut pair_count) = (0.0, 0usize);
        for _ in 0..steps {
            for (p, (a, g)) in preferred.iter_mut().zip(agents.iter().zip(goals)) {
                *p = toward(a, *g);
            }
            model.step(agents, &preferred, groups, &[], obstacles, DT);
            for (i, a) in agents.iter().enumerate() {
                run.max_speed_ratio = run.max_speed_ratio.max(a.vel.norm() / a.v_pref);
                for b in &agents[i + 1..] {
                    let d = (a.pos - b.pos).norm();
                    run.min_gap = run.min_gap.min(d - a.radius - b.radius);
                    pair_sum += d;
                    pair_count += 1;
                }
            }
        }
        run.mean_pair_dist = pair_sum / pair_count.max(1) as f64;
        run.max_goal_dist = agents.iter().zip(goals).map(|(a, g)| (a.pos - g).norm()).fold(0.0, f64::max);
        run
    }

    /// CrowdNav-style circle crossing: `n` agents on a circle of radius 4 m walking to the
    /// antipode, with small seeded noise on the start angle and radius.
    fn circle_crossing(n: usize, seed: u64) -> (Vec<Agent>, Vec<Vec2>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut agents = Vec::with_capacity(n);
        let mut goals = Vec::with_capacity(n);
        for k in 0..n {
            let angle = std::f64::consts::TAU * k as f64 / n as f64 + rng.random_range(-0.05..0.05);
            let r = 4.0 + rng.random_range(-0.1..0.1);
            let p = Vec2::new(angle.cos(), angle.sin()) * r;
            agents.push(agent(p.x, p.y));
            goals.push(-p);
        }
        (agents, goals)
    }

    fn no_groups(n: usize) -> Vec<Option<u32>> {
        vec![None; n]
    }

    /// Every instruction set the lane kernels can run with on this CPU.
    fn isas() -> Vec<lanes::Isa> {
        let all = lanes::Isa::available();
        println!("instruction sets tested: {all:?}");
        all
    }

    /// Puts `agents` into the model's agent lanes, as `step` does.
    fn load_lanes(m: &mut SocialForce, agents: &[Agent]) {
        let l = &mut m.agent_lanes;
        l.resize(agents.len());
        for (i, a) in agents.iter().enumerate() {
            (l.px[i], l.py[i], l.vx[i], l.vy[i], l.r[i]) = (a.pos.x, a.pos.y, a.vel.x, a.vel.y, radius(a));
        }
    }

    fn same_bits(a: Vec2, b: Vec2) -> bool {
        a.x.to_bits() == b.x.to_bits() && a.y.to_bits() == b.y.to_bits()
    }

    #[test]
    fn lane_math_is_the_scalar_math_bit_for_bit() {
        for i in 0..=200_000 {
            let x = -800.0 + 1600.0 * i as f64 / 200_000.0;
            assert_eq!(lanes::exp_lane(x).to_bits(), fast_exp(x).to_bits(), "exp({x})");
            let phi = std::f64::consts::PI * i as f64 / 200_000.0;
            let (y, x) = (phi.sin().abs(), phi.cos());
            assert_eq!(lanes::abs_atan2_lane(y, x).to_bits(), abs_atan2(y, x).to_bits(), "atan2({y}, {x})");
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -700.0, 700.0, 1e300, -0.0] {
            assert_eq!(lanes::exp_lane(x).to_bits(), fast_exp(x).to_bits(), "exp({x})");
        }
        for (y, x) in [(0.0, 0.0), (0.0, -1.0), (1.0, 0.0), (f64::NAN, 1.0), (1.0, f64::NAN), (0.0, f64::INFINITY)] {
            assert_eq!(lanes::abs_atan2_lane(y, x).to_bits(), abs_atan2(y, x).to_bits(), "atan2({y}, {x})");
        }
    }

    /// Agents scattered around and into `obstacles`, some coincident, on a vertex, on an edge,
    /// overlapping or far away, with random velocities.
    fn awkward_agents(rng: &mut ChaCha8Rng, n: usize) -> Vec<Agent> {
        (0..n)
            .map(|i| {
                let mut a = agent(rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0));
                a.vel = Vec2::new(rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5));
                a.radius = rng.random_range(0.2..0.4);
                match i % 9 {
                    0 => a.pos = Vec2::new(-3.0, 1.9), // a wall's corner
                    1 => a.pos = Vec2::new(0.5, 2.1),  // on the wall's top face
                    2 => a.pos = Vec2::new(0.2, 2.0),  // inside the wall
                    3 => a.pos = Vec2::new(20.0, -30.0),
                    _ => {}
                }
                a
            })
            .collect()
    }

    fn awkward_obstacles() -> ObstacleSet {
        ObstacleSet::new(vec![
            Polygon::from_segment(Vec2::new(-3.0, 2.0), Vec2::new(3.0, 2.0), 0.2).unwrap(),
            Polygon::new(vec![
                Vec2::new(-1.0, -3.0),
                Vec2::new(1.0, -3.0),
                Vec2::new(1.0, -1.5),
                Vec2::new(0.0, -2.2),
                Vec2::new(-1.0, -1.5),
            ])
            .unwrap(),
            Polygon::new(vec![Vec2::new(2.5, -1.0), Vec2::new(3.5, 0.5), Vec2::new(2.0, 0.2)]).unwrap(),
            // Twelve vertices: more than the kernels unroll.
            Polygon::new(
                (0..12)
                    .map(|i| {
                        let a = std::f64::consts::TAU * i as f64 / 12.0;
                        Vec2::new(-3.0 + 0.8 * a.cos(), -2.5 + 0.5 * a.sin())
                    })
                    .collect(),
            )
            .unwrap(),
        ])
    }

    #[test]
    fn obstacle_lanes_match_the_scalar_force_bit_for_bit() {
        let obstacles = awkward_obstacles();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for isa in isas() {
            let mut m = SocialForce::new(SfmParams::default());
            m.isa = isa;
            for round in 0..200 {
                let mut agents = awkward_agents(&mut rng, 1 + round % 23);
                if round == 7 {
                    agents[0].pos = Vec2::new(f64::NAN, 0.0);
                    agents[1].vel = Vec2::zeros(); // exactly on the boundary and at rest
                }
                load_lanes(&mut m, &agents);
                m.obstacle_terms(&agents, &[], &obstacles);
                for (i, a) in agents.iter().enumerate() {
                    let want = SocialForce::obstacle_force(&m.consts.1, a.pos, a.vel, radius(a), &obstacles);
                    let got = Vec2::new(m.agent_lanes.ox[i], m.agent_lanes.oy[i]);
                    assert!(same_bits(got, want), "{isa:?} agent {a:?}: {got:?} vs {want:?}");
                }
            }
        }
    }

    #[test]
    fn pair_lanes_match_the_scalar_pair_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for isa in isas() {
            for params in
                [SfmParams::default(), SfmParams { body_factor: 0.0, social_factor: 0.0, ..SfmParams::default() }]
            {
                let mut m = SocialForce::new(params);
                m.isa = isa;
                for round in 0..200 {
                    let mut agents = awkward_agents(&mut rng, 1 + round % 23);
                    if agents.len() > 5 {
                        agents[5].pos = agents[4].pos; // coincident
                        if round % 2 == 0 {
                            agents[5].vel = agents[4].vel; // ... and at rest relative to each other
                        }
                    }
                    load_lanes(&mut m, &agents);
                    m.pair_forces(agents.len());
                    let mut p = 0;
                    for i in 0..agents.len() {
                        for j in i + 1..agents.len() {
                            let (a, b) = (&agents[i], &agents[j]);
                            let want =
                                SocialForce::pair(&m.consts.1, a.pos, a.vel, b.pos, b.vel, radius(a) + radius(b));
                            let got = Vec2::new(m.pair_lanes.fx[p], m.pair_lanes.fy[p]);
                            assert!(same_bits(got, want), "{isa:?} pair {a:?} {b:?}: {got:?} vs {want:?}");
                            p += 1;
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn step_is_the_scalar_reference_bit_for_bit() {
        // Walls, groups, a visible robot, crowds of every size up to 24, over whole episodes.
        let obstacles = awkward_obstacles();
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        for isa in isas() {
            for n in [1, 2, 3, 5, 7, 8, 9, 16, 24] {
                let mut fast = SocialForce::new(SfmParams::default());
                fast.isa = isa;
                let mut reference = SocialForce::new(SfmParams::default());
                let mut agents = awkward_agents(&mut rng, n);
                let goals: Vec<Vec2> = agents.iter().map(|a| -a.pos).collect();
                let groups: Vec<Option<u32>> = (0..n).map(|i| (i % 3 == 0).then_some((i % 2) as u32)).collect();
                let robot = [Agent { vel: Vec2::new(0.5, 0.0), ..agent(-2.0, 0.0) }];
                let mut expected = agents.clone();
                for step in 0..300 {
                    let preferred: Vec<Vec2> = agents.iter().zip(&goals).map(|(a, g)| toward(a, *g)).collect();
                    let groups = if step % 2 == 0 { &groups[..] } else { &[] };
                    fast.step(&mut agents, &preferred, groups, &robot, &obstacles, DT);
                    reference.step_scalar(&mut expected, &preferred, groups, &robot, &obstacles, DT);
                    for (a, b) in agents.iter().zip(&expected) {
                        assert!(same_bits(a.pos, b.pos) && same_bits(a.vel, b.vel), "{isa:?} n {n} step {step}");
                    }
                }
            }
        }
    }

    #[test]
    fn fast_math_matches_libm() {
        let mut worst_atan: f64 = 0.0;
        let mut worst_exp: f64 = 0.0;
        for i in 0..=20_000 {
            let phi = std::f64::consts::PI * i as f64 / 20_000.0;
            for scale in [1e-6, 1.0, 3e4] {
                let (y, x) = (phi.sin() * scale, phi.cos() * scale);
                worst_atan = worst_atan.max((abs_atan2(y.abs(), x) - y.abs().atan2(x)).abs());
            }
            let x = -60.0 + 90.0 * i as f64 / 20_000.0;
            worst_exp = worst_exp.max((fast_exp(x) / x.exp() - 1.0).abs());
        }
        assert!(worst_atan < 3e-10, "atan error {worst_atan:e}");
        assert!(worst_exp < 1e-13, "exp error {worst_exp:e}");
        assert_eq!(abs_atan2(0.0, 0.0), 0.0);
        assert_eq!(fast_exp(f64::NAN), 0.0);
        assert_eq!(fast_exp(-1e9), 0.0);
        assert!(fast_exp(1e9).is_finite());
        assert!((fast_exp(-705.0) - (-705.0f64).exp()).abs() < 1e-300);
    }

    #[test]
    fn lone_agent_relaxes_to_preferred_velocity_with_tau() {
        let params = SfmParams::default();
        let tau = params.relaxation_time;
        let mut m = SocialForce::new(params);
        let mut agents = [agent(0.0, 0.0)];
        let pref = [Vec2::new(1.0, 0.0)];
        let mut t = 0.0;
        for k in 1..=60 {
            m.step(&mut agents, &pref, &[None], &[], &ObstacleSet::default(), DT);
            t += DT;
            // Semi-implicit Euler of dv/dt = (v0 − v)/τ: v_k = 1 − (1 − dt/τ)^k exactly.
            let exact = 1.0 - (1.0 - DT / tau).powi(k);
            assert!((agents[0].vel.x - exact).abs() < 1e-12);
            assert!(agents[0].vel.y.abs() < 1e-15);
            // ... which follows the continuous 1 − e^{−t/τ} closely.
            assert!((agents[0].vel.x - (1.0 - (-t / tau).exp())).abs() < 0.04);
        }
        // After one τ it has covered 1 − 1/e of the way; after 6 τ it walks at v_pref.
        assert!((agents[0].vel.x - 1.0).abs() < 1e-2);
        // Wanting to stand brings it to rest with the same time constant.
        for _ in 0..10 {
            m.step(&mut agents, &[Vec2::zeros()], &[None], &[], &ObstacleSet::default(), DT);
        }
        assert!((agents[0].vel.x - (1.0 - DT / tau).powi(10)).abs() < 1e-2);
    }

    #[test]
    fn agent_walking_at_a_wall_is_repelled_and_never_enters_it() {
        // A wall across the path: its face is at y = 1.9; the agent walks +y at full speed.
        let wall = Polygon::from_segment(Vec2::new(-3.0, 2.0), Vec2::new(3.0, 2.0), 0.2).unwrap();
        let obstacles = ObstacleSet::new(vec![wall]);
        for v_pref in [0.5, 1.0, 1.5] {
            let mut m = SocialForce::new(SfmParams::default());
            let mut a = agent(0.0, -1.0);
            a.v_pref = v_pref;
            a.vel = Vec2::new(0.0, v_pref);
            let mut agents = [a];
            let goal = Vec2::new(0.0, 5.0);
            let mut closest = f64::INFINITY;
            for _ in 0..400 {
                let start = agents[0].pos;
                let pref = [toward(&agents[0], goal)];
                m.step(&mut agents, &pref, &[None], &[], &obstacles, DT);
                let end = agents[0].pos;
                assert!(!obstacles.swept_disc_hits(start, end, 0.3), "entered at v_pref {v_pref}");
                closest = closest.min(obstacles.distance(end) - 0.3);
            }
            // It is held off the wall, well clear of it, and has come to rest there.
            assert!(closest > 0.05, "v_pref {v_pref}: closest {closest}");
            assert!(agents[0].vel.norm() < 1e-3);
            assert!(agents[0].pos.y < 1.6);
        }
    }

    #[test]
    fn agent_inside_an_obstacle_is_pushed_out() {
        let block = Polygon::from_segment(Vec2::new(-1.0, 0.0), Vec2::new(1.0, 0.0), 1.0).unwrap();
        let obstacles = ObstacleSet::new(vec![block]);
        let mut m = SocialForce::new(SfmParams::default());
        let mut agents = [agent(0.3, 0.2)];
        for _ in 0..100 {
            m.step(&mut agents, &[Vec2::zeros()], &[None], &[], &obstacles, DT);
            assert!(agents[0].pos.x.is_finite() && agents[0].pos.y.is_finite());
        }
        assert!(obstacles.distance(agents[0].pos) > 0.3, "{:?}", agents[0].pos);
    }

    #[test]
    fn pedestrian_force_brakes_and_turns_away() {
        let m = SocialForce::new(SfmParams::default());
        let mut me = agent(0.0, 0.0);
        me.vel = Vec2::new(1.0, 0.0);
        // Someone standing ahead, slightly to the left: slow down and sidestep to the right.
        let other = agent(2.0, 0.2);
        let f = m.force(&me, me.vel, &[other], &ObstacleSet::default());
        assert!(f.x < 0.0 && f.y < 0.0, "{f:?}");
        // Mirror image: to the right, sidestep left.
        let f = m.force(&me, me.vel, &[agent(2.0, -0.2)], &ObstacleSet::default());
        assert!(f.x < 0.0 && f.y > 0.0, "{f:?}");
        // Exactly head-on: pass on the right.
        let f = m.force(&me, me.vel, &[agent(2.0, 0.0)], &ObstacleSet::default());
        assert!(f.x < 0.0 && f.y < 0.0, "{f:?}");
        // Far behind and walking the same way: nothing.
        let mut behind = agent(-20.0, 0.0);
        behind.vel = me.vel;
        assert_eq!(m.force(&me, me.vel, &[behind], &ObstacleSet::default()), Vec2::zeros());
    }

    #[test]
    fn pair_forces_obey_newtons_third_law() {
        let k = Derived::new(&SfmParams::default());
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..1000 {
            let mut v = || Vec2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
            let (pi, vi, pj, vj) = (v(), v(), v(), v());
            let fij = SocialForce::pair(&k, pi, vi, pj, vj, 0.6);
            let fji = SocialForce::pair(&k, pj, vj, pi, vi, 0.6);
            assert!((fij + fji).norm() <= 1e-9 * (1.0 + fij.norm()), "{fij:?} {fji:?}");
        }
    }

    #[test]
    fn step_applies_the_force_of_force() {
        // `force` (the robot's policy) and `step` agree on the same situation.
        let wall = Polygon::from_segment(Vec2::new(-3.0, 1.0), Vec2::new(3.0, 1.0), 0.2).unwrap();
        let obstacles = ObstacleSet::new(vec![wall]);
        let m0 = SocialForce::new(SfmParams::default());
        let mut a = agent(0.0, 0.0);
        a.vel = Vec2::new(0.3, 0.2);
        let mut b = agent(1.2, 0.4);
        b.vel = Vec2::new(-0.5, 0.0);
        let pref = Vec2::new(0.5, 0.0);
        let f = m0.force(&a, pref, &[b], &obstacles);
        let mut m = SocialForce::new(SfmParams::default());
        let mut agents = [a];
        m.step(&mut agents, &[pref], &[None], &[b], &obstacles, DT);
        let expected = a.vel + f * DT;
        assert!(expected.norm() < 1.3);
        assert!((agents[0].vel - expected).norm() < 1e-12);
        assert!((agents[0].pos - (a.pos + expected * DT)).norm() < 1e-12);
    }

    #[test]
    fn head_on_agents_deflect_and_pass_without_overlap() {
        for offset in [0.0, 0.05, -0.2] {
            let mut m = SocialForce::new(SfmParams::default());
            let mut agents = [agent(-4.0, 0.0), agent(4.0, offset)];
            let goals = [Vec2::new(4.0, 0.0), Vec2::new(-4.0, offset)];
            let mut max_lateral: f64 = 0.0;
            let mut min_gap = f64::INFINITY;
            let mut preferred = [Vec2::zeros(); 2];
            for _ in 0..400 {
                for (p, (a, g)) in preferred.iter_mut().zip(agents.iter().zip(&goals)) {
                    *p = toward(a, *g);
                }
                m.step(&mut agents, &preferred, &no_groups(2), &[], &ObstacleSet::default(), DT);
                min_gap = min_gap.min((agents[0].pos - agents[1].pos).norm() - 0.6);
                max_lateral = max_lateral.max(agents[0].pos.y.abs());
            }
            assert!(min_gap > 0.0, "offset {offset}: overlap {min_gap}");
            assert!(max_lateral > 0.1, "offset {offset}: no deflection");
            for (a, g) in agents.iter().zip(&goals) {
                assert!((a.pos - g).norm() < 0.05, "offset {offset}: {:?} not at {g:?}", a.pos);
            }
        }
    }

    #[test]
    fn circle_crossing_of_20_keeps_discs_apart() {
        let mut worst = f64::INFINITY;
        let mut worst_speed: f64 = 0.0;
        let mut worst_goal: f64 = 0.0;
        for seed in 0..20 {
            let (mut agents, goals) = circle_crossing(20, seed);
            let mut m = SocialForce::new(SfmParams::default());
            let run = simulate(&mut m, &mut agents, &goals, &no_groups(20), &ObstacleSet::default(), 40.0);
            worst = worst.min(run.min_gap);
            worst_speed = worst_speed.max(run.max_speed_ratio);
            worst_goal = worst_goal.max(run.max_goal_dist);
        }
        // Measured over 100 seeds: the smallest gap between two discs is 0.09 m.
        assert!(worst > 0.05, "min gap {worst}");
        assert!(worst_speed <= 1.3 + 1e-12, "speed ratio {worst_speed}");
        // Everybody arrives (near) their goal.
        assert!(worst_goal < 0.3, "goal distance {worst_goal}");
    }

    #[test]
    fn speed_never_exceeds_the_clamp() {
        // Pushy start: agents packed tightly, some overlapping, in a corridor.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let walls = ObstacleSet::new(vec![
            Polygon::from_segment(Vec2::new(-5.0, 1.0), Vec2::new(5.0, 1.0), 0.2).unwrap(),
            Polygon::from_segment(Vec2::new(-5.0, -1.0), Vec2::new(5.0, -1.0), 0.2).unwrap(),
        ]);
        let mut agents: Vec<Agent> = (0..12)
            .map(|i| {
                let mut a = agent(-2.0 + 0.35 * i as f64, rng.random_range(-0.5..0.5));
                a.v_pref = rng.random_range(0.5..1.5);
                a
            })
            .collect();
        let goals: Vec<Vec2> = (0..12).map(|i| Vec2::new(if i % 2 == 0 { 6.0 } else { -6.0 }, 0.0)).collect();
        let mut m = SocialForce::new(SfmParams::default());
        let run = simulate(&mut m, &mut agents, &goals, &no_groups(12), &walls, 20.0);
        assert!(run.max_speed_ratio <= 1.3 + 1e-12, "{}", run.max_speed_ratio);
        assert!(run.max_speed_ratio > 1.0, "the clamp was never needed: {}", run.max_speed_ratio);
    }

    /// Three walkers with different preferred speeds, side by side, walking 12 m.
    fn trio(groups: &[Option<u32>]) -> Run {
        let mut agents = [agent(0.0, -0.8), agent(0.0, 0.0), agent(0.0, 0.8)];
        for (a, v) in agents.iter_mut().zip([0.8, 1.0, 1.2]) {
            a.v_pref = v;
        }
        let goals = [Vec2::new(12.0, -0.8), Vec2::new(12.0, 0.0), Vec2::new(12.0, 0.8)];
        let mut m = SocialForce::new(SfmParams::default());
        simulate(&mut m, &mut agents, &goals, groups, &ObstacleSet::default(), 12.0)
    }

    #[test]
    fn a_group_stays_closer_together_than_strangers() {
        let strangers = trio(&[None, None, None]);
        let group = trio(&[Some(4), Some(4), Some(4)]);
        assert!(
            group.mean_pair_dist < 0.8 * strangers.mean_pair_dist,
            "group {} vs strangers {}",
            group.mean_pair_dist,
            strangers.mean_pair_dist
        );
        assert!(group.min_gap > 0.0, "group members overlap: {}", group.min_gap);
        // Lone members of distinct groups feel no group force at all.
        let singles = trio(&[Some(1), Some(2), None]);
        assert_eq!(singles.mean_pair_dist, strangers.mean_pair_dist);
        assert_eq!(singles.min_gap, strangers.min_gap);
    }

    #[test]
    fn degenerate_inputs_neither_panic_nor_poison() {
        let block = Polygon::from_segment(Vec2::new(-1.0, 0.0), Vec2::new(1.0, 0.0), 1.0).unwrap();
        let obstacles = ObstacleSet::new(vec![block]);
        let mut m = SocialForce::new(SfmParams::default());
        // Coincident agents at rest, one exactly on the obstacle's boundary.
        let mut agents = [agent(2.0, 2.0), agent(2.0, 2.0), agent(1.0, 0.0), agent(0.0, 0.0)];
        for _ in 0..200 {
            m.step(&mut agents, &[Vec2::zeros(); 4], &[Some(1); 4], &[], &obstacles, DT);
        }
        for a in &agents {
            assert!(a.pos.x.is_finite() && a.pos.y.is_finite() && a.vel.norm() <= 1.3);
        }
        assert!((agents[0].pos - agents[1].pos).norm() > 0.5);
        // NaN and infinite inputs, mismatched slice lengths, odd parameters and time steps.
        let mut bad = agent(0.5, 0.5);
        bad.vel = Vec2::new(f64::NAN, 1.0);
        let mut lost = agent(f64::NAN, 0.0);
        lost.radius = f64::INFINITY;
        let mut far = agent(f64::INFINITY, 3.0);
        far.v_pref = f64::NAN;
        let mut agents = [bad, lost, far, agent(5.0, 5.0), agent(5.0, 5.0)];
        let weird = SfmParams { relaxation_time: 0.0, gamma: f64::NAN, obstacle_sigma: -1.0, ..SfmParams::default() };
        let mut m = SocialForce::new(weird);
        let others = [agent(5.0, 5.0), lost];
        for dt in [DT, 0.0, -1.0, f64::NAN, 1e-9, 10.0] {
            m.step(&mut agents, &[Vec2::new(f64::NAN, 0.0)], &[], &others, &obstacles, dt);
        }
        for a in [&agents[0], &agents[3], &agents[4]] {
            assert!(a.pos.x.is_finite() && a.pos.y.is_finite(), "{a:?}");
            assert!(a.vel.x.is_finite() && a.vel.y.is_finite(), "{a:?}");
        }
        let f = m.force(&lost, Vec2::new(f64::INFINITY, 0.0), &agents, &obstacles);
        assert!(f.x.is_finite() && f.y.is_finite());
        m.step(&mut [], &[], &[], &[], &obstacles, DT);
    }

    #[test]
    fn params_deserialize_with_defaults_and_reject_unknown_fields() {
        let p: SfmParams = serde_json::from_str(r#"{"social_factor": 4.5}"#).unwrap();
        assert_eq!(p, SfmParams { social_factor: 4.5, ..SfmParams::default() });
        assert!(serde_json::from_str::<SfmParams>(r#"{"bogus": 1}"#).is_err());
        let p: SfmParams = toml::from_str("").unwrap();
        assert_eq!(p, SfmParams::default());
    }
}
