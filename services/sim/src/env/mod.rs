//! The environment, Gymnasium-style: `reset(seed)` gives the first observation, `step(action)`
//! the next one with the reward of Eq. 9, the episode flags and an info record.
//!
//! Outcomes and rewards use the true state; only the pedestrians the robot observes carry noise.
//! Each episode seed feeds separate streams (scenario, crowd, noise, exploration), so two policies
//! on the same seed meet the same crowd while the robot stays invisible to it.
//!
//! The reward lives in `reward` and the observation in `observation`, both re-exported here.

mod observation;
mod reward;

pub use observation::{theta_to, Frame, HumanObs, JointState, Observation};
pub use reward::{Outcome, RewardConfig, RewardVariant, StepEvents};

use crate::crowd::{orca::OrcaParams, sfm::SfmParams, Agent, Behavior, Crowd, Human};
use crate::geometry::{closest_approach, wrap_angle, Vec2};
use crate::grid::{astar, smooth_path, DistanceField, OccupancyGrid};
use crate::obstacles::ObstacleSet;
use crate::robot::{Action, Motion, Robot};
use crate::scenario::{Kinematics, Scenario, ScenarioError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_4;
use std::sync::Arc;

/// The independent random streams of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Placing generated pedestrians.
    Scenario = 1,
    /// Anything random in the crowd's own motion.
    Crowd = 2,
    /// Observation noise.
    Noise = 3,
    /// The agent's exploration.
    Exploration = 4,
}

/// The generator for `stream` of episode `seed`.
pub fn stream_rng(seed: u64, stream: Stream) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream as u64);
    rng
}

/// Everything about the environment that is not drawn from the scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    pub reward: RewardConfig,
    /// n: how many nearest pedestrians the observation keeps (7).
    pub observed_humans: usize,
    /// Arc length along the A* path within which the local goal lies (m; SARL*'s 2.5).
    pub lookahead: f64,
    /// Largest heading change of one unicycle step (rad; π/4).
    pub max_rotation: f64,
    /// γ of the discounted return; the per-step discount is γ^Δt (0.99).
    pub gamma: f64,
    pub sfm: SfmParams,
    pub orca: OrcaParams,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            reward: RewardConfig::default(),
            observed_humans: 7,
            lookahead: 2.5,
            max_rotation: FRAC_PI_4,
            gamma: 0.99,
            sfm: SfmParams::default(),
            orca: OrcaParams::default(),
        }
    }
}

/// The per-step info record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    pub outcome: Outcome,
    /// Smallest edge-to-edge distance to a pedestrian during the step (∞ with none).
    pub d_min: f64,
    /// Smallest centre-to-centre distance during the step (∞ with none).
    pub d_min_center: f64,
    pub hit_obstacle: bool,
    pub d_g: f64,
    pub local_goal: Vec2,
}

/// What [`Env::step`] returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    pub reward: f64,
    /// Success or collision.
    pub terminated: bool,
    /// The time limit passed.
    pub truncated: bool,
    pub info: StepInfo,
}

/// What does not change within an episode: the map, the plan toward the goal and the reward.
/// Shared by reference with the agent's lookahead.
#[derive(Debug, Clone)]
pub struct World {
    pub obstacles: ObstacleSet,
    /// The robot's grid (inflated by its radius) and the distance field to its goal.
    pub field: Arc<DistanceField>,
    pub reward: RewardConfig,
    pub dt: f64,
    pub time_limit: f64,
    pub lookahead: f64,
    pub gamma: f64,
    pub kinematics: Kinematics,
    /// Largest heading change of one unicycle step (rad).
    pub max_rotation: f64,
}

impl World {
    /// The per-step discount γ^Δt.
    pub fn step_discount(&self) -> f64 {
        self.gamma.powf(self.dt)
    }
}

/// Errors building an environment.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("{0}: the map has no free cell for a robot of this radius")]
    NoFreeCell(String),
}

/// Range of the pedestrians' patience (s): how long each stands blocked before it gives way
/// ([`crate::crowd::Human::patience_s`]); drawn per pedestrian, so one of two gives way first.
pub const PATIENCE_S: [f64; 2] = [2.0, 5.0];

/// Room (m) a pedestrian's route keeps from obstacles beyond its own radius, where there is room.
pub const ROUTE_MARGIN: f64 = 0.2;

