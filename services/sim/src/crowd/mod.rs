//! The pedestrians: their routes and behaviours, and the two crowd models that move them
//! (the Social Force Model and ORCA). The robot is invisible to them unless the scenario says not.
//!
//! The social force integrates a decision step in sub-steps of at most [`MAX_SUBSTEP`] seconds
//! (an ODE, stable only at short steps). ORCA plans velocities that are held for a whole step, as
//! RVO2 does, and splits the step into such sub-steps only when its plan cannot guarantee the
//! step collision-free (see [`orca::OrcaReplan`]). Either way every agent moves in a straight
//! line within each sub-step, and the positions at every sub-step boundary are kept, so the
//! environment can test collisions exactly over the step.

pub mod orca;
pub mod sfm;

use crate::geometry::Vec2;
use crate::obstacles::ObstacleSet;
use orca::OrcaReplan;
use serde::{Deserialize, Serialize};

/// Longest integration sub-step of a crowd model (s): always for the social force, and for ORCA
/// when it replans within a step.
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
    /// How long this pedestrian will stand blocked short of its waypoint before it gives way (s).
    pub patience_s: f64,
    /// How long it has stood blocked so far (s).
    pub blocked_s: f64,
    /// While positive, it is giving way: backing off from its waypoint (s left).
    pub giving_way_s: f64,
}

/// How long a blocked pedestrian backs off (s), and at what share of its preferred speed.
pub const GIVE_WAY_S: f64 = 2.5;
const GIVE_WAY_SPEED_SHARE: f64 = 0.7;

/// A pedestrian counts as blocked while it nears its waypoint slower than this share of its
/// preferred speed.
const BLOCKED_SPEED_SHARE: f64 = 0.15;

impl Human {
    /// `n` pedestrians from rest on a circle of `radius` (angle i·2π/n + 0.01·i), each walking to
    /// its antipode: RVO2's circle benchmark, the crowd tests' and the benches' dense crossing.
    pub fn antipodal_circle(n: usize, radius: f64) -> Vec<Human> {
        (0..n)
            .map(|i| {
                let th = std::f64::consts::TAU * i as f64 / n as f64 + 0.01 * i as f64;
                let p = Vec2::new(th.cos(), th.sin()) * radius;
                Human {
                    agent: Agent { pos: p, vel: Vec2::zeros(), radius: 0.3, v_pref: 1.0 },
                    behavior: Behavior::Goal,
                    route: vec![-p],
                    next: 0,
                    group: None,
                    patience_s: f64::INFINITY,
                    blocked_s: 0.0,
                    giving_way_s: 0.0,
                }
            })
            .collect()
    }

    /// Distance at which a waypoint counts as reached (m). The final goal of a `Goal` walker
    /// must be reached more closely, so it ends up standing on it.
    fn waypoint_tolerance(&self) -> f64 {
        (2.0 * self.agent.radius).max(0.3)
    }

    /// The velocity this pedestrian would like to walk at, advancing its waypoint when reached.
    /// A waypoint counts as reached within [`Self::waypoint_tolerance`] only once the way to the
    /// one after it is clear of `obstacles`: routes turn at door jambs and wall ends, and a
    /// walker that turned early would press into the jamb and stand there for good.
    pub fn preferred_velocity(&mut self, obstacles: &ObstacleSet) -> Vec2 {
        if self.behavior == Behavior::Static || self.route.is_empty() {
            return Vec2::zeros();
        }
        if self.giving_way_s > 0.0 {
            // Back off and to its right (45° off the way it came), clearing the line it blocked.
            let forward = self.route[self.next] - self.agent.pos;
            let dist = forward.norm();
            if dist < 1e-9 {
                return Vec2::zeros();
            }
            let f = forward / dist;
            let aside = Vec2::new(f.y - f.x, -f.x - f.y) * std::f64::consts::FRAC_1_SQRT_2;
            return aside * (GIVE_WAY_SPEED_SHARE * self.agent.v_pref);
        }
        // Waypoints passed in this call: a loop whose every waypoint is within reach would
        // otherwise go round it for ever.
        let mut passed = 0;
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
                _ if dist < self.waypoint_tolerance() && (dist < 0.25 || self.sees_next(obstacles)) => {
                    self.next = (self.next + 1) % self.route.len();
                    passed += 1;
                    // A one-waypoint loop, or one with every waypoint within reach: it stands.
                    // (A `Goal` route ends at its last waypoint above, so only a loop gets here.)
                    if passed >= self.route.len() {
                        return Vec2::zeros();
                    }
                }
                _ => return to / dist * self.agent.v_pref,
            }
        }
    }
}

