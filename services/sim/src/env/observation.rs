//! What the robot observes and how the value network reads it: the [`Observation`] (own state
//! exact, pedestrians with noise), its robot-centred [`JointState`] J_t in the [`Frame`] toward
//! the local goal, and θ_{g^l}. Kept apart from the episode loop so that a lookahead can build
//! and read observations of predicted states the same way the environment does.

use super::World;
use crate::crowd::Human;
use crate::geometry::{wrap_angle, Vec2};
use crate::robot::Robot;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// One pedestrian as the robot observes it (world frame, with noise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HumanObs {
    pub pos: Vec2,
    pub vel: Vec2,
    pub radius: f64,
}

/// What the robot knows at a decision: its own state exactly, the pedestrians with noise, and
/// its plan (d_g and the local goal).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub pos: Vec2,
    pub vel: Vec2,
    pub heading: f64,
    pub radius: f64,
    pub v_pref: f64,
    pub goal: Vec2,
    pub local_goal: Vec2,
    /// A* path length to the goal (m).
    pub d_g: f64,
    /// Heading minus the direction to the local goal, in (−π, π].
    pub theta_gl: f64,
    /// Time since the episode began (s).
    pub time: f64,
    /// Every pedestrian, in the crowd's order.
    pub humans: Vec<HumanObs>,
}

/// The robot-centred joint state J_t (Eq. 1–2) as the value network reads it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// [d_g, θ_{g^l}, v_x, v_y, r, v_pref], frame: origin at the robot, x toward g^l.
    pub robot: [f32; 6],
    /// [p_x, p_y, v_x, v_y, r_k + r] of the nearest pedestrians (nearest first, at most n);
    /// missing ones are padding, masked out by the network.
    pub humans: Vec<[f32; 5]>,
}

/// The frame of J_t: origin at `origin`, x-axis at angle `axis`.
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    origin: Vec2,
    cos: f64,
    sin: f64,
}

impl Frame {
    /// The robot frame for a robot at `pos` whose x-axis points to `local_goal` (its heading
    /// when the local goal is on top of it).
    pub fn toward(pos: Vec2, local_goal: Vec2, heading: f64) -> (Self, f64) {
        let d = local_goal - pos;
        let axis = if d.norm_squared() > 1e-12 { d.y.atan2(d.x) } else { heading };
        (Self { origin: pos, cos: axis.cos(), sin: axis.sin() }, axis)
    }

    /// A world vector in the frame (rotation only).
    #[inline]
    pub fn rotate(&self, v: Vec2) -> Vec2 {
        Vec2::new(self.cos * v.x + self.sin * v.y, -self.sin * v.x + self.cos * v.y)
    }

    /// A world point in the frame.
    #[inline]
    pub fn point(&self, p: Vec2) -> Vec2 {
        self.rotate(p - self.origin)
    }
}

impl Observation {
    /// Sets the robot's part: its state, and its plan from `world` (goal, d_g, θ to
    /// `local_goal`) at `time`. The pedestrians are left as they are.
    pub fn set_robot(&mut self, robot: &Robot, local_goal: Vec2, world: &World, time: f64) {
        self.pos = robot.pos;
        self.vel = robot.vel;
        self.heading = robot.heading;
        self.radius = robot.radius;
        self.v_pref = robot.v_pref;
        self.goal = world.field.goal();
        self.local_goal = local_goal;
        self.d_g = world.field.distance(robot.pos);
        self.theta_gl = theta_to(robot.pos, robot.heading, local_goal);
        self.time = time;
    }

    /// Sets the pedestrians' part from their true state, in the crowd's order: each position and
    /// velocity component gets N(0, `noise_std`²) noise from `rng` (none unless `noise_std` > 0).
    pub(crate) fn set_humans(&mut self, humans: &[Human], noise_std: f64, rng: &mut ChaCha8Rng) {
        self.humans.clear();
        let noise = (noise_std > 0.0).then(|| Normal::new(0.0, noise_std).ok()).flatten();
        for h in humans {
            let mut obs = HumanObs { pos: h.agent.pos, vel: h.agent.vel, radius: h.agent.radius };
            if let Some(n) = &noise {
                let mut s = || n.sample(rng);
                obs.pos += Vec2::new(s(), s());
                obs.vel += Vec2::new(s(), s());
            }
            self.humans.push(obs);
        }
    }