/// The most bytes of pedestrian planning grids an environment keeps (one byte a cell; 64 MiB,
/// sixteen grids of the largest map the default scenario limits allow). There is one grid per
/// distinct inflation, and a scenario may give each of its 200 pedestrians its own radius: kept
/// without a bound that was ~800 MB for one evaluator query. Past the budget the grid used
/// longest ago is dropped, and rebuilt if it is needed again: the same grid, so routes do not
/// change, only the time to build them. The grid in use is always kept, whatever its size.
pub const HUMAN_GRID_BUDGET_BYTES: usize = 64 << 20;

/// The simulated episode.
#[derive(Debug, Clone)]
pub struct Env {
    scenario: Scenario,
    cfg: EnvConfig,
    world: World,
    /// Pedestrians' planning grids by inflation (m), for their own routes (built when first
    /// needed), the one used last at the end; together at most `human_grid_budget` bytes.
    human_grids: Vec<(f64, OccupancyGrid)>,
    /// [`HUMAN_GRID_BUDGET_BYTES`] (a field so that tests can make eviction happen).
    human_grid_budget: usize,
    robot: Robot,
    crowd: Crowd,
    time: f64,
    steps: usize,
    outcome: Outcome,
    noise: ChaCha8Rng,
    noise_std: f64,
    observation: Observation,
    path_scratch: Vec<Vec2>,
}

impl Env {
    /// An environment for `scenario`; call [`Env::reset`] before stepping.
    pub fn new(scenario: Scenario, cfg: EnvConfig) -> Result<Self, EnvError> {
        let spec = &scenario.spec;
        let [lo, hi] = spec.map.bounds;
        let grid = OccupancyGrid::new(
            Vec2::new(lo[0], lo[1]),
            Vec2::new(hi[0], hi[1]),
            spec.map.resolution,
            &scenario.obstacles,
            spec.robot.radius,
        );
        let goal = Vec2::new(spec.robot.goal[0], spec.robot.goal[1]);
        let field = DistanceField::new(grid, goal).ok_or_else(|| EnvError::NoFreeCell(scenario.source.clone()))?;
        let world = World {
            obstacles: scenario.obstacles.clone(),
            field: Arc::new(field),
            reward: cfg.reward,
            dt: spec.time_step,
            time_limit: spec.time_limit,
            lookahead: cfg.lookahead,
            gamma: cfg.gamma,
            kinematics: spec.robot.kinematics,
            max_rotation: cfg.max_rotation,
        };
        let robot = Robot {
            pos: Vec2::new(spec.robot.start[0], spec.robot.start[1]),
            vel: Vec2::zeros(),
            heading: 0.0,
            radius: spec.robot.radius,
            v_pref: spec.robot.v_pref,
            kinematics: spec.robot.kinematics,
            max_rotation: cfg.max_rotation,
        };
        let crowd =
            Crowd::new(Vec::new(), spec.crowd.model, cfg.sfm, cfg.orca, &scenario.obstacles, spec.crowd.robot_visible);
        let noise_std = spec.crowd.observation_noise;
        let observation = Observation {
            pos: robot.pos,
            vel: Vec2::zeros(),
            heading: 0.0,
            radius: robot.radius,
            v_pref: robot.v_pref,
            goal: world.field.goal(),
            local_goal: world.field.goal(),
            d_g: 0.0,
            theta_gl: 0.0,
            time: 0.0,
            humans: Vec::new(),
        };
        Ok(Self {
            scenario,
            cfg,
            world,
            human_grids: Vec::new(),
            human_grid_budget: HUMAN_GRID_BUDGET_BYTES,
            robot,
            crowd,
            time: 0.0,
            steps: 0,
            outcome: Outcome::Running,
            noise: stream_rng(0, Stream::Noise),
            noise_std,
            observation,
            path_scratch: Vec::with_capacity(64),
        })
    }

