//! The data behind the paper's method figures, computed with the simulator's own code so that
//! a figure cannot drift from what the robot is trained and evaluated on:
//!
//! * [`local_goal_plan`] (Fig. 1): the A* path from a scenario's start and, at points along it,
//!   d_g and the local goal g^l, from the environment's own [`DistanceField`]
//!   (`path_from`, `distance`, `local_goal`) and lookahead.
//! * [`reward_maps`] (Fig. 2): the reward of Eq. 9 for a one-step move in every direction and
//!   at every speed around the robot, for a local goal at a given angle and a given FOV, through
//!   [`Robot::propagate`], [`theta_to`] and [`RewardConfig::evaluate`] — the chain
//!   `Env::step` scores a step with.
//!
//! [`DistanceField`]: socialstar_sim::grid::DistanceField

use std::f64::consts::{FRAC_PI_3, FRAC_PI_6, PI};

use socialstar_sim::env::{theta_to, Env, EnvConfig, RewardConfig, RewardVariant, StepEvents};
use socialstar_sim::robot::{Action, Robot};
use socialstar_sim::scenario::{Kinematics, Scenario};
use socialstar_sim::Vec2;

use crate::error::ReportError;

/// One point of the A* path and what the robot would get there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalGoalSample {
    /// The point, `arc` metres along the path from the start.
    pub pos: Vec2,
    pub arc: f64,
    /// d_g there: the A* path length to the goal (m).
    pub d_g: f64,
    /// The local goal g^l the environment would give a robot there.
    pub local_goal: Vec2,
}

/// The A* path of a scenario with the local goals along it (Fig. 1).
#[derive(Debug, Clone, PartialEq)]
pub struct LocalGoalPlan {
    /// The robot's start as the environment places it (snapped to a free cell).
    pub start: Vec2,
    pub goal: Vec2,
    /// The A* path from the start to the goal, as the environment plans it.
    pub path: Vec<Vec2>,
    /// Points every `spacing` metres along the path, while the episode would still run
    /// (d_g ≥ g_off).
    pub samples: Vec<LocalGoalSample>,
    /// The arc length within which the local goal lies (m).
    pub lookahead: f64,
    pub robot_radius: f64,
}

/// The A* path of `scenario` under `env` and, every `spacing` m along it, d_g and the local
/// goal: what a robot that followed the path exactly would be given at each point.
pub fn local_goal_plan(scenario: &Scenario, env: &EnvConfig, spacing: f64) -> Result<LocalGoalPlan, ReportError> {
    let name = scenario.spec.name.clone();
    let bad = |message: String| ReportError::Scenario { scenario: name.clone(), message };
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(bad(format!("the local goals' spacing must be a length > 0 m, got {spacing}")));
    }
    let mut sim = Env::new(scenario.clone(), *env).map_err(|e| bad(e.to_string()))?;
    // The start and the goal as an episode sees them (both may be snapped to a free cell).
    let obs = sim.reset(0).map_err(|e| bad(e.to_string()))?;
    let (start, goal, radius) = (obs.pos, obs.goal, obs.radius);
    let world = sim.world();
    let field = &world.field;
    let mut path = Vec::new();
    field.path_from(start, f64::INFINITY, &mut path);
    let goal_offset = world.reward.goal_offset_radii * radius;
    let mut scratch = Vec::new();
    let mut samples = Vec::new();
    let length = path_length(&path);
    for k in 0.. {
        let arc = k as f64 * spacing;
        if arc > length {
            break;
        }
        let Some(pos) = point_at(&path, arc) else { break };
        let d_g = field.distance(pos);
        if d_g < goal_offset {
            break;
        }
        let local_goal = field.local_goal(pos, world.lookahead, &mut scratch);
        samples.push(LocalGoalSample { pos, arc, d_g, local_goal });
    }
    Ok(LocalGoalPlan { start, goal, path, samples, lookahead: world.lookahead, robot_radius: radius })
}