    /// Fills `out` with J_t keeping the `n` nearest pedestrians.
    pub fn joint_state(&self, n: usize, out: &mut JointState) {
        let (frame, _) = Frame::toward(self.pos, self.local_goal, self.heading);
        let v = frame.rotate(self.vel);
        out.robot =
            [self.d_g as f32, self.theta_gl as f32, v.x as f32, v.y as f32, self.radius as f32, self.v_pref as f32];
        out.humans.clear();
        for (i, h) in self.nearest_humans(n) {
            let _ = i;
            let p = frame.point(h.pos);
            let hv = frame.rotate(h.vel);
            out.humans.push([p.x as f32, p.y as f32, hv.x as f32, hv.y as f32, (h.radius + self.radius) as f32]);
        }
    }

    /// The `n` pedestrians nearest to the robot (edge distance), nearest first.
    pub fn nearest_humans(&self, n: usize) -> impl Iterator<Item = (usize, &HumanObs)> {
        let mut order: [(f64, usize); 64] = [(f64::INFINITY, usize::MAX); 64];
        let keep = n.min(64);
        let mut len = 0;
        for (i, h) in self.humans.iter().enumerate() {
            let d = (h.pos - self.pos).norm() - h.radius;
            if len < keep {
                order[len] = (d, i);
                len += 1;
            } else if keep > 0 && d < order[keep - 1].0 {
                order[keep - 1] = (d, i);
            } else {
                continue;
            }
            // Insertion sort of the last entry: n is small.
            let mut j = len - 1;
            while j > 0 && order[j].0 < order[j - 1].0 {
                order.swap(j, j - 1);
                j -= 1;
            }
        }
        order.into_iter().take(len).map(|(_, i)| (i, &self.humans[i]))
    }
}

/// θ_{g^l}: `heading` minus the direction from `pos` to `local_goal`, wrapped to (−π, π].
#[inline]
pub fn theta_to(pos: Vec2, heading: f64, local_goal: Vec2) -> f64 {
    let d = local_goal - pos;
    if d.norm_squared() < 1e-12 {
        return 0.0;
    }
    wrap_angle(heading - d.y.atan2(d.x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_state_is_in_the_local_goal_frame_and_keeps_the_nearest() {
        let mut obs = Observation {
            pos: Vec2::new(1.0, 1.0),
            vel: Vec2::new(0.0, 0.5),
            heading: std::f64::consts::FRAC_PI_2,
            radius: 0.3,
            v_pref: 1.0,
            goal: Vec2::new(1.0, 9.0),
            local_goal: Vec2::new(1.0, 3.5),
            d_g: 8.0,
            theta_gl: 0.0,
            time: 0.0,
            humans: Vec::new(),
        };
        for k in 0..10 {
            obs.humans.push(HumanObs { pos: Vec2::new(1.0 + k as f64, 1.0), vel: Vec2::new(-1.0, 0.0), radius: 0.3 });
        }
        let mut js = JointState::default();
        obs.joint_state(7, &mut js);
        assert_eq!(js.humans.len(), 7);
        // x toward the local goal (world +y): the robot's velocity is all along x.
        assert!((js.robot[2] - 0.5).abs() < 1e-6 && js.robot[3].abs() < 1e-6);
        // Nearest first: the one at +1 m world x is at −1 m local y.
        let h = js.humans[1];
        assert!(h[0].abs() < 1e-6 && (h[1] + 1.0).abs() < 1e-6, "{h:?}");
        assert!(h[2].abs() < 1e-6 && (h[3] - 1.0).abs() < 1e-6, "{h:?}");
        assert!((h[4] - 0.6).abs() < 1e-6);
        assert!(js.humans.windows(2).all(|w| w[0][0].hypot(w[0][1]) <= w[1][0].hypot(w[1][1])));
    }
}