    /// Starts episode `seed`: places the crowd, the robot at its start, and observes.
    pub fn reset(&mut self, seed: u64) -> Result<&Observation, EnvError> {
        let mut scenario_rng = stream_rng(seed, Stream::Scenario);
        let placements = self.scenario.place_humans(&mut scenario_rng)?;
        let mut humans = Vec::with_capacity(placements.len());
        for p in placements {
            let route = match p.behavior {
                Behavior::Static => Vec::new(),
                Behavior::Loop => p.waypoints.clone(),
                Behavior::Goal => self.route(p.start, p.goal, p.radius),
            };
            humans.push(Human {
                agent: Agent { pos: p.start, vel: Vec2::zeros(), radius: p.radius, v_pref: p.v_pref },
                behavior: p.behavior,
                route,
                next: 0,
                group: p.group,
                patience_s: scenario_rng.random_range(PATIENCE_S[0]..PATIENCE_S[1]),
                blocked_s: 0.0,
                giving_way_s: 0.0,
            });
        }
        let spec = &self.scenario.spec;
        self.crowd = Crowd::new(
            humans,
            spec.crowd.model,
            self.cfg.sfm,
            self.cfg.orca,
            &self.scenario.obstacles,
            spec.crowd.robot_visible,
        );
        let start = Vec2::new(spec.robot.start[0], spec.robot.start[1]);
        // A start inside an inflated cell snaps to the nearest free cell (docs/model.md).
        let grid = self.world.field.grid();
        let start = match grid.cell_of(start) {
            Some(c) if !grid.is_occupied(c) => start,
            _ => grid.nearest_free(start).map(|c| grid.center(c)).unwrap_or(start),
        };
        let goal = self.world.field.goal();
        let heading = spec.robot.heading.unwrap_or_else(|| (goal - start).y.atan2((goal - start).x));
        self.robot.pos = start;
        self.robot.vel = Vec2::zeros();
        self.robot.heading = wrap_angle(heading);
        self.time = 0.0;
        self.steps = 0;
        self.outcome = Outcome::Running;
        self.noise = stream_rng(seed, Stream::Noise);
        let local_goal = self.world.field.local_goal(start, self.world.lookahead, &mut self.path_scratch);
        self.observe(local_goal);
        Ok(&self.observation)
    }

    /// A pedestrian's route from `start` to `goal`: straight when that keeps [`ROUTE_MARGIN`]
    /// off every obstacle, else A* on a grid inflated by its radius plus that margin (by its
    /// radius alone where the margin closes every way), shortened to line-of-sight waypoints.
    /// The margin matters in doorways: a straight line that grazes a jamb is clear on paper,
    /// but the walls' social force pushes the walker off it into the wall, where it stays.
    fn route(&mut self, start: Vec2, goal: Vec2, radius: f64) -> Vec<Vec2> {
        let obstacles = &self.scenario.obstacles;
        if obstacles.is_empty() || obstacles.segment_clear(start, goal, radius + ROUTE_MARGIN) {
            return vec![goal];
        }
        [radius + ROUTE_MARGIN, radius]
            .into_iter()
            .find_map(|inflation| self.plan_route(start, goal, inflation))
            .unwrap_or_else(|| vec![goal])
    }

    /// A* from `start` to `goal` on the obstacle grid inflated by `inflation`, or `None` when
    /// no way is free.
    fn plan_route(&mut self, start: Vec2, goal: Vec2, inflation: f64) -> Option<Vec<Vec2>> {
        let grid = self.human_grid(inflation);
        let snap = |p: Vec2| match grid.cell_of(p) {
            Some(c) if !grid.is_occupied(c) => Some(c),
            _ => grid.nearest_free(p),
        };
        let path = astar(grid, snap(start)?, snap(goal)?)?;
        let mut points: Vec<Vec2> = std::iter::once(start)
            .chain(path.cells.iter().map(|&c| grid.center(c)))
            .chain(std::iter::once(goal))
            .collect();
        points.dedup();
        Some(smooth_path(grid, &points))
    }

    /// The obstacle grid inflated by `inflation`: from the cache (which it moves to the end,
    /// as used last), else built and cached, dropping the grids used longest ago while the
    /// cache is over its budget.
    fn human_grid(&mut self, inflation: f64) -> &OccupancyGrid {
        match self.human_grids.iter().position(|(r, _)| *r == inflation) {
            Some(i) => {
                let hit = self.human_grids.remove(i);
                self.human_grids.push(hit);
            }
            None => {
                let spec = &self.scenario.spec;
                let [lo, hi] = spec.map.bounds;
                let grid = OccupancyGrid::new(
                    Vec2::new(lo[0], lo[1]),
                    Vec2::new(hi[0], hi[1]),
                    spec.map.resolution,
                    &self.scenario.obstacles,
                    inflation,
                );
                self.human_grids.push((inflation, grid));
                while self.human_grids.len() > 1 && self.human_grid_bytes() > self.human_grid_budget {
                    self.human_grids.remove(0);
                }
            }
        }
        &self.human_grids.last().expect("just used").1
    }

