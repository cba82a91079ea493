//! The one-step lookahead of Eq. 5: for every action, propagate the robot by the action and the
//! observed pedestrians at constant velocity, score R(J, a) + γ_s V(J') and take the best.
//!
//! R uses the environment's reward function ([`RewardConfig::evaluate`]) with the exact
//! swept-disc tests against pedestrians and static obstacles, because the network does not see
//! obstacles. A policy may score with its own reward constants (SARL* scores with CrowdNav's
//! reward, which it was trained on, whatever the evaluation environment pays) — it is still the
//! same function, so the branches cannot disagree. The next states of all actions go into one
//! batch in the network's [`FeatureLayout`], so V is one forward pass. With a costmap horizon
//! (SARL*), actions whose pose that far ahead lies in an inflated obstacle cell are marked
//! blocked and never chosen. Nothing is allocated per decision once the buffers have grown.

use crate::actions::ActionSet;
use crate::features::{FeatureLayout, RobotPose, StateBatch, HUMAN_DIM};
use socialstar_sim::env::{theta_to, Frame, Observation, Outcome, RewardConfig, StepEvents, World};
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
    /// Per action, whether the costmap check dropped it (empty without a costmap).
    blocked: Vec<bool>,
    next_humans: Vec<Vec2>,
    order: Vec<(f64, usize)>,
    rows: Vec<[f32; HUMAN_DIM]>,
}

impl Lookahead {
    /// Buffers for Social A* states of `slots` pedestrians.
    pub fn new(slots: usize) -> Self {
        Self::with_layout(slots, FeatureLayout::SocialAStar)
    }

    /// Buffers for states of `slots` pedestrians in `layout`.
    pub fn with_layout(slots: usize, layout: FeatureLayout) -> Self {
        Self {
            batch: StateBatch::with_layout(slots, layout),
            rewards: Vec::new(),
            outcomes: Vec::new(),
            blocked: Vec::new(),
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

    /// Per action, whether the costmap check dropped it (empty when no costmap was asked for).
    pub fn blocked(&self) -> &[bool] {
        &self.blocked
    }

    /// Whether the costmap check dropped every action (the robot should rotate in place).
    pub fn all_blocked(&self) -> bool {
        !self.blocked.is_empty() && self.blocked.iter().all(|b| *b)
    }

    /// Fills the next state, reward and outcome of every action in `set`, scored with the
    /// world's own reward.
    pub fn expand(&mut self, obs: &Observation, world: &World, set: &ActionSet) {
        let reward = world.reward;
        self.expand_with(obs, world, set, &reward, None);
    }

    /// As [`Self::expand`], scoring with `reward` and, given a costmap horizon (s), marking the
    /// actions whose pose that far ahead touches an inflated obstacle cell as blocked.
    pub fn expand_with(
        &mut self,
        obs: &Observation,
        world: &World,
        set: &ActionSet,
        reward: &RewardConfig,
        costmap_horizon: Option<f64>,
    ) {
        let dt = world.dt;
        let slots = self.batch.slots();
        let layout = self.batch.layout();
        self.batch.clear();
        self.rewards.clear();
        self.outcomes.clear();
        self.blocked.clear();
        self.next_humans.clear();
        self.next_humans.extend(obs.humans.iter().map(|h| h.pos + h.vel * dt));
        let robot = robot_of(obs, world);
        let (_, axis) = Frame::toward(obs.pos, obs.local_goal, obs.heading);
        let time = obs.time + dt;
        for i in 0..set.len() {
            let action = set.action(i, obs.v_pref, axis);
            let m = robot.propagate(action, dt);
            if let Some(h) = costmap_horizon {
                self.blocked.push(crate::sarl_star::costmap_blocks(world, &robot, action, h));
            }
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
            let (r, outcome) = reward.evaluate(&events, obs.radius, dt, world.time_limit);
            self.rewards.push(r);
            self.outcomes.push(outcome);
            // J' in the frame of the new pose, x toward the (current) local goal.
            let (frame, _) = Frame::toward(m.pos, obs.local_goal, m.heading);
            let robot_features = match layout {
                FeatureLayout::SocialAStar => {
                    let v = frame.rotate(m.vel);
                    [d_g as f32, events.theta_gl as f32, v.x as f32, v.y as f32, obs.radius as f32, obs.v_pref as f32]
                }
                FeatureLayout::SarlStar => {
                    let pose = RobotPose {
                        pos: m.pos,
                        vel: m.vel,
                        heading: m.heading,
                        radius: obs.radius,
                        v_pref: obs.v_pref,
                        d_g,
                        kinematics: world.kinematics,
                    };
                    layout.robot_features(&pose, obs.local_goal)
                }
            };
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

    /// Action `i`'s score: R·`reward_scale` + γ_s·V(J'), without the bootstrap after an action
    /// that ends the episode.
    pub fn score_of(&self, i: usize, values: &[f32], reward_scale: f64, discount: f64) -> f64 {
        Self::score(self.rewards[i], self.outcomes[i], values.get(i).copied().unwrap_or(0.0), reward_scale, discount)
    }

    #[inline]
    fn score(reward: f64, outcome: Outcome, value: f32, reward_scale: f64, discount: f64) -> f64 {
        let future = if outcome == Outcome::Running { discount * value as f64 } else { 0.0 };
        reward * reward_scale + future
    }

    /// The index of the best action given V(J') of each: R·`reward_scale` + γ_s·V, with no
    /// bootstrap after an action that ends the episode. An action that reaches the goal wins
    /// outright: the goal is the largest terminal reward, so a bootstrapped value that beats it
    /// is an overestimate, and trusting it makes the robot hover beside its goal. Actions the
    /// costmap blocked are never chosen; if it blocked all of them the answer is 0 (stop) and
    /// [`Self::all_blocked`] says so.
    pub fn best(&self, values: &[f32], reward_scale: f64, discount: f64) -> usize {
        let open = |i: usize| !self.blocked.get(i).copied().unwrap_or(false);
        let reaches_goal = (0..self.outcomes.len()).any(|i| open(i) && self.outcomes[i] == Outcome::Success);
        let mut best = (f64::NEG_INFINITY, 0);
        for (i, (&r, &o)) in self.rewards.iter().zip(&self.outcomes).enumerate() {
            if (reaches_goal && o != Outcome::Success) || !open(i) {
                continue;
            }
            let score = Self::score(r, o, values.get(i).copied().unwrap_or(0.0), reward_scale, discount);
            if score > best.0 {
                best = (score, i);
            }
        }
        best.1
    }
}

/// The robot as the observation describes it.
pub(crate) fn robot_of(obs: &Observation, world: &World) -> Robot {
    Robot {
        pos: obs.pos,
        vel: obs.vel,
        heading: obs.heading,
        radius: obs.radius,
        v_pref: obs.v_pref,
        kinematics: world.kinematics,
        max_rotation: world.max_rotation,
    }
}
