//! The one-step lookahead of Eq. 5: for every action, propagate the robot by the action and the
//! observed pedestrians at constant velocity, score R(J, a) + γ_s V(J') and take the best.
//!
//! R uses the environment's own reward function ([`RewardConfig::evaluate`]) with the exact
//! swept-disc tests against pedestrians and static obstacles, because the network does not see
//! obstacles. The next states of all actions go into one batch, so V is one forward pass.
//! Nothing is allocated per decision once the buffers have grown.

use crate::actions::ActionSet;
use crate::features::{StateBatch, HUMAN_DIM};
use socialstar_sim::env::{theta_to, Frame, Observation, Outcome, StepEvents, World};
use socialstar_sim::geometry::closest_approach;
use socialstar_sim::robot::Robot;
use socialstar_sim::Vec2;

/// Buffers of one lookahead: the next state, reward and outcome of every action.
#[derive(Debug, Clone)]
pub struct Lookahead {
    /// J' of every action, in action order.
    pub batch: StateBatch,
    rewards: Vec<f64>,
    outcomes: Vec<Outcome>,
    next_humans: Vec<Vec2>,
    order: Vec<(f64, usize)>,
    rows: Vec<[f32; HUMAN_DIM]>,
}

impl Lookahead {
    /// Buffers for states of `slots` pedestrians.
    pub fn new(slots: usize) -> Self {
        Self {
            batch: StateBatch::new(slots),
            rewards: Vec::new(),
            outcomes: Vec::new(),
            next_humans: Vec::new(),
            order: Vec::new(),
            rows: Vec::with_capacity(slots),
        }
    }

    /// R(J, a) of every action, in action order.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    /// The outcome each action would have (collision, success, timeout or running).
    pub fn outcomes(&self) -> &[Outcome] {
        &self.outcomes
    }

    /// Fills the next state, reward and outcome of every action in `set`.
    pub fn expand(&mut self, obs: &Observation, world: &World, set: &ActionSet) {
        let dt = world.dt;
        let slots = self.batch.slots();
        self.batch.clear();
        self.rewards.clear();
        self.outcomes.clear();
        self.next_humans.clear();
        self.next_humans.extend(obs.humans.iter().map(|h| h.pos + h.vel * dt));
        let robot = Robot {
            pos: obs.pos,
            vel: obs.vel,
            heading: obs.heading,
            radius: obs.radius,
            v_pref: obs.v_pref,
            kinematics: world.kinematics,
            max_rotation: world.max_rotation,
        };
        let (_, axis) = Frame::toward(obs.pos, obs.local_goal, obs.heading);
        let time = obs.time + dt;
        for i in 0..set.len() {
            let m = robot.propagate(set.action(i, obs.v_pref, axis), dt);
            // Reward: exact closest approach to each pedestrian over the step.
            let mut d_min = f64::INFINITY;
            for h in &obs.humans {
                let d = closest_approach(h.pos - obs.pos, h.vel - m.vel, dt) - h.radius - obs.radius;
                d_min = d_min.min(d);
            }
            let d_g = world.field.distance(m.pos);
            let events = StepEvents {
                d_min,
                hit_obstacle: world.obstacles.swept_disc_hits(obs.pos, m.pos, obs.radius),
                d_g,
                time,
                theta_gl: theta_to(m.pos, m.heading, obs.local_goal),
                speed_ratio: m.speed_ratio,
            };
            let (reward, outcome) = world.reward.evaluate(&events, obs.radius, dt, world.time_limit);
            self.rewards.push(reward);
            self.outcomes.push(outcome);
            // J' in the frame of the new pose, x toward the (current) local goal.
            let (frame, _) = Frame::toward(m.pos, obs.local_goal, m.heading);
            let v = frame.rotate(m.vel);
            let robot_features =
                [d_g as f32, events.theta_gl as f32, v.x as f32, v.y as f32, obs.radius as f32, obs.v_pref as f32];
            self.rows.clear();
            self.order.clear();
            for (k, p) in self.next_humans.iter().enumerate() {
                self.order.push(((p - m.pos).norm() - obs.humans[k].radius, k));
            }
            if self.order.len() > slots {
                self.order.select_nth_unstable_by(slots - 1, |a, b| a.0.total_cmp(&b.0));
                self.order.truncate(slots);
            }
            for &(_, k) in &self.order {
                let h = &obs.humans[k];
                let p = frame.point(self.next_humans[k]);
                let hv = frame.rotate(h.vel);
                self.rows.push([p.x as f32, p.y as f32, hv.x as f32, hv.y as f32, (h.radius + obs.radius) as f32]);
            }
            self.batch.push_parts(&robot_features, &self.rows);
        }
    }

    /// The index of the best action given V(J') of each: R·`reward_scale` + γ_s·V, with no
    /// bootstrap after an action that ends the episode. An action that reaches the goal wins
    /// outright: the goal is the largest terminal reward, so a bootstrapped value that beats it
    /// is an overestimate, and trusting it makes the robot hover beside its goal.
    pub fn best(&self, values: &[f32], reward_scale: f64, discount: f64) -> usize {
        let reaches_goal = self.outcomes.contains(&Outcome::Success);
        let mut best = (f64::NEG_INFINITY, 0);
        for (i, (&r, &o)) in self.rewards.iter().zip(&self.outcomes).enumerate() {
            if reaches_goal && o != Outcome::Success {
                continue;
            }
            let future =
                if o == Outcome::Running { discount * values.get(i).copied().unwrap_or(0.0) as f64 } else { 0.0 };
            let score = r * reward_scale + future;
            if score > best.0 {
                best = (score, i);
            }
        }
        best.1
    }
}
