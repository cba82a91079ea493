//! The robot: its kinematics and the actions it takes.

use crate::geometry::{wrap_angle, Vec2};
use crate::scenario::Kinematics;
use serde::{Deserialize, Serialize};

/// One decision's command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Action {
    /// Turn the heading by `rotation` (rad), then drive straight at `v` (m/s) for the step,
    /// as CrowdNav's `ActionRot`.
    Rot { v: f64, rotation: f64 },
    /// Move with velocity (`vx`, `vy`) (m/s), as CrowdNav's `ActionXY`.
    Xy { vx: f64, vy: f64 },
}

impl Action {
    /// Stand still.
    pub const STOP: Action = Action::Rot { v: 0.0, rotation: 0.0 };

    /// The commanded linear speed (m/s).
    pub fn speed(&self) -> f64 {
        match *self {
            Action::Rot { v, .. } => v,
            Action::Xy { vx, vy } => vx.hypot(vy),
        }
    }
}

/// The robot's true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robot {
    pub pos: Vec2,
    pub vel: Vec2,
    /// Heading (rad).
    pub heading: f64,
    pub radius: f64,
    pub v_pref: f64,
    pub kinematics: Kinematics,
    /// Largest heading change of one unicycle step (rad).
    pub max_rotation: f64,
}

/// Where an action takes the robot over one step; motion within the step is a straight line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub pos: Vec2,
    pub vel: Vec2,
    pub heading: f64,
    /// Linear speed over v_pref, in [0, 1]: the v*(t) of the reward.
    pub speed_ratio: f64,
}

impl Robot {
    /// The motion `action` produces over `dt`. Speeds are clipped to [0, v_pref], a unicycle's
    /// turn to ±`max_rotation`; a non-finite action is a stop. Either action type works with
    /// either kinematics: a unicycle turns toward an `Xy` velocity as far as it can and drives
    /// at the speed's component along its new heading.
    pub fn propagate(&self, action: Action, dt: f64) -> Motion {
        let (speed, heading) = match (self.kinematics, action) {
            (_, a) if !finite(a) => (0.0, self.heading),
            (Kinematics::Unicycle, Action::Rot { v, rotation }) => {
                (v.clamp(0.0, self.v_pref), self.heading + rotation.clamp(-self.max_rotation, self.max_rotation))
            }
            (Kinematics::Unicycle, Action::Xy { vx, vy }) => {
                let speed = vx.hypot(vy).min(self.v_pref);
                if speed < 1e-9 {
                    (0.0, self.heading)
                } else {
                    let want = wrap_angle(vy.atan2(vx) - self.heading);
                    let turn = want.clamp(-self.max_rotation, self.max_rotation);
                    (speed * (want - turn).cos().max(0.0), self.heading + turn)
                }
            }
            (Kinematics::Holonomic, Action::Rot { v, rotation }) => {
                (v.clamp(0.0, self.v_pref), self.heading + rotation)
            }
            (Kinematics::Holonomic, Action::Xy { vx, vy }) => {
                let speed = vx.hypot(vy);
                if speed < 1e-9 {
                    (0.0, self.heading)
                } else {
                    (speed.min(self.v_pref), vy.atan2(vx))
                }
            }
        };
        let heading = wrap_angle(heading);
        let vel = Vec2::new(heading.cos(), heading.sin()) * speed;
        Motion { pos: self.pos + vel * dt, vel, heading, speed_ratio: speed / self.v_pref }
    }
}

fn finite(a: Action) -> bool {
    match a {
        Action::Rot { v, rotation } => v.is_finite() && rotation.is_finite(),
        Action::Xy { vx, vy } => vx.is_finite() && vy.is_finite(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    fn robot(kinematics: Kinematics) -> Robot {
        Robot {
            pos: Vec2::zeros(),
            vel: Vec2::zeros(),
            heading: 0.0,
            radius: 0.3,
            v_pref: 1.0,
            kinematics,
            max_rotation: FRAC_PI_4,
        }
    }

    #[test]
    fn unicycle_turns_then_drives_straight() {
        let m = robot(Kinematics::Unicycle).propagate(Action::Rot { v: 0.8, rotation: 0.3 }, 0.25);
        assert!((m.heading - 0.3).abs() < 1e-12);
        assert!((m.pos - Vec2::new(0.3f64.cos(), 0.3f64.sin()) * 0.2).norm() < 1e-12);
        assert!((m.speed_ratio - 0.8).abs() < 1e-12);
    }

    #[test]
    fn unicycle_limits_turn_and_speed() {
        let r = robot(Kinematics::Unicycle);
        let m = r.propagate(Action::Rot { v: 5.0, rotation: 2.0 }, 0.25);
        assert!((m.heading - FRAC_PI_4).abs() < 1e-12);
        assert!((m.vel.norm() - 1.0).abs() < 1e-12);
        // A sideways Xy command turns by the limit and drives at the remaining component.
        let m = r.propagate(Action::Xy { vx: 0.0, vy: 1.0 }, 0.25);
        assert!((m.heading - FRAC_PI_4).abs() < 1e-12);
        assert!((m.vel.norm() - FRAC_PI_4.cos()).abs() < 1e-12);
        // Backwards is not allowed: speed clips at 0.
        assert_eq!(r.propagate(Action::Rot { v: -1.0, rotation: 0.0 }, 0.25).pos, Vec2::zeros());
    }

    #[test]
    fn holonomic_moves_in_any_direction() {
        let r = robot(Kinematics::Holonomic);
        let m = r.propagate(Action::Xy { vx: 0.0, vy: -0.5 }, 0.5);
        assert!((m.pos - Vec2::new(0.0, -0.25)).norm() < 1e-12);
        assert!((m.heading + FRAC_PI_2).abs() < 1e-12);
        let m = r.propagate(Action::Xy { vx: 3.0, vy: 4.0 }, 1.0);
        assert!((m.pos.norm() - 1.0).abs() < 1e-12, "clipped to v_pref");
        // Standing still keeps the heading.
        assert_eq!(r.propagate(Action::Xy { vx: 0.0, vy: 0.0 }, 1.0).heading, 0.0);
    }

    #[test]
    fn non_finite_actions_stop() {
        let r = robot(Kinematics::Unicycle);
        let m = r.propagate(Action::Rot { v: f64::NAN, rotation: 0.1 }, 0.25);
        assert_eq!(m.pos, Vec2::zeros());
        assert_eq!(m.heading, 0.0);
    }
}