impl Human {
    /// Counts the time this pedestrian has stood blocked short of its waypoint over the last
    /// `dt`, and makes it give way once that exceeds its patience. Social-force walkers meeting
    /// head-on where there is no room to pass (a doorway, a narrow corridor) hold each other in
    /// a standoff for good; people resolve it by one of them stepping back, the less patient first.
    fn update_patience(&mut self, dt: f64) {
        if self.giving_way_s > 0.0 {
            self.giving_way_s -= dt;
            return;
        }
        if self.behavior == Behavior::Static || self.route.is_empty() {
            return;
        }
        let forward = self.route[self.next] - self.agent.pos;
        let dist = forward.norm();
        // Progress toward the waypoint, not speed: a walker held in a standoff jitters sideways.
        let progressing = dist < 1e-9 || self.agent.vel.dot(&forward) / dist >= BLOCKED_SPEED_SHARE * self.agent.v_pref;
        let arrived =
            self.behavior == Behavior::Goal && self.next + 1 == self.route.len() && dist < self.waypoint_tolerance();
        if progressing || arrived {
            self.blocked_s = 0.0;
            return;
        }
        self.blocked_s += dt;
        if self.blocked_s >= self.patience_s {
            self.blocked_s = 0.0;
            self.giving_way_s = GIVE_WAY_S;
        }
    }

    /// Whether the straight way from here to the waypoint after the current one keeps this
    /// pedestrian's disc off every obstacle.
    fn sees_next(&self, obstacles: &ObstacleSet) -> bool {
        if obstacles.is_empty() {
            return true;
        }
        let following = (self.next + 1) % self.route.len();
        obstacles.segment_clear(self.agent.pos, self.route[following], self.agent.radius)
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
    // Boxed: ORCA keeps its scratch buffers inline, which would make every crowd that size.
    Orca(Box<orca::Orca>),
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
            CrowdModelKind::Orca => Model::Orca(Box::new(orca::Orca::new(orca_params, obstacles))),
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
        let max_substeps = (dt / MAX_SUBSTEP - 1e-9).ceil().max(1.0) as usize;
        self.trace.clear();
        self.trace.extend(self.humans.iter().map(|p| p.agent.pos));
        let robot_slice: &[Agent] = if self.robot_visible { std::slice::from_ref(robot) } else { &[] };
        let Self { humans, model, agents, preferred, groups, trace, .. } = self;
        Self::gather(humans, agents, preferred, groups, obstacles);
        let substeps = match model {
            Model::Sfm(m) => {
                let h = dt / max_substeps as f64;
                for k in 0..max_substeps {
                    if k > 0 {
                        Self::gather(humans, agents, preferred, groups, obstacles);
                    }
                    m.step(agents, preferred, groups, robot_slice, obstacles, h);
                    Self::scatter(humans, agents, trace);
                }
                max_substeps
            }
            Model::Orca(m) => {
                // The plan for the whole step decides how the step is taken.
                let (substeps, mut planned) = match m.params().replan {
                    OrcaReplan::EveryStep => (1, false),
                    OrcaReplan::EverySubstep => (max_substeps, false),
                    OrcaReplan::WhenInfeasible => {
                        let info = m.plan(agents, preferred, robot_slice, dt);
                        // Without overlaps the plan does not depend on the step length, so it
                        // also serves as the first sub-step's.
                        if info.infeasible {
                            (max_substeps, !info.uses_dt)
                        } else {
                            (1, true)
                        }
                    }
                };
                let h = dt / substeps as f64;
                for k in 0..substeps {
                    if k > 0 {
                        Self::gather(humans, agents, preferred, groups, obstacles);
                    }
                    if !std::mem::take(&mut planned) {
                        m.plan(agents, preferred, robot_slice, h);
                    }
                    m.apply(agents, h);
                    Self::scatter(humans, agents, trace);
                }
                substeps
            }
        };
        self.substeps = substeps;
        for human in &mut self.humans {
            human.update_patience(dt);
        }
        debug_assert_eq!(self.trace.len(), (substeps + 1) * n);
    }

