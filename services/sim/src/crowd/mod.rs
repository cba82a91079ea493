//! The pedestrians: their routes and behaviours, and the two crowd models that move them
//! (the Social Force Model and ORCA). The robot is invisible to them unless the scenario says not.
//!
//! A decision step is split into sub-steps of at most [`MAX_SUBSTEP`] seconds; the positions at
//! every sub-step boundary are kept so the environment can test collisions exactly over the step.

pub mod orca;
pub mod sfm;

use crate::geometry::Vec2;
use crate::obstacles::ObstacleSet;
use serde::{Deserialize, Serialize};

/// Longest integration sub-step of a crowd model (s). ORCA replans at every sub-step too: at
/// CrowdNav's 0.25 s a dense crowd of 20 overlaps by up to 8 cm (as RVO2 itself does).
pub const MAX_SUBSTEP: f64 = 0.05;

/// A disc agent as the crowd models see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agent {
    pub pos: Vec2,
    pub vel: Vec2,
    pub radius: f64,
    /// Preferred (and, for ORCA, maximum) speed, m/s.
    pub v_pref: f64,
}

/// What a pedestrian does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Behavior {
    /// Walk the route to the goal, then stop there.
    #[default]
    Goal,
    /// Stand at the start.
    Static,
    /// Walk the waypoints in a cycle.
    Loop,
}

/// Which crowd model moves the pedestrians.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CrowdModelKind {
    #[default]
    Sfm,
    Orca,
}

/// One pedestrian: its physical state and where it is heading.
#[derive(Debug, Clone, PartialEq)]
pub struct Human {
    pub agent: Agent,
    pub behavior: Behavior,
    /// Waypoints in order; for `Goal` the last one is the goal, for `Loop` they repeat.
    pub route: Vec<Vec2>,
    /// Index of the waypoint being walked to.
    pub next: usize,
    /// Pedestrians with the same group id walk together.
    pub group: Option<u32>,
}

impl Human {
    /// Distance at which a waypoint counts as reached (m). The final goal of a `Goal` walker
    /// must be reached more closely, so it ends up standing on it.
    fn waypoint_tolerance(&self) -> f64 {
        (2.0 * self.agent.radius).max(0.3)
    }

    /// The velocity this pedestrian would like to walk at, advancing its waypoint when reached.
    pub fn preferred_velocity(&mut self) -> Vec2 {
        if self.behavior == Behavior::Static || self.route.is_empty() {
            return Vec2::zeros();
        }
        loop {
            let target = self.route[self.next];
            let to = target - self.agent.pos;
            let dist = to.norm();
            let last = self.next + 1 == self.route.len();
            match self.behavior {
                Behavior::Goal if last => {
                    // Slow down on the final approach so the pedestrian stops at its goal.
                    if dist < 1e-3 {
                        return Vec2::zeros();
                    }
                    let speed = self.agent.v_pref.min(dist / 0.5);
                    return to / dist * speed;
                }
                _ if dist < self.waypoint_tolerance() => {
                    self.next = (self.next + 1) % self.route.len();
                    if self.behavior == Behavior::Loop && self.route.len() == 1 {
                        return Vec2::zeros();
                    }
                }
                _ => return to / dist * self.agent.v_pref,
            }
        }
    }
}

/// The crowd: pedestrians plus the model that moves them and reusable scratch buffers.
#[derive(Debug, Clone)]
pub struct Crowd {
    humans: Vec<Human>,
    model: Model,
    robot_visible: bool,
    // Scratch, reused every step.
    agents: Vec<Agent>,
    preferred: Vec<Vec2>,
    groups: Vec<Option<u32>>,
    /// Positions at every sub-step boundary of the last step, row-major
    /// (`substeps + 1` rows of `humans.len()` positions).
    trace: Vec<Vec2>,
    substeps: usize,
}

#[derive(Debug, Clone)]
enum Model {
    Sfm(sfm::SocialForce),
    Orca(orca::Orca),
}

impl Crowd {
    /// A crowd moved by `kind`, among `obstacles`.
    pub fn new(
        humans: Vec<Human>,
        kind: CrowdModelKind,
        sfm_params: sfm::SfmParams,
        orca_params: orca::OrcaParams,
        obstacles: &ObstacleSet,
        robot_visible: bool,
    ) -> Self {
        let model = match kind {
            CrowdModelKind::Sfm => Model::Sfm(sfm::SocialForce::new(sfm_params)),
            CrowdModelKind::Orca => Model::Orca(orca::Orca::new(orca_params, obstacles)),
        };
        let n = humans.len();
        Self {
            humans,
            model,
            robot_visible,
            agents: Vec::with_capacity(n),
            preferred: Vec::with_capacity(n),
            groups: Vec::with_capacity(n),
            trace: Vec::with_capacity(8 * n),
            substeps: 0,
        }
    }

    /// The pedestrians.
    pub fn humans(&self) -> &[Human] {
        &self.humans
    }

    /// Number of sub-steps of the last [`Crowd::step`].
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Pedestrian positions at sub-step boundary `k` (0 = start of the last step).
    pub fn trace_row(&self, k: usize) -> &[Vec2] {
        let n = self.humans.len();
        &self.trace[k * n..(k + 1) * n]
    }

    /// Advances the crowd by `dt`. `robot` is the robot's disc; pedestrians react to it only if
    /// the scenario made the robot visible.
    pub fn step(&mut self, dt: f64, robot: &Agent, obstacles: &ObstacleSet) {
        let n = self.humans.len();
        // Both models run sub-steps of at most MAX_SUBSTEP: the social force is an ODE, and
        // ORCA keeps dense crowds apart only when it replans often enough.
        let substeps = (dt / MAX_SUBSTEP - 1e-9).ceil().max(1.0) as usize;
        let h = dt / substeps as f64;
        self.substeps = substeps;
        self.trace.clear();
        self.trace.extend(self.humans.iter().map(|p| p.agent.pos));
        let robot_slice: &[Agent] = if self.robot_visible { std::slice::from_ref(robot) } else { &[] };
        for _ in 0..substeps {
            self.agents.clear();
            self.preferred.clear();
            self.groups.clear();
            for human in &mut self.humans {
                let v = human.preferred_velocity();
                self.preferred.push(v);
                self.agents.push(human.agent);
                self.groups.push(human.group);
            }
            match &mut self.model {
                Model::Sfm(m) => m.step(&mut self.agents, &self.preferred, &self.groups, robot_slice, obstacles, h),
                Model::Orca(m) => m.step(&mut self.agents, &self.preferred, robot_slice, h),
            }
            for (human, agent) in self.humans.iter_mut().zip(&self.agents) {
                if human.behavior == Behavior::Static {
                    human.agent.vel = Vec2::zeros();
                } else {
                    human.agent.pos = agent.pos;
                    human.agent.vel = agent.vel;
                }
            }
            self.trace.extend(self.humans.iter().map(|p| p.agent.pos));
        }
        debug_assert_eq!(self.trace.len(), (substeps + 1) * n);
    }
}
