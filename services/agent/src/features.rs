//! Batches of joint states J_t laid out for the value network: robot features [B, 6],
//! pedestrian features [B, n, 5] padded with zeros, and a mask [B, n] (1 = a real pedestrian).

use socialstar_sim::env::JointState;

/// Robot features per state: [d_g, θ_{g^l}, v_x, v_y, r, v_pref].
pub const ROBOT_DIM: usize = 6;
/// Pedestrian features: [p_x, p_y, v_x, v_y, r_k + r].
pub const HUMAN_DIM: usize = 5;

/// A batch of joint states with room for `slots` pedestrians each; buffers are reused.
#[derive(Debug, Clone, PartialEq)]
pub struct StateBatch {
    slots: usize,
    len: usize,
    pub robot: Vec<f32>,
    pub humans: Vec<f32>,
    pub mask: Vec<f32>,
}

impl StateBatch {
    /// An empty batch for states of up to `slots` pedestrians.
    pub fn new(slots: usize) -> Self {
        Self { slots, len: 0, robot: Vec::new(), humans: Vec::new(), mask: Vec::new() }
    }

    /// Pedestrian slots per state (n).
    pub fn slots(&self) -> usize {
        self.slots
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

    /// Appends a state given as robot features and pedestrian rows.
    pub fn push_parts(&mut self, robot: &[f32; ROBOT_DIM], humans: &[[f32; HUMAN_DIM]]) {
        self.robot.extend_from_slice(robot);
        let kept = humans.len().min(self.slots);
        for h in &humans[..kept] {
            self.humans.extend_from_slice(h);
            self.mask.push(1.0);
        }
        for _ in kept..self.slots {
            self.humans.extend_from_slice(&[0.0; HUMAN_DIM]);
            self.mask.push(0.0);
        }
        self.len += 1;
    }

    /// Appends state `i` of `other` (same slot count).
    pub fn push_from(&mut self, other: &StateBatch, i: usize) {
        debug_assert_eq!(self.slots, other.slots);
        let n = self.slots;
        self.robot.extend_from_slice(&other.robot[i * ROBOT_DIM..(i + 1) * ROBOT_DIM]);
        self.humans.extend_from_slice(&other.humans[i * n * HUMAN_DIM..(i + 1) * n * HUMAN_DIM]);
        self.mask.extend_from_slice(&other.mask[i * n..(i + 1) * n]);
        self.len += 1;
    }

    /// Number of real pedestrians in state `i`.
    pub fn humans_in(&self, i: usize) -> usize {
        self.mask[i * self.slots..(i + 1) * self.slots].iter().filter(|m| **m > 0.5).count()
    }
}