    /// The pedestrian planning grids kept: how many, and their bytes (at most
    /// [`HUMAN_GRID_BUDGET_BYTES`], or one grid when that alone is larger).
    pub fn human_grids_kept(&self) -> (usize, usize) {
        (self.human_grids.len(), self.human_grid_bytes())
    }

    fn human_grid_bytes(&self) -> usize {
        self.human_grids.iter().map(|(_, g)| g.width() * g.height() * std::mem::size_of::<bool>()).sum()
    }

    /// Refreshes the observation for the current true state and local goal.
    fn observe(&mut self, local_goal: Vec2) {
        self.observation.set_robot(&self.robot, local_goal, &self.world, self.time);
        self.observation.set_humans(self.crowd.humans(), self.noise_std, &mut self.noise);
    }

    /// Applies `action` for one decision step. Stepping a finished episode changes nothing and
    /// returns reward 0 with the final flags.
    pub fn step(&mut self, action: Action) -> StepResult {
        let dt = self.world.dt;
        if self.outcome != Outcome::Running {
            return StepResult {
                reward: 0.0,
                terminated: matches!(self.outcome, Outcome::Success | Outcome::Collision),
                truncated: self.outcome == Outcome::Timeout,
                info: self.info(f64::INFINITY, f64::INFINITY, false),
            };
        }
        let start = self.robot.pos;
        let local_goal = self.observation.local_goal;
        let motion: Motion = self.robot.propagate(action, dt);
        let robot_agent = Agent { pos: start, vel: motion.vel, radius: self.robot.radius, v_pref: self.robot.v_pref };
        self.crowd.step(dt, &robot_agent, &self.world.obstacles);
        let (d_min, d_min_center) = self.closest_approach(start, motion.vel, dt);
        let hit_obstacle = self.world.obstacles.swept_disc_hits(start, motion.pos, self.robot.radius);
        self.robot.pos = motion.pos;
        self.robot.vel = motion.vel;
        self.robot.heading = motion.heading;
        self.time += dt;
        self.steps += 1;
        let events = StepEvents {
            d_min,
            hit_obstacle,
            d_g: self.world.field.distance(motion.pos),
            time: self.time,
            theta_gl: theta_to(motion.pos, motion.heading, local_goal),
            speed_ratio: motion.speed_ratio,
        };
        let (reward, outcome) = self.world.reward.evaluate(&events, self.robot.radius, dt, self.world.time_limit);
        self.outcome = outcome;
        let next_goal = self.world.field.local_goal(motion.pos, self.world.lookahead, &mut self.path_scratch);
        self.observe(next_goal);
        StepResult {
            reward,
            terminated: matches!(outcome, Outcome::Success | Outcome::Collision),
            truncated: outcome == Outcome::Timeout,
            info: self.info(d_min, d_min_center, hit_obstacle),
        }
    }

    fn info(&self, d_min: f64, d_min_center: f64, hit_obstacle: bool) -> StepInfo {
        StepInfo {
            outcome: self.outcome,
            d_min,
            d_min_center,
            hit_obstacle,
            d_g: self.observation.d_g,
            local_goal: self.observation.local_goal,
        }
    }

    /// Smallest edge and centre distances between the robot, moving from `start` at `vel`, and
    /// every pedestrian over the step just taken, exact on each crowd sub-step (both move in
    /// straight lines within a sub-step).
    fn closest_approach(&self, start: Vec2, vel: Vec2, dt: f64) -> (f64, f64) {
        let substeps = self.crowd.substeps();
        let h = dt / substeps as f64;
        let mut edge = f64::INFINITY;
        let mut center = f64::INFINITY;
        for k in 0..substeps {
            let before = self.crowd.trace_row(k);
            let after = self.crowd.trace_row(k + 1);
            let robot_at = start + vel * (k as f64 * h);
            for ((p0, p1), human) in before.iter().zip(after).zip(self.crowd.humans()) {
                let rel_vel = (p1 - p0) / h - vel;
                let d = closest_approach(p0 - robot_at, rel_vel, h);
                center = center.min(d);
                edge = edge.min(d - human.agent.radius - self.robot.radius);
            }
        }
        (edge, center)
    }

