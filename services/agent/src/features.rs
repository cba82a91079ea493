//! Batches of joint states J_t laid out for the value network: robot features [B, d_r],
//! pedestrian features [B, n, d_h] padded with zeros, and a mask [B, n] (1 = a real pedestrian).
//!
//! The widths belong to a [`FeatureLayout`]. Every layout travels as the same [`JointState`]
//! (6 robot floats, 5 per pedestrian: what the wire protocol carries); the layout says what the
//! robot row means and how a pedestrian row widens into the network's input, so replay, the
//! learner and the workers need no second message type.
//!
//! - [`FeatureLayout::SocialAStar`] (docs/model.md): robot [d_g, θ_{g^l}, v_x, v_y, r, v_pref] with
//!   d_g the A* path length; pedestrian [p_x, p_y, v_x, v_y, r_k + r] as carried.
//! - [`FeatureLayout::SarlStar`]: CrowdNav's `rotate()` with the A* local goal as the goal —
//!   robot [d_g, v_pref, θ, r, v_x, v_y] with d_g = |g^l − p| (Euclidean) and θ the heading minus
//!   the direction to g^l (0 for a holonomic robot, as CrowdNav); pedestrian
//!   [p_x, p_y, v_x, v_y, r_k, d_a, r_k + r] with d_a = |p_k − p|, widened from the carried row
//!   (r_k = (r_k + r) − r, d_a = |(p_x, p_y)|: the frame is a rotation about the robot).

use serde::{Deserialize, Serialize};
use socialstar_sim::env::{theta_to, Frame, JointState, Observation};
use socialstar_sim::scenario::Kinematics;
use socialstar_sim::Vec2;

/// Robot floats per [`JointState`] (every layout).
pub const ROBOT_DIM: usize = 6;
/// Pedestrian floats per [`JointState`] row: [p_x, p_y, v_x, v_y, r_k + r] (every layout).
pub const HUMAN_DIM: usize = 5;
/// The widest pedestrian input of any layout.
pub const MAX_HUMAN_DIM: usize = 7;

/// What the value network reads: which robot features, and how wide a pedestrian row is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum FeatureLayout {
    /// Social A*'s J_t (Eq. 1–2 with v_pref): 6 + 5 per pedestrian.
    #[default]
    #[serde(rename = "social_astar")]
    SocialAStar,
    /// CrowdNav's rotated state for SARL*, goal = the A* local goal: 6 + 7 per pedestrian.
    #[serde(rename = "sarl_star")]
    SarlStar,
}

/// The robot's state at a (real or looked-ahead) pose, as the layouts read it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotPose {
    pub pos: Vec2,
    pub vel: Vec2,
    pub heading: f64,
    pub radius: f64,
    pub v_pref: f64,
    /// A* path length to the goal from `pos` (m).
    pub d_g: f64,
    pub kinematics: Kinematics,
}

impl FeatureLayout {
    /// Robot features per state.
    pub const fn robot_dim(self) -> usize {
        ROBOT_DIM
    }

    /// Network input per pedestrian.
    pub const fn human_dim(self) -> usize {
        match self {
            FeatureLayout::SocialAStar => HUMAN_DIM,
            FeatureLayout::SarlStar => 7,
        }
    }

    /// The policy name models of this layout are trained and shipped as.
    pub const fn policy_name(self) -> &'static str {
        match self {
            FeatureLayout::SocialAStar => "social-astar",
            FeatureLayout::SarlStar => "sarl-star",
        }
    }

    /// The robot row for a robot at `pose` whose local goal is `local_goal`, in the frame
    /// centred on the robot with x toward `local_goal` (heading when they coincide).
    pub fn robot_features(self, pose: &RobotPose, local_goal: Vec2) -> [f32; ROBOT_DIM] {
        let (frame, _) = Frame::toward(pose.pos, local_goal, pose.heading);
        let v = frame.rotate(pose.vel);
        match self {
            FeatureLayout::SocialAStar => {
                let theta = theta_to(pose.pos, pose.heading, local_goal);
                [pose.d_g as f32, theta as f32, v.x as f32, v.y as f32, pose.radius as f32, pose.v_pref as f32]
            }
            FeatureLayout::SarlStar => {
                // CrowdNav's rotate() leaves θ unwrapped in (−π, 3π); the wrap keeps equal
                // headings equal without changing what the feature says.
                let theta = match pose.kinematics {
                    Kinematics::Unicycle => theta_to(pose.pos, pose.heading, local_goal),
                    Kinematics::Holonomic => 0.0,
                };
                let d_g = (local_goal - pose.pos).norm();
                [d_g as f32, pose.v_pref as f32, theta as f32, pose.radius as f32, v.x as f32, v.y as f32]
            }
        }
    }

    /// Fills `out` with J_t of `obs` in this layout, keeping the `n` nearest pedestrians.
    pub fn observe(self, obs: &Observation, kinematics: Kinematics, n: usize, out: &mut JointState) {
        obs.joint_state(n, out);
        if self == FeatureLayout::SarlStar {
            let pose = RobotPose {
                pos: obs.pos,
                vel: obs.vel,
                heading: obs.heading,
                radius: obs.radius,
                v_pref: obs.v_pref,
                d_g: obs.d_g,
                kinematics,
            };
            out.robot = self.robot_features(&pose, obs.local_goal);
        }
    }

    /// The robot radius stored in a robot row of this layout.
    pub fn robot_radius(self, robot: &[f32]) -> f32 {
        match self {
            FeatureLayout::SocialAStar => robot[4],
            FeatureLayout::SarlStar => robot[3],
        }
    }

    /// Writes the network's pedestrian input for the carried `row` into `out`
    /// (`out.len() == self.human_dim()`); `radius` is the robot's.
    pub fn widen_human(self, row: &[f32; HUMAN_DIM], radius: f32, out: &mut [f32]) {
        match self {
            FeatureLayout::SocialAStar => out.copy_from_slice(row),
            FeatureLayout::SarlStar => {
                let [px, py, vx, vy, sum] = *row;
                out.copy_from_slice(&[px, py, vx, vy, sum - radius, px.hypot(py), sum]);
            }
        }
    }
}

