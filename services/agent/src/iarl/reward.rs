//! IARL's reward, the reference's `CrowdSimPred.calc_reward` (with `CrowdSimVarNum`'s
//! functionality reward under it), on our environment's step events:
//!
//! - reaching the goal +10, a collision (a person or a wall) −20, a timeout 0;
//! - otherwise, closer than 0.25 m to someone: (d_min − 0.25) · 10 · Δt;
//! - otherwise the potential reward 2 · (progress toward the goal), where the goal is the A*
//!   local goal IARL is given, held fixed over the step so that its moves along the path pay
//!   nothing by themselves;
//! - plus, on every step, the most negative of −20 / 2^(k+1) over every person whose position
//!   predicted k = 1 … K steps ahead lies within reach of the robot's current position.
//!
//! The reference's unicycle spin and reverse penalties do not apply: IARL commands a velocity
//! (its holonomic action space) on every robot here.

use super::features::GraphObs;
use socialstar_sim::env::Outcome;
use socialstar_sim::geometry::Vec2;

/// The reference's constants (`config.py`, `reward.*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IarlReward {
    pub success: f64,
    pub collision: f64,
    pub discomfort_dist: f64,
    pub discomfort_factor: f64,
    /// The potential reward's factor (2 for a holonomic action space).
    pub potential_factor: f64,
}

impl Default for IarlReward {
    fn default() -> Self {
        Self { success: 10.0, collision: -20.0, discomfort_dist: 0.25, discomfort_factor: 10.0, potential_factor: 2.0 }
    }
}

/// What one step did, as the reward reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    pub outcome: Outcome,
    /// Smallest edge-to-edge distance to a person during the step (∞ with nobody).
    pub d_min: f64,
    /// The robot's position before and after the step.
    pub from: Vec2,
    pub to: Vec2,
    /// The goal IARL was given for this step.
    pub goal: Vec2,
    pub dt: f64,
}

impl IarlReward {
    /// The step's reward; `next` is the graph observation after the step, whose predicted
    /// positions the intrusion penalty tests.
    pub fn reward(&self, step: &StepOutcome, next: &GraphObs, predict_steps: usize) -> f64 {
        let base = match step.outcome {
            Outcome::Success => self.success,
            Outcome::Collision => self.collision,
            Outcome::Timeout => 0.0,
            Outcome::Running if step.d_min < self.discomfort_dist => {
                (step.d_min - self.discomfort_dist) * self.discomfort_factor * step.dt
            }
            Outcome::Running => self.potential_factor * ((step.from - step.goal).norm() - (step.to - step.goal).norm()),
        };
        base + self.intrusion(next, predict_steps)
    }

    /// The predicted-intrusion penalty: min over people and k of −20/2^(k+1) where the
    /// person's position k steps ahead (relative to the robot) is within reach; 0 if none.
    pub fn intrusion(&self, next: &GraphObs, predict_steps: usize) -> f64 {
        let edge = 2 * (predict_steps + 1);
        let mut worst = 0.0f64;
        for (slot, reach) in next.reach.iter().enumerate().take(next.detected) {
            let row = &next.edges[slot * edge..(slot + 1) * edge];
            for k in 1..=predict_steps {
                let (dx, dy) = (row[2 * k] as f64, row[2 * k + 1] as f64);
                if dx.hypot(dy) < *reach as f64 {
                    worst = worst.min(self.collision / 2f64.powi(k as i32 + 1));
                }
            }
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(outcome: Outcome, d_min: f64) -> StepOutcome {
        StepOutcome {
            outcome,
            d_min,
            from: Vec2::new(0.0, 0.0),
            to: Vec2::new(0.2, 0.0),
            goal: Vec2::new(2.0, 0.0),
            dt: 0.25,
        }
    }

    fn graph(rows: &[[f32; 6]]) -> GraphObs {
        GraphObs {
            robot: vec![0.0; 9],
            edges: rows.iter().flatten().copied().collect(),
            mask: vec![1.0; rows.len()],
            reach: vec![0.6; rows.len()],
            detected: rows.len(),
        }
    }

    #[test]
    fn terms_match_the_reference_by_hand() {
        let r = IarlReward::default();
        let far = graph(&[[5.0, 0.0, 5.0, 0.0, 5.0, 0.0]]);
        assert_eq!(r.reward(&step(Outcome::Success, 1.0), &far, 2), 10.0);
        assert_eq!(r.reward(&step(Outcome::Collision, -0.1), &far, 2), -20.0);
        assert_eq!(r.reward(&step(Outcome::Timeout, 1.0), &far, 2), 0.0);
        // Discomfort: (0.15 − 0.25) · 10 · 0.25 = −0.25.
        assert!((r.reward(&step(Outcome::Running, 0.15), &far, 2) + 0.25).abs() < 1e-12);
        // Potential: 2 · (2.0 − 1.8) = 0.4.
        assert!((r.reward(&step(Outcome::Running, 1.0), &far, 2) - 0.4).abs() < 1e-12);
    }

    #[test]
    fn the_nearest_predicted_intrusion_sets_the_penalty() {
        let r = IarlReward::default();
        // Inside reach at k = 2 only: −20/2³ = −2.5.
        let at_two = graph(&[[3.0, 0.0, 2.0, 0.0, 0.5, 0.0]]);
        assert_eq!(r.intrusion(&at_two, 2), -2.5);
        // One person at k = 1 and another at k = 2: the worse, −20/2² = −5.
        let both = graph(&[[3.0, 0.0, 2.0, 0.0, 0.5, 0.0], [1.0, 0.0, 0.3, 0.0, 0.0, 0.0]]);
        assert_eq!(r.intrusion(&both, 2), -5.0);
        // The current position (k = 0) is the collision's business, not this penalty's.
        let now = graph(&[[0.1, 0.0, 5.0, 0.0, 5.0, 0.0]]);
        assert_eq!(r.intrusion(&now, 2), 0.0);
        // Padding is never read.
        let mut padded = at_two.clone();
        padded.detected = 0;
        assert_eq!(r.intrusion(&padded, 2), 0.0);
    }
}
