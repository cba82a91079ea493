//! The reward of Eq. 9 and the episode outcome it decides. The environment and the agent's
//! lookahead both score a step through [`RewardConfig::evaluate`], so they cannot disagree on a
//! branch; it lives apart from the episode loop because it needs nothing of it but
//! [`StepEvents`].

use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_3;

/// Which reward function [`RewardConfig::evaluate`] computes. Both share the first three
/// branches (collision, goal, timeout, in that order) so that an episode's outcome never depends
/// on the variant; they differ in what a running step pays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardVariant {
    /// Eq. 9: discomfort `discomfort_scale · (d_min − d_c)`, else the progress term.
    #[default]
    Paper,
    /// CrowdNav's (`crowd_sim.py`), which SARL* trains with: discomfort
    /// `discomfort_scale · (d_min − d_c) · Δt` (a rate per second), else 0 — no progress or
    /// path-length term. [`RewardConfig::crowdnav`] gives its constants.
    Crowdnav,
}

/// The constants of the reward (Eq. 9). Defaults are the paper's where it gives them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// The reward function (default: the paper's Eq. 9).
    pub variant: RewardVariant,
    /// Reward for a collision with a pedestrian or an obstacle (paper: −400).
    pub collision: f64,
    /// Reward for reaching the goal (paper: +1500).
    pub goal: f64,
    /// Reward when the time limit passes (paper: −1500).
    pub timeout: f64,
    /// d_c: closer than this to a pedestrian (edge to edge, m) is discomfort (0.5).
    pub discomfort_distance: f64,
    /// The discomfort penalty is `discomfort_scale · (d_min − d_c)` (paper: 200).
    pub discomfort_scale: f64,
    /// g_off in robot radii: the goal counts as reached when d_g < this · r (paper: 2).
    pub goal_offset_radii: f64,
    /// Field of view of the progress term (rad; paper: π/3, or π/6).
    pub fov: f64,
    /// α of the progress term (not in the paper).
    pub alpha: f64,
    /// T of the progress term (s): a constant, not each scenario's limit, so the scale does
    /// not change between scenarios.
    pub progress_time: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            variant: RewardVariant::Paper,
            collision: -400.0,
            goal: 1500.0,
            timeout: -1500.0,
            discomfort_distance: 0.5,
            discomfort_scale: 200.0,
            goal_offset_radii: 2.0,
            fov: FRAC_PI_3,
            alpha: 1.0,
            progress_time: 25.0,
        }
    }
}

/// How an episode stands after a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Running,
    Success,
    Collision,
    Timeout,
}

impl Outcome {
    /// Its name as serde writes it: metrics.json, the report and the `outcome` label of
    /// `socialstar_worker_episodes_total` all use this one word.
    pub fn label(self) -> &'static str {
        match self {
            Outcome::Running => "running",
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::Timeout => "timeout",
        }
    }
}

/// What the reward of one step depends on; the environment and the agent's lookahead fill it
/// in the same way, so they agree on every branch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepEvents {
    /// Smallest edge-to-edge distance to a pedestrian during the step (∞ with none).
    pub d_min: f64,
    /// Whether the robot touched a static obstacle during the step.
    pub hit_obstacle: bool,
    /// d_g after the step.
    pub d_g: f64,
    /// Time after the step (s).
    pub time: f64,
    /// θ_{g^l} at the pose after the step.
    pub theta_gl: f64,
    /// The action's linear speed over v_pref.
    pub speed_ratio: f64,
}

impl RewardConfig {
    /// CrowdNav's reward (`env.config`): +1 goal, −0.25 collision, 0 timeout, and
    /// 0.5 · (d_min − 0.2) · Δt closer than 0.2 m. The goal radius stays ours (2r), so success
    /// means the same thing for every policy evaluated.
    pub fn crowdnav() -> Self {
        Self {
            variant: RewardVariant::Crowdnav,
            collision: -0.25,
            goal: 1.0,
            timeout: 0.0,
            discomfort_distance: 0.2,
            discomfort_scale: 0.5,
            alpha: 0.0,
            ..Self::default()
        }
    }