/// The arc length of a polyline.
fn path_length(path: &[Vec2]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// The point `arc` metres along `path` (its end past its length; `None` for an empty path).
fn point_at(path: &[Vec2], arc: f64) -> Option<Vec2> {
    let mut left = arc;
    for w in path.windows(2) {
        let seg = (w[1] - w[0]).norm();
        if left <= seg {
            return Some(if seg > 0.0 { w[0] + (w[1] - w[0]) * (left / seg) } else { w[0] });
        }
        left -= seg;
    }
    path.last().copied()
}

/// The two FOVs of Fig. 2 (a: π/6, b: π/3).
pub const FIG2_FOVS: [f64; 2] = [FRAC_PI_6, FRAC_PI_3];
/// The local goal's directions of Fig. 2, from the robot's heading (rad).
pub const FIG2_GOAL_ANGLES: [f64; 4] = [-2.0, -1.0, 1.0, 2.0];
/// Fig. 2's polar grid: sectors of direction…
pub const REWARD_SECTORS: usize = 72;
/// …and rings of speed.
pub const REWARD_RINGS: usize = 6;

/// One polar cell of a reward map: a move in directions `dir0..dir1` (rad, robot frame) at
/// speeds `v0..v1` (m/s), scored at its centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardCell {
    pub dir0: f64,
    pub dir1: f64,
    pub v0: f64,
    pub v1: f64,
    /// The reward of the move in the centre direction at the centre speed.
    pub reward: f64,
}

impl RewardCell {
    pub fn direction(&self) -> f64 {
        (self.dir0 + self.dir1) / 2.0
    }

    pub fn speed(&self) -> f64 {
        (self.v0 + self.v1) / 2.0
    }
}

/// The reward around the robot for one FOV and one local-goal direction.
#[derive(Debug, Clone, PartialEq)]
pub struct RewardPanel {
    pub fov: f64,
    /// The local goal's direction from the robot's heading (rad).
    pub goal_angle: f64,
    pub cells: Vec<RewardCell>,
}

/// Fig. 2: a [`RewardPanel`] per FOV and local-goal direction, FOV by FOV.
#[derive(Debug, Clone, PartialEq)]
pub struct RewardMaps {
    pub panels: Vec<RewardPanel>,
    pub v_pref: f64,
    pub dt: f64,
    /// The local goal's distance from the robot (m): the lookahead.
    pub goal_distance: f64,
    /// The reward's constants (Eq. 9's variant; each panel has its own FOV).
    pub reward: RewardConfig,
}

/// What one move is scored against: the robot at the origin facing +x, and the reward.
#[derive(Debug, Clone, Copy)]
pub struct MoveScorer {
    /// Holonomic, so that one step can go in any direction: a unicycle's turn limit would leave
    /// most of the map empty, and the reward depends only on where the step ends and its heading.
    pub robot: Robot,
    pub reward: RewardConfig,
    pub dt: f64,
}

impl MoveScorer {
    /// The robot of `scenario` (radius, v_pref, Δt) at the origin, scored with `reward` (Eq. 9's
    /// variant whatever `reward` says, since Fig. 2 is Eq. 9's) at the field of view `fov`.
    pub fn new(scenario: &Scenario, env: &EnvConfig, reward: RewardConfig, fov: f64) -> Self {
        let r = &scenario.spec.robot;
        let robot = Robot {
            pos: Vec2::zeros(),
            vel: Vec2::zeros(),
            heading: 0.0,
            radius: r.radius,
            v_pref: r.v_pref,
            kinematics: Kinematics::Holonomic,
            max_rotation: env.max_rotation,
        };
        let reward = RewardConfig { variant: RewardVariant::Paper, fov, ..reward };
        MoveScorer { robot, reward, dt: scenario.spec.time_step }
    }