    /// The models' view of the pedestrians at the start of a sub-step: their discs, preferred
    /// velocities (advancing waypoints that have been reached) and groups.
    fn gather(
        humans: &mut [Human],
        agents: &mut Vec<Agent>,
        preferred: &mut Vec<Vec2>,
        groups: &mut Vec<Option<u32>>,
        obstacles: &ObstacleSet,
    ) {
        agents.clear();
        preferred.clear();
        groups.clear();
        for human in humans {
            preferred.push(human.preferred_velocity(obstacles));
            agents.push(human.agent);
            groups.push(human.group);
        }
    }

    /// Takes the moved discs back (static pedestrians stay put) and records the positions.
    fn scatter(humans: &mut [Human], agents: &[Agent], trace: &mut Vec<Vec2>) {
        for (human, agent) in humans.iter_mut().zip(agents) {
            if human.behavior == Behavior::Static {
                human.agent.vel = Vec2::zeros();
            } else {
                human.agent.pos = agent.pos;
                human.agent.vel = agent.vel;
            }
        }
        trace.extend(humans.iter().map(|p| p.agent.pos));
    }
}

/// What the crowd models' tests share, so that ORCA and the social force meet the same shapes.
#[cfg(test)]
mod fixtures {
    use super::Agent;
    use crate::geometry::Vec2;
    use crate::obstacles::Polygon;

    /// CrowdNav's pedestrian at rest at (x, y): radius 0.3 m, preferring 1 m/s.
    pub(super) fn agent(x: f64, y: f64) -> Agent {
        Agent { pos: Vec2::new(x, y), vel: Vec2::zeros(), radius: 0.3, v_pref: 1.0 }
    }