    /// The reward of one step, first matching branch: collision, goal, timeout, discomfort,
    /// then the variant's running reward (Eq. 9's progress term, or CrowdNav's 0).
    pub fn evaluate(&self, e: &StepEvents, radius: f64, dt: f64, time_limit: f64) -> (f64, Outcome) {
        if e.d_min < 0.0 || e.hit_obstacle {
            (self.collision, Outcome::Collision)
        } else if e.d_g < self.goal_offset_radii * radius {
            (self.goal, Outcome::Success)
        } else if e.time >= time_limit - 1e-9 {
            (self.timeout, Outcome::Timeout)
        } else if e.d_min < self.discomfort_distance {
            let penalty = self.discomfort_scale * (e.d_min - self.discomfort_distance);
            match self.variant {
                RewardVariant::Paper => (penalty, Outcome::Running),
                RewardVariant::Crowdnav => (penalty * dt, Outcome::Running),
            }
        } else if self.variant == RewardVariant::Crowdnav {
            (0.0, Outcome::Running)
        } else {
            let progress = self.alpha * (self.fov - e.theta_gl.abs()) * self.progress_time * dt * e.speed_ratio;
            (progress, Outcome::Running)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn events() -> StepEvents {
        StepEvents { d_min: 2.0, hit_obstacle: false, d_g: 5.0, time: 1.0, theta_gl: 0.0, speed_ratio: 1.0 }
    }

    #[test]
    fn every_reward_branch_in_order() {
        let cfg = RewardConfig::default();
        let (r, dt, limit) = (0.3, 0.25, 25.0);
        let eval = |e: StepEvents| cfg.evaluate(&e, r, dt, limit);
        // 1. Collision beats everything, pedestrian or obstacle.
        assert_eq!(eval(StepEvents { d_min: -0.01, d_g: 0.1, time: 30.0, ..events() }), (-400.0, Outcome::Collision));
        assert_eq!(eval(StepEvents { hit_obstacle: true, ..events() }), (-400.0, Outcome::Collision));
        // 2. Goal: d_g < 2r, even at the time limit.
        assert_eq!(eval(StepEvents { d_g: 0.59, time: 25.0, ..events() }), (1500.0, Outcome::Success));
        assert_eq!(eval(StepEvents { d_g: 0.61, ..events() }).1, Outcome::Running);
        // 3. Timeout.
        assert_eq!(eval(StepEvents { time: 25.0, d_min: 0.1, ..events() }), (-1500.0, Outcome::Timeout));
        // 4. Discomfort: 200 (d_min − 0.5).
        let (rw, o) = eval(StepEvents { d_min: 0.2, ..events() });
        assert!((rw - 200.0 * (0.2 - 0.5)).abs() < 1e-12 && o == Outcome::Running);
        // 5. Progress: α (FOV − |θ|) T Δt v*.
        let (rw, _) = eval(StepEvents { theta_gl: -0.5, speed_ratio: 0.5, ..events() });
        let expected = 1.0 * (std::f64::consts::FRAC_PI_3 - 0.5) * 25.0 * 0.25 * 0.5;
        assert!((rw - expected).abs() < 1e-12);
        // Facing away from the local goal costs.
        assert!(eval(StepEvents { theta_gl: 2.0, ..events() }).0 < 0.0);
    }

    #[test]
    fn crowdnav_reward_branches() {
        let cfg = RewardConfig::crowdnav();
        let (r, dt, limit) = (0.3, 0.25, 25.0);
        let eval = |e: StepEvents| cfg.evaluate(&e, r, dt, limit);
        assert_eq!(eval(StepEvents { d_min: -0.01, ..events() }), (-0.25, Outcome::Collision));
        assert_eq!(eval(StepEvents { hit_obstacle: true, ..events() }), (-0.25, Outcome::Collision));
        assert_eq!(eval(StepEvents { d_g: 0.59, ..events() }), (1.0, Outcome::Success));
        assert_eq!(eval(StepEvents { time: 25.0, d_min: 0.1, ..events() }), (0.0, Outcome::Timeout));
        // Closer than 0.2 m: (d_min − 0.2) · 0.5 · Δt.
        let (rw, o) = eval(StepEvents { d_min: 0.05, ..events() });
        assert!((rw - (0.05 - 0.2) * 0.5 * 0.25).abs() < 1e-12 && o == Outcome::Running, "{rw}");
        // Otherwise 0, whatever the heading and speed: no progress term.
        assert_eq!(eval(StepEvents { d_min: 0.3, theta_gl: 2.0, ..events() }), (0.0, Outcome::Running));
        assert_eq!(eval(StepEvents { speed_ratio: 1.0, ..events() }), (0.0, Outcome::Running));
        // A config file that names only the variant keeps the paper's constants.
        let named: RewardConfig = serde_json::from_str(r#"{"variant": "crowdnav"}"#).unwrap();
        assert_eq!(named.variant, RewardVariant::Crowdnav);
        assert_eq!(named.goal, 1500.0);
    }
}