    /// The reward of Eq. 9 for one step in `direction` (rad) at `speed` (m/s) with the local
    /// goal at `local_goal`, no pedestrian near, far from the goal and early in the episode: the
    /// progress term, through the same calls as `Env::step`.
    pub fn reward(&self, direction: f64, speed: f64, local_goal: Vec2) -> f64 {
        let action = Action::Xy { vx: speed * direction.cos(), vy: speed * direction.sin() };
        let motion = self.robot.propagate(action, self.dt);
        let events = StepEvents {
            d_min: f64::INFINITY,
            hit_obstacle: false,
            d_g: f64::INFINITY,
            time: self.dt,
            theta_gl: theta_to(motion.pos, motion.heading, local_goal),
            speed_ratio: motion.speed_ratio,
        };
        self.reward.evaluate(&events, self.robot.radius, self.dt, f64::INFINITY).0
    }
}

/// Fig. 2 for `scenario`'s robot: for each FOV of [`FIG2_FOVS`] and each local-goal direction
/// of [`FIG2_GOAL_ANGLES`] (the goal `env.lookahead` m away), the reward of a move in each of
/// [`REWARD_SECTORS`] directions at each of [`REWARD_RINGS`] speeds up to v_pref.
pub fn reward_maps(scenario: &Scenario, env: &EnvConfig, reward: RewardConfig) -> RewardMaps {
    let v_pref = scenario.spec.robot.v_pref;
    let sector = 2.0 * PI / REWARD_SECTORS as f64;
    let ring = v_pref / REWARD_RINGS as f64;
    let mut panels = Vec::new();
    for fov in FIG2_FOVS {
        let scorer = MoveScorer::new(scenario, env, reward, fov);
        for goal_angle in FIG2_GOAL_ANGLES {
            let local_goal = Vec2::new(goal_angle.cos(), goal_angle.sin()) * env.lookahead;
            let mut cells = Vec::with_capacity(REWARD_SECTORS * REWARD_RINGS);
            for j in 0..REWARD_RINGS {
                for k in 0..REWARD_SECTORS {
                    let (dir0, v0) = (-PI + k as f64 * sector, j as f64 * ring);
                    let mut cell = RewardCell { dir0, dir1: dir0 + sector, v0, v1: v0 + ring, reward: 0.0 };
                    cell.reward = scorer.reward(cell.direction(), cell.speed(), local_goal);
                    cells.push(cell);
                }
            }
            panels.push(RewardPanel { fov, goal_angle, cells });
        }
    }
    let reward = RewardConfig { variant: RewardVariant::Paper, ..reward };
    RewardMaps { panels, v_pref, dt: scenario.spec.time_step, goal_distance: env.lookahead, reward }
}

#[cfg(test)]
mod tests {
    use socialstar_sim::geometry::{point_segment_distance, wrap_angle};

    use super::*;