/// A batch of joint states with room for `slots` pedestrians each; buffers are reused.
#[derive(Debug, Clone, PartialEq)]
pub struct StateBatch {
    slots: usize,
    len: usize,
    layout: FeatureLayout,
    pub robot: Vec<f32>,
    pub humans: Vec<f32>,
    pub mask: Vec<f32>,
}

impl StateBatch {
    /// An empty batch in Social A*'s layout for states of up to `slots` pedestrians.
    pub fn new(slots: usize) -> Self {
        Self::with_layout(slots, FeatureLayout::SocialAStar)
    }

    /// An empty batch in `layout` for states of up to `slots` pedestrians.
    pub fn with_layout(slots: usize, layout: FeatureLayout) -> Self {
        Self { slots, len: 0, layout, robot: Vec::new(), humans: Vec::new(), mask: Vec::new() }
    }

    /// Pedestrian slots per state (n).
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// The feature layout.
    pub fn layout(&self) -> FeatureLayout {
        self.layout
    }

    /// Robot features per state.
    pub fn robot_dim(&self) -> usize {
        self.layout.robot_dim()
    }

    /// Network input floats per pedestrian.
    pub fn human_dim(&self) -> usize {
        self.layout.human_dim()
    }

    /// Number of states.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the batch holds no state.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Empties the batch, keeping its memory.
    pub fn clear(&mut self) {
        self.len = 0;
        self.robot.clear();
        self.humans.clear();
        self.mask.clear();
    }

    /// Appends a state; pedestrians beyond `slots` are dropped (J_t keeps the nearest first).
    pub fn push(&mut self, state: &JointState) {
        self.push_parts(&state.robot, &state.humans);
    }

    /// Appends a state given as a robot row and carried pedestrian rows (widened per layout).
    pub fn push_parts(&mut self, robot: &[f32; ROBOT_DIM], humans: &[[f32; HUMAN_DIM]]) {
        self.robot.extend_from_slice(robot);
        let at = self.humans.len();
        self.humans.resize(at + self.slots * self.human_dim(), 0.0);
        self.mask.resize(self.mask.len() + self.slots, 0.0);
        self.len += 1;
        self.write_humans(self.len - 1, robot, humans);
    }

    /// Overwrites state `i` (which must exist) with `state`.
    pub fn write(&mut self, i: usize, state: &JointState) {
        let d = self.robot_dim();
        self.robot[i * d..(i + 1) * d].copy_from_slice(&state.robot);
        self.write_humans(i, &state.robot, &state.humans);
    }

    fn write_humans(&mut self, i: usize, robot: &[f32; ROBOT_DIM], humans: &[[f32; HUMAN_DIM]]) {
        let (n, w, layout) = (self.slots, self.human_dim(), self.layout);
        let radius = layout.robot_radius(robot);
        let kept = humans.len().min(n);
        let rows = &mut self.humans[i * n * w..(i + 1) * n * w];
        let mask = &mut self.mask[i * n..(i + 1) * n];
        for (k, (out, m)) in rows.chunks_exact_mut(w).zip(mask.iter_mut()).enumerate() {
            if k < kept {
                layout.widen_human(&humans[k], radius, out);
                *m = 1.0;
            } else {
                out.fill(0.0);
                *m = 0.0;
            }
        }
    }

    /// Appends state `i` of `other` (same slot count and layout).
    pub fn push_from(&mut self, other: &StateBatch, i: usize) {
        debug_assert_eq!(self.slots, other.slots);
        debug_assert_eq!(self.layout, other.layout);
        let (n, d, w) = (self.slots, self.robot_dim(), self.human_dim());
        self.robot.extend_from_slice(&other.robot[i * d..(i + 1) * d]);
        self.humans.extend_from_slice(&other.humans[i * n * w..(i + 1) * n * w]);
        self.mask.extend_from_slice(&other.mask[i * n..(i + 1) * n]);
        self.len += 1;
    }

    /// Number of real pedestrians in state `i`.
    pub fn humans_in(&self, i: usize) -> usize {
        self.mask[i * self.slots..(i + 1) * self.slots].iter().filter(|m| **m > 0.5).count()
    }
}
