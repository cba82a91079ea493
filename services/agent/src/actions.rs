//! The discrete action sets (docs/model.md).
//!
//! Holonomic: CrowdNav's 81 — stop plus 5 exponentially spaced speeds × 16 directions, the
//! directions measured from the direction to the local goal so that "straight at it" is always
//! an action. Unicycle: stop, 5 speeds × an odd number of heading changes over
//! [−max_turn, max_turn] (so going straight is one), and turns in place.

use serde::{Deserialize, Serialize};
use socialstar_sim::robot::Action;
use socialstar_sim::scenario::Kinematics;
use std::f64::consts::{FRAC_PI_4, FRAC_PI_8, TAU};

/// How the action set is built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActionConfig {
    /// Speed levels, exponentially spaced up to v_pref (CrowdNav: 5).
    pub speeds: usize,
    /// Holonomic: directions over the full circle (CrowdNav: 16).
    pub directions: usize,
    /// Unicycle: heading changes over [−max_turn, max_turn]; odd, so straight is one (15).
    pub turns: usize,
    /// Unicycle: the largest heading change while driving (rad; π/4).
    pub max_turn: f64,
    /// Unicycle: heading changes while standing still (rad; ±π/8, ±π/4).
    pub turns_in_place: Vec<f64>,
}

impl Default for ActionConfig {
    fn default() -> Self {
        Self {
            speeds: 5,
            directions: 16,
            turns: 15,
            max_turn: FRAC_PI_4,
            turns_in_place: vec![-FRAC_PI_4, -FRAC_PI_8, FRAC_PI_8, FRAC_PI_4],
        }
    }
}

impl ActionConfig {
    /// Checks the counts and angles.
    pub fn validate(&self) -> Result<(), String> {
        if self.speeds == 0 || self.speeds > 50 {
            return Err(format!("`actions.speeds` must be in 1..=50, got {}", self.speeds));
        }
        if self.directions == 0 || self.directions > 360 {
            return Err(format!("`actions.directions` must be in 1..=360, got {}", self.directions));
        }
        if self.turns % 2 == 0 || self.turns > 181 {
            return Err(format!(
                "`actions.turns` must be odd and at most 181 (so straight is one), got {}",
                self.turns
            ));
        }
        if !(self.max_turn.is_finite() && self.max_turn > 0.0 && self.max_turn <= std::f64::consts::PI) {
            return Err(format!("`actions.max_turn` must be in (0, π], got {}", self.max_turn));
        }
        if self.turns_in_place.iter().any(|t| !t.is_finite()) {
            return Err("`actions.turns_in_place` must be finite angles".into());
        }
        Ok(())
    }
}

/// One discrete action, stated relative to the robot: a speed as a fraction of v_pref and an
/// angle (unicycle: heading change; holonomic: direction from the local-goal axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionSpec {
    pub speed_fraction: f64,
    pub angle: f64,
}

/// A discrete action set for one kind of robot.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionSet {
    kinematics: Kinematics,
    specs: Vec<ActionSpec>,
}

impl ActionSet {
    /// The action set for `kinematics` (index 0 is always "stop").
    pub fn new(kinematics: Kinematics, cfg: &ActionConfig) -> Self {
        let e = std::f64::consts::E;
        let speeds: Vec<f64> =
            (0..cfg.speeds).map(|i| (((i + 1) as f64 / cfg.speeds as f64).exp() - 1.0) / (e - 1.0)).collect();
        let mut specs = vec![ActionSpec { speed_fraction: 0.0, angle: 0.0 }];
        match kinematics {
            Kinematics::Holonomic => {
                for k in 0..cfg.directions {
                    let angle = TAU * k as f64 / cfg.directions as f64;
                    for &s in &speeds {
                        specs.push(ActionSpec { speed_fraction: s, angle });
                    }
                }
            }
            Kinematics::Unicycle => {
                let half = cfg.turns / 2;
                for k in 0..cfg.turns {
                    let angle = if half == 0 { 0.0 } else { cfg.max_turn * (k as f64 - half as f64) / half as f64 };
                    for &s in &speeds {
                        specs.push(ActionSpec { speed_fraction: s, angle });
                    }
                }
                for &t in &cfg.turns_in_place {
                    specs.push(ActionSpec { speed_fraction: 0.0, angle: t });
                }
            }
        }
        Self { kinematics, specs }
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.specs.len()
    }

    /// Whether the set is empty (never, by construction).
    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    /// The robot kinematics this set is for.
    pub fn kinematics(&self) -> Kinematics {
        self.kinematics
    }

    /// The relative description of action `i`.
    pub fn spec(&self, i: usize) -> ActionSpec {
        self.specs[i]
    }

    /// Action `i` for a robot with preferred speed `v_pref` whose local-goal axis is at
    /// `axis` (rad, world frame; used by holonomic actions).
    pub fn action(&self, i: usize, v_pref: f64, axis: f64) -> Action {
        let s = self.specs[i];
        let v = s.speed_fraction * v_pref;
        match self.kinematics {
            Kinematics::Unicycle => Action::Rot { v, rotation: s.angle },
            Kinematics::Holonomic => {
                let dir = axis + s.angle;
                Action::Xy { vx: v * dir.cos(), vy: v * dir.sin() }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holonomic_set_is_crowdnavs_81() {
        let set = ActionSet::new(Kinematics::Holonomic, &ActionConfig::default());
        assert_eq!(set.len(), 81);
        assert_eq!(set.action(0, 1.0, 0.3), Action::Xy { vx: 0.0, vy: 0.0 });
        // The fastest speed is v_pref; the slowest CrowdNav's (e^{1/5} − 1)/(e − 1).
        let fastest = (0..81).map(|i| set.spec(i).speed_fraction).fold(0.0, f64::max);
        assert!((fastest - 1.0).abs() < 1e-12);
        assert!((set.spec(1).speed_fraction - ((0.2f64).exp() - 1.0) / (std::f64::consts::E - 1.0)).abs() < 1e-12);
        // Straight at the local goal is an action.
        let Action::Xy { vx, vy } = set.action(5, 2.0, 0.3) else { panic!() };
        assert!((vy.atan2(vx) - 0.3).abs() < 1e-12 && (vx.hypot(vy) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn unicycle_set_has_straight_and_turns_in_place() {
        let set = ActionSet::new(Kinematics::Unicycle, &ActionConfig::default());
        assert_eq!(set.len(), 1 + 5 * 15 + 4);
        let straight = (0..set.len()).filter(|&i| set.spec(i).angle == 0.0 && set.spec(i).speed_fraction > 0.0).count();
        assert_eq!(straight, 5);
        let in_place =
            (0..set.len()).filter(|&i| set.spec(i).speed_fraction == 0.0 && set.spec(i).angle != 0.0).count();
        assert_eq!(in_place, 4);
        assert!((0..set.len()).all(|i| set.spec(i).angle.abs() <= FRAC_PI_4 + 1e-12));
    }
}