    fn distance_to_path(p: Vec2, path: &[Vec2]) -> f64 {
        path.windows(2).map(|w| point_segment_distance(p, w[0], w[1])).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn local_goals_lie_on_the_astar_path_within_the_lookahead() {
        let sc = Scenario::load("paper_s4").unwrap();
        let env = EnvConfig::default();
        let plan = local_goal_plan(&sc, &env, 2.0).unwrap();
        let res = sc.spec.map.resolution;
        assert!(plan.samples.len() >= 4, "{} samples", plan.samples.len());
        // The first is what the environment itself gives at the start.
        let mut sim = Env::new(sc.clone(), env).unwrap();
        let obs = sim.reset(0).unwrap();
        assert_eq!(plan.samples[0].local_goal, obs.local_goal);
        assert_eq!(plan.samples[0].d_g, obs.d_g);
        let length = path_length(&plan.path);
        for (k, s) in plan.samples.iter().enumerate() {
            // On the path (the field's descent from a nearby point may take the neighbouring cell).
            assert!(distance_to_path(s.local_goal, &plan.path) <= res * 1.5, "sample {k}: {s:?}");
            assert!(distance_to_path(s.pos, &plan.path) < 1e-9);
            // Ahead of the robot by at most the lookahead, and closer to the goal.
            let ahead = (s.local_goal - s.pos).norm();
            assert!(ahead <= plan.lookahead + 1e-9 && ahead > 0.0, "sample {k}: {ahead}");
            assert!(sim.world().field.distance(s.local_goal) < s.d_g, "sample {k}");
            // d_g along an optimal path falls as fast as the path goes.
            assert!((s.d_g - (length - s.arc)).abs() <= 2.0 * res, "sample {k}: {} vs {}", s.d_g, length - s.arc);
        }
        // Behind the wall (y = 2.5) the line of sight pulls g^l short of the full lookahead.
        assert!(plan.samples.iter().any(|s| (s.local_goal - s.pos).norm() < plan.lookahead - 0.3), "{plan:?}");
        assert!(local_goal_plan(&sc, &env, 0.0).is_err());
    }

    #[test]
    fn reward_maps_are_the_reward_functions_values() {
        let sc = Scenario::load("paper_s1").unwrap();
        let env = EnvConfig::default();
        let maps = reward_maps(&sc, &env, RewardConfig::default());
        assert_eq!(maps.panels.len(), FIG2_FOVS.len() * FIG2_GOAL_ANGLES.len());
        let (dt, v_pref) = (sc.spec.time_step, sc.spec.robot.v_pref);
        for panel in &maps.panels {
            assert_eq!(panel.cells.len(), REWARD_SECTORS * REWARD_RINGS);
            let g = Vec2::new(panel.goal_angle.cos(), panel.goal_angle.sin()) * env.lookahead;
            let cfg = RewardConfig { fov: panel.fov, ..RewardConfig::default() };
            for cell in panel.cells.iter().step_by(37) {
                // Built here by hand: the step ends at speed·Δt along its direction, facing it.
                let (d, v) = (cell.direction(), cell.speed());
                let end = Vec2::new(d.cos(), d.sin()) * (v * dt);
                let theta = theta_to(end, d, g);
                let events = StepEvents {
                    d_min: f64::INFINITY,
                    hit_obstacle: false,
                    d_g: 100.0,
                    time: dt,
                    theta_gl: theta,
                    speed_ratio: v / v_pref,
                };
                let (want, _) = cfg.evaluate(&events, 0.3, dt, 60.0);
                assert!((cell.reward - want).abs() < 1e-9, "{cell:?}: {want}");
                // Eq. 9's last branch: α (FOV − |θ|) T Δt v*.
                let eq9 = cfg.alpha * (panel.fov - theta.abs()) * cfg.progress_time * dt * v / v_pref;
                assert!((cell.reward - eq9).abs() < 1e-9, "{cell:?}: {eq9}");
                // A reward within the FOV of the local goal's direction, a punishment outside (θ is
                // taken from where the step ends, which turns the direction to g^l by < 0.1 rad).
                let off = wrap_angle(d - panel.goal_angle).abs();
                if off < panel.fov - 0.1 {
                    assert!(cell.reward > 0.0, "{cell:?}");
                } else if off > panel.fov + 0.1 {
                    assert!(cell.reward < 0.0, "{cell:?}");
                }
            }
        }
        // Straight at the local goal at v_pref: α · FOV · T · Δt.
        let scorer = MoveScorer::new(&sc, &env, RewardConfig::default(), FRAC_PI_6);
        let g = Vec2::new(1.0f64.cos(), 1.0f64.sin()) * env.lookahead;
        let best = scorer.reward(1.0, v_pref, g);
        assert!((best - FRAC_PI_6 * 25.0 * dt).abs() < 1e-9, "{best}");
        // The CrowdNav variant pays nothing for progress; Fig. 2 is Eq. 9 whatever it is given.
        let crowdnav = MoveScorer::new(&sc, &env, RewardConfig { alpha: 1.0, ..RewardConfig::crowdnav() }, FRAC_PI_6);
        assert!(crowdnav.reward(1.0, v_pref, g) > 0.0);
    }
}