    /// The current observation.
    pub fn observation(&self) -> &Observation {
        &self.observation
    }

    /// The static world (map, plan, reward) shared with the agent's lookahead.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The scenario this environment runs.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The environment configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The robot's true state.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The pedestrians' true state.
    pub fn humans(&self) -> &[Human] {
        self.crowd.humans()
    }

    /// The crowd (its model and scratch), e.g. for the crowd-model robot policies.
    pub fn crowd(&self) -> &Crowd {
        &self.crowd
    }

    /// Seconds since the episode began.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Decision steps taken this episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// How the episode stands.
    pub fn outcome(&self) -> Outcome {
        self.outcome
    }

    /// The robot's kinematics.
    pub fn kinematics(&self) -> Kinematics {
        self.robot.kinematics
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{scenario_text, ScenarioLimits};

    fn scenario(text: &str) -> Scenario {
        Scenario::from_toml(text, "test.toml", ScenarioLimits::default()).unwrap()
    }

    /// The first step of a holonomic robot at 10 m/s (2.5 m a step) toward a goal 8 m ahead, with
    /// `tables` in its way, and the environment after it.
    fn fast_robot_step(tables: &str) -> (Env, StepResult) {
        let robot = "v_pref = 10.0\nkinematics = \"holonomic\"\n";
        let bounds = [[-2.0, -3.0], [10.0, 3.0]];
        let text = scenario_text("pass_through", 10.0, [[0.0, 0.0], [8.0, 0.0]], robot, tables, bounds);
        let mut env = Env::new(scenario(&text), EnvConfig::default()).unwrap();
        env.reset(0).unwrap();
        let step = env.step(Action::Xy { vx: 10.0, vy: 0.0 });
        (env, step)
    }

    #[test]
    fn a_fast_robot_passing_through_a_person_within_one_step_collides() {
        // 2.5 m in one step: from 1.2 m in front of the person to 1.3 m past them.
        let (env, step) = fast_robot_step("[[crowd.humans]]\nstart = [1.2, 0.0]\nbehavior = \"static\"\n");
        let end_gap = (env.robot().pos - env.humans()[0].agent.pos).norm() - 0.6;
        assert!(end_gap > 0.5, "the end positions alone show no contact ({end_gap})");
        assert_eq!(step.info.outcome, Outcome::Collision);
        assert!(step.terminated && step.reward == -400.0);
        assert!(step.info.d_min < -0.5);
    }

    #[test]
    fn a_fast_robot_passing_through_a_wall_within_one_step_collides() {
        let wall = "[[obstacles]]\nkind = \"segment\"\nfrom = [1.2, -1.0]\nto = [1.2, 1.0]\nthickness = 0.05\n";
        let (_, step) = fast_robot_step(wall);
        assert!(step.info.hit_obstacle);
        assert_eq!(step.info.outcome, Outcome::Collision);
    }

    #[test]
    fn a_fast_pedestrian_crossing_the_robot_within_one_step_collides() {
        let crowd =
            "[crowd]\nmodel = \"orca\"\n[[crowd.humans]]\nstart = [-1.3, 0.0]\ngoal = [6.0, 0.0]\nv_pref = 12.0\n";
        let text = scenario_text("crossing", 10.0, [[0.0, 0.0], [0.0, 5.0]], "", crowd, [[-3.0, -3.0], [8.0, 6.0]]);
        let mut env = Env::new(scenario(&text), EnvConfig::default()).unwrap();
        env.reset(0).unwrap();
        let step = env.step(Action::STOP);
        let end_gap = (env.robot().pos - env.humans()[0].agent.pos).norm() - 0.6;
        assert!(end_gap > 0.5, "the pedestrian ends past the robot ({end_gap})");
        assert_eq!(step.info.outcome, Outcome::Collision);
    }

    /// `n` pedestrians, each of its own radius, who must walk around a wall: one planning
    /// grid each, on a map of `bounds`.
    fn many_radii(n: usize, bounds: [[f64; 2]; 2]) -> Scenario {
        let mut tables =
            String::from("[[obstacles]]\nkind = \"segment\"\nfrom = [0.0, -3.0]\nto = [0.0, 3.0]\nthickness = 0.2\n");
        for i in 0..n {
            let y = -2.0 + 4.0 * i as f64 / n as f64;
            let r = 0.2 + 0.001 * i as f64;
            tables += &format!("[[crowd.humans]]\nstart = [-2.0, {y:?}]\ngoal = [2.0, {y:?}]\nradius = {r:?}\n");
        }
        scenario(&scenario_text("many_radii", 10.0, [[-5.0, -8.0], [5.0, -8.0]], "", &tables, bounds))
    }

    #[test]
    fn pedestrian_grids_stay_within_their_budget() {
        // 40 radii on a map of 4000 × 500 cells: 40 grids of 2 MB, 80 MB kept before the bound.
        let mut env = Env::new(many_radii(40, [[-200.0, -25.0], [200.0, 25.0]]), EnvConfig::default()).unwrap();
        env.reset(0).unwrap();
        assert!(env.humans().iter().all(|h| h.route.len() > 1), "every pedestrian was routed around the wall");
        let (grids, bytes) = env.human_grids_kept();
        let grid_bytes = 4000 * 500;
        assert!(bytes <= HUMAN_GRID_BUDGET_BYTES, "{grids} grids of {bytes} bytes kept");
        assert_eq!(grids, HUMAN_GRID_BUDGET_BYTES / grid_bytes);
        // A grid larger than the budget alone is still kept while in use.
        env.human_grid_budget = 1;
        env.reset(1).unwrap();
        assert_eq!(env.human_grids_kept(), (1, grid_bytes));
    }

    #[test]
    fn evicting_pedestrian_grids_changes_no_route() {
        let s = many_radii(12, [[-8.0, -10.0], [8.0, 10.0]]);
        let mut kept = Env::new(s.clone(), EnvConfig::default()).unwrap();
        let mut evicting = Env::new(s, EnvConfig::default()).unwrap();
        evicting.human_grid_budget = 0;
        for seed in 0..3 {
            kept.reset(seed).unwrap();
            evicting.reset(seed).unwrap();
            assert_eq!(kept.humans(), evicting.humans(), "seed {seed}");
            for _ in 0..10 {
                assert_eq!(kept.step(Action::STOP), evicting.step(Action::STOP));
            }
            assert_eq!(kept.humans(), evicting.humans(), "seed {seed}");
        }
        assert_eq!(kept.human_grids_kept().0, 12, "one grid per radius (with the margin, which leaves a way)");
        assert_eq!(evicting.human_grids_kept().0, 1);
    }

    #[test]
    fn reaching_the_goal_and_timing_out_end_the_episode() {
        let robot = "kinematics = \"holonomic\"\n";
        let text = scenario_text("empty", 2.0, [[0.0, 0.0], [1.0, 0.0]], robot, "", [[-2.0, -2.0], [3.0, 2.0]]);
        let mut env = Env::new(scenario(&text), EnvConfig::default()).unwrap();
        let obs = env.reset(0).unwrap();
        assert!((obs.d_g - 1.0).abs() < 1e-9);
        assert!(obs.humans.is_empty());
        let s = env.step(Action::Xy { vx: 1.0, vy: 0.0 });
        assert_eq!(s.info.outcome, Outcome::Running);
        assert!(s.reward > 0.0, "progress toward the local goal pays");
        let s = env.step(Action::Xy { vx: 1.0, vy: 0.0 });
        assert_eq!(s.info.outcome, Outcome::Success);
        assert!(s.terminated && !s.truncated && s.reward == 1500.0);
        // Stepping after the end changes nothing.
        let pos = env.robot().pos;
        assert_eq!(env.step(Action::Xy { vx: 1.0, vy: 0.0 }).reward, 0.0);
        assert_eq!(env.robot().pos, pos);
        env.reset(1).unwrap();
        let mut last = None;
        for _ in 0..8 {
            last = Some(env.step(Action::STOP));
        }
        let last = last.unwrap();
        assert_eq!(last.info.outcome, Outcome::Timeout);
        assert!(last.truncated && !last.terminated && last.reward == -1500.0);
    }
}