    /// A chevron whose vertex at (0, −2.2) is not convex, where the models' obstacle handling
    /// takes its rarer branches.
    pub(super) fn chevron() -> Polygon {
        let points = [(-1.0, -3.0), (1.0, -3.0), (1.0, -1.5), (0.0, -2.2), (-1.0, -1.5)];
        Polygon::new(points.iter().map(|&(x, y)| Vec2::new(x, y)).collect()).unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::orca::{Orca, OrcaParams, OrcaReplan};
    use super::sfm::SfmParams;
    use super::*;

    const DT: f64 = 0.25;

    fn orca_crowd(humans: Vec<Human>, replan: OrcaReplan) -> Crowd {
        let params = OrcaParams { replan, ..OrcaParams::default() };
        Crowd::new(humans, CrowdModelKind::Orca, SfmParams::default(), params, &ObstacleSet::default(), false)
    }

    fn robot() -> Agent {
        Agent { pos: Vec2::new(50.0, 50.0), vel: Vec2::zeros(), radius: 0.3, v_pref: 1.0 }
    }

    fn positions(c: &Crowd) -> Vec<Vec2> {
        c.humans().iter().map(|h| h.agent.pos).collect()
    }

    /// A whole step of `Orca::step` at `dt` on the crowd's own discs and preferred velocities:
    /// RVO2's `doStep` with its time step at Δt.
    fn one_rvo2_step(humans: &[Human], dt: f64) -> Vec<Vec2> {
        let mut humans = humans.to_vec();
        let none = ObstacleSet::default();
        let preferred: Vec<Vec2> = humans.iter_mut().map(|h| h.preferred_velocity(&none)).collect();
        let mut agents: Vec<Agent> = humans.iter().map(|h| h.agent).collect();
        Orca::new(OrcaParams::default(), &ObstacleSet::default()).step(&mut agents, &preferred, &[], dt);
        agents.iter().map(|a| a.pos).collect()
    }

    /// A loop whose every waypoint lies within reach of the walker (here 0.1 m apart, its
    /// tolerance is 0.6 m) once made `preferred_velocity` advance around it for ever: the
    /// scenario fuzzer hung on one. It stands instead, as a one-waypoint loop does.
    #[test]
    fn a_loop_within_reach_of_every_waypoint_stands() {
        let mut human = Human::antipodal_circle(1, 1.0).remove(0);
        human.agent.pos = Vec2::new(0.05, 0.0);
        human.behavior = Behavior::Loop;
        human.route = vec![Vec2::new(0.0, 0.0), Vec2::new(0.1, 0.0)];
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let v = human.preferred_velocity(&ObstacleSet::default());
            let _ = tx.send((v, human.next));
        });
        let (v, next) = rx.recv_timeout(std::time::Duration::from_secs(10)).expect("preferred_velocity returned");
        assert_eq!(v, Vec2::zeros());
        assert!(next < 2);
    }

    #[test]
    fn a_feasible_orca_step_is_one_rvo2_step_with_a_linear_trace() {
        // Five people far apart on a circle of 4 m: every program is feasible from the start.
        let mut crowd = orca_crowd(Human::antipodal_circle(5, 4.0), OrcaReplan::WhenInfeasible);
        for _ in 0..4 {
            let expected = one_rvo2_step(crowd.humans(), DT);
            let start = positions(&crowd);
            crowd.step(DT, &robot(), &ObstacleSet::default());
            assert_eq!(crowd.substeps(), 1);
            assert_eq!(positions(&crowd), expected);
            // The trace is the step's two ends: the motion within it is a straight line.
            assert_eq!(crowd.trace_row(0), &start[..]);
            assert_eq!(crowd.trace_row(1), &expected[..]);
        }
    }

    #[test]
    fn an_infeasible_orca_step_is_taken_in_sub_steps_as_every_substep_takes_it() {
        // Twenty people on a circle of 1.2 m are nearly in contact: someone's program is
        // infeasible, so ORCA's guarantee does not hold for the step.
        let humans = Human::antipodal_circle(20, 1.2);
        let mut adaptive = orca_crowd(humans.clone(), OrcaReplan::WhenInfeasible);
        let mut fine = orca_crowd(humans, OrcaReplan::EverySubstep);
        adaptive.step(DT, &robot(), &ObstacleSet::default());
        fine.step(DT, &robot(), &ObstacleSet::default());
        assert_eq!(adaptive.substeps(), 5);
        assert_eq!(fine.substeps(), 5);
        assert_eq!(positions(&adaptive), positions(&fine));
        for k in 0..=5 {
            assert_eq!(adaptive.trace_row(k), fine.trace_row(k), "row {k}");
        }
    }

    #[test]
    fn replan_modes_take_the_documented_number_of_sub_steps() {
        let mut every_step = orca_crowd(Human::antipodal_circle(20, 1.2), OrcaReplan::EveryStep);
        let expected = one_rvo2_step(every_step.humans(), DT);
        every_step.step(DT, &robot(), &ObstacleSet::default());
        assert_eq!(every_step.substeps(), 1);
        assert_eq!(positions(&every_step), expected);
        let mut every_substep = orca_crowd(Human::antipodal_circle(5, 4.0), OrcaReplan::EverySubstep);
        every_substep.step(DT, &robot(), &ObstacleSet::default());
        assert_eq!(every_substep.substeps(), 5);
        // The social force always integrates in sub-steps.
        let mut sfm = Crowd::new(
            Human::antipodal_circle(5, 4.0),
            CrowdModelKind::Sfm,
            SfmParams::default(),
            OrcaParams::default(),
            &ObstacleSet::default(),
            false,
        );
        sfm.step(DT, &robot(), &ObstacleSet::default());
        assert_eq!(sfm.substeps(), 5);
    }

    #[test]
    fn replan_is_read_from_config_with_a_default() {
        let p: OrcaParams = toml::from_str("replan = \"every_substep\"").unwrap();
        assert_eq!(p.replan, OrcaReplan::EverySubstep);
        let p: OrcaParams = toml::from_str("time_horizon = 4.0").unwrap();
        assert_eq!(p.replan, OrcaReplan::WhenInfeasible);
        assert!(toml::from_str::<OrcaParams>("replan = \"sometimes\"").is_err());
    }
}
