//! The social force's parameters ([`SfmParams`], with the published values as defaults) and their
//! sanitising into the model's constants, done once per model so that the force code never meets
//! a NaN or negative parameter and does not recompute squares and reciprocals every pair.

use super::Derived;
use serde::{Deserialize, Serialize};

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

impl SfmParams {
    /// Checks what a configuration file may set: every value finite and ≥ 0, the relaxation
    /// time and the two ranges > 0, the gaze half-angle ≤ 180°. (The model itself falls back
    /// to the defaults on anything else, so that no force meets a NaN; a file is told instead.)
    /// The message names the key.
    pub fn validate(&self) -> Result<(), String> {
        let p = self;
        for (key, v) in [
            ("relaxation_time", p.relaxation_time),
            ("goal_factor", p.goal_factor),
            ("social_factor", p.social_factor),
            ("lambda_importance", p.lambda_importance),
            ("gamma", p.gamma),
            ("n", p.n),
            ("n_prime", p.n_prime),
            ("social_cutoff", p.social_cutoff),
            ("body_factor", p.body_factor),
            ("body_range", p.body_range),
            ("contact_stiffness", p.contact_stiffness),
            ("obstacle_factor", p.obstacle_factor),
            ("obstacle_sigma", p.obstacle_sigma),
            ("obstacle_threshold", p.obstacle_threshold),
            ("group_coherence_factor", p.group_coherence_factor),
            ("group_repulsion_factor", p.group_repulsion_factor),
            ("group_repulsion_threshold", p.group_repulsion_threshold),
            ("group_gaze_factor", p.group_gaze_factor),
            ("group_gaze_fov_deg", p.group_gaze_fov_deg),
            ("max_speed_factor", p.max_speed_factor),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("`{key}` must be a finite number ≥ 0, got {v}"));
            }
        }
        for (key, v) in
            [("relaxation_time", p.relaxation_time), ("body_range", p.body_range), ("obstacle_sigma", p.obstacle_sigma)]
        {
            if v <= 0.0 {
                return Err(format!("`{key}` must be > 0, got {v}"));
            }
        }
        if p.group_gaze_fov_deg > 180.0 {
            return Err(format!("`group_gaze_fov_deg` must be at most 180, got {}", p.group_gaze_fov_deg));
        }
        Ok(())
    }
}

/// A finite, non-negative value or `fallback`.
pub(super) fn nonneg(x: f64, fallback: f64) -> f64 {
    // `x.is_finite() && x >= 0.0` in two comparisons.
    if (0.0..f64::INFINITY).contains(&x) {
        x
    } else {
        fallback
    }
}

impl Derived {
    pub(super) fn new(p: &SfmParams) -> Self {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_deserialize_with_defaults_and_reject_unknown_fields() {
        let p: SfmParams = serde_json::from_str(r#"{"social_factor": 4.5}"#).unwrap();
        assert_eq!(p, SfmParams { social_factor: 4.5, ..SfmParams::default() });
        assert!(serde_json::from_str::<SfmParams>(r#"{"bogus": 1}"#).is_err());
        let p: SfmParams = toml::from_str("").unwrap();
        assert_eq!(p, SfmParams::default());
    }

    #[test]
    fn validate_names_the_bad_key() {
        assert_eq!(SfmParams::default().validate(), Ok(()));
        for (p, needle) in [
            (
                SfmParams { obstacle_factor: f64::NAN, ..SfmParams::default() },
                "`obstacle_factor` must be a finite number ≥ 0, got NaN",
            ),
            (SfmParams { gamma: -0.1, ..SfmParams::default() }, "`gamma` must be a finite number ≥ 0"),
            (SfmParams { relaxation_time: 0.0, ..SfmParams::default() }, "`relaxation_time` must be > 0"),
            (
                SfmParams { group_gaze_fov_deg: 181.0, ..SfmParams::default() },
                "`group_gaze_fov_deg` must be at most 180",
            ),
        ] {
            let err = p.validate().err().unwrap_or_default();
            assert!(err.contains(needle), "{err}");
        }
    }
}
