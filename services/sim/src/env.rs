//! The environment, Gymnasium-style: `reset(seed)` gives the first observation, `step(action)`
//! the next one with the reward of Eq. 9, the episode flags and an info record.
//!
//! Outcomes and rewards use the true state; only the pedestrians the robot observes carry noise.
//! Each episode seed feeds separate streams (scenario, crowd, noise, exploration), so two policies
//! on the same seed meet the same crowd while the robot stays invisible to it.

use crate::crowd::{orca::OrcaParams, sfm::SfmParams, Agent, Behavior, Crowd, Human};
use crate::geometry::{closest_approach, wrap_angle, Vec2};
use crate::grid::{astar, smooth_path, DistanceField, OccupancyGrid};
use crate::obstacles::ObstacleSet;
use crate::robot::{Action, Motion, Robot};
use crate::scenario::{Kinematics, Scenario, ScenarioError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_3, FRAC_PI_4};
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

/// Which reward function [`RewardConfig::evaluate`] computes. Both share the first three
/// branches (collision, goal, timeout, in that order) so that an episode's outcome never depends
/// on the variant; they differ in what a running step pays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardVariant {
    /// Eq. 9: discomfort `discomfort_scale · (d_min − d_c)`, else the progress term.
    #[default]
    Paper,
    /// CrowdNav's (`crowd_sim.py`), which SARL* trains with: discomfort
    /// `discomfort_scale · (d_min − d_c) · Δt` (a rate per second), else 0 — no progress or
    /// path-length term. [`RewardConfig::crowdnav`] gives its constants.
    Crowdnav,
}

/// The constants of the reward (Eq. 9). Defaults are the paper's where it gives them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// The reward function (default: the paper's Eq. 9).
    pub variant: RewardVariant,
    /// Reward for a collision with a pedestrian or an obstacle (paper: −400).
    pub collision: f64,
    /// Reward for reaching the goal (paper: +1500).
    pub goal: f64,
    /// Reward when the time limit passes (paper: −1500).
    pub timeout: f64,
    /// d_c: closer than this to a pedestrian (edge to edge, m) is discomfort (0.5).
    pub discomfort_distance: f64,
    /// The discomfort penalty is `discomfort_scale · (d_min − d_c)` (paper: 200).
    pub discomfort_scale: f64,
    /// g_off in robot radii: the goal counts as reached when d_g < this · r (paper: 2).
    pub goal_offset_radii: f64,
    /// Field of view of the progress term (rad; paper: π/3, or π/6).
    pub fov: f64,
    /// α of the progress term (not in the paper).
    pub alpha: f64,
    /// T of the progress term (s): a constant, not each scenario's limit, so the scale does
    /// not change between scenarios.
    pub progress_time: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            variant: RewardVariant::Paper,
            collision: -400.0,
            goal: 1500.0,
            timeout: -1500.0,
            discomfort_distance: 0.5,
            discomfort_scale: 200.0,
            goal_offset_radii: 2.0,
            fov: FRAC_PI_3,
            alpha: 1.0,
            progress_time: 25.0,
        }
    }
}

/// How an episode stands after a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Running,
    Success,
    Collision,
    Timeout,
}

/// What the reward of one step depends on; the environment and the agent's lookahead fill it
/// in the same way, so they agree on every branch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepEvents {
    /// Smallest edge-to-edge distance to a pedestrian during the step (∞ with none).
    pub d_min: f64,
    /// Whether the robot touched a static obstacle during the step.
    pub hit_obstacle: bool,
    /// d_g after the step.
    pub d_g: f64,
    /// Time after the step (s).
    pub time: f64,
    /// θ_{g^l} at the pose after the step.
    pub theta_gl: f64,
    /// The action's linear speed over v_pref.
    pub speed_ratio: f64,
}

impl RewardConfig {
    /// CrowdNav's reward (`env.config`): +1 goal, −0.25 collision, 0 timeout, and
    /// 0.5 · (d_min − 0.2) · Δt closer than 0.2 m. The goal radius stays ours (2r), so success
    /// means the same thing for every policy evaluated.
    pub fn crowdnav() -> Self {
        Self {
            variant: RewardVariant::Crowdnav,
            collision: -0.25,
            goal: 1.0,
            timeout: 0.0,
            discomfort_distance: 0.2,
            discomfort_scale: 0.5,
            alpha: 0.0,
            ..Self::default()
        }
    }

    /// The reward of one step, first matching branch: collision, goal, timeout, discomfort,
    /// then the variant's running reward (Eq. 9's progress term, or CrowdNav's 0).
    pub fn evaluate(&self, e: &StepEvents, radius: f64, dt: f64, time_limit: f64) -> (f64, Outcome) {
        if e.d_min < 0.0 || e.hit_obstacle {
            (self.collision, Outcome::Collision)
        } else if e.d_g < self.goal_offset_radii * radius {
            (self.goal, Outcome::Success)
        } else if e.time >= time_limit - 1e-9 {
            (self.timeout, Outcome::Timeout)
        } else if e.d_min < self.discomfort_distance {
            let penalty = self.discomfort_scale * (e.d_min - self.discomfort_distance);
            match self.variant {
                RewardVariant::Paper => (penalty, Outcome::Running),
                RewardVariant::Crowdnav => (penalty * dt, Outcome::Running),
            }
        } else if self.variant == RewardVariant::Crowdnav {
            (0.0, Outcome::Running)
        } else {
            let progress = self.alpha * (self.fov - e.theta_gl.abs()) * self.progress_time * dt * e.speed_ratio;
            (progress, Outcome::Running)
        }
    }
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

/// The simulated episode.
#[derive(Debug, Clone)]
pub struct Env {
    scenario: Scenario,
    cfg: EnvConfig,
    world: World,
    /// Pedestrians' planning grids by inflation (m), for their own routes (built when first needed).
    human_grids: Vec<(f64, OccupancyGrid)>,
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
        // A start inside an inflated cell snaps to the nearest free cell (SPEC §2).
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

    /// A* from `start` to `goal` on the obstacle grid inflated by `inflation` (built once per
    /// inflation and kept), or `None` when no way is free.
    fn plan_route(&mut self, start: Vec2, goal: Vec2, inflation: f64) -> Option<Vec<Vec2>> {
        let spec = &self.scenario.spec;
        let grid = match self.human_grids.iter().position(|(r, _)| *r == inflation) {
            Some(i) => &self.human_grids[i].1,
            None => {
                let [lo, hi] = spec.map.bounds;
                let grid = OccupancyGrid::new(
                    Vec2::new(lo[0], lo[1]),
                    Vec2::new(hi[0], hi[1]),
                    spec.map.resolution,
                    &self.scenario.obstacles,
                    inflation,
                );
                self.human_grids.push((inflation, grid));
                &self.human_grids.last().expect("just pushed").1
            }
        };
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

    /// Refreshes the observation for the current true state and local goal.
    fn observe(&mut self, local_goal: Vec2) {
        let o = &mut self.observation;
        o.set_robot(&self.robot, local_goal, &self.world, self.time);
        o.humans.clear();
        let noise = (self.noise_std > 0.0).then(|| Normal::new(0.0, self.noise_std).ok()).flatten();
        for h in self.crowd.humans() {
            let mut obs = HumanObs { pos: h.agent.pos, vel: h.agent.vel, radius: h.agent.radius };
            if let Some(n) = &noise {
                let mut s = || n.sample(&mut self.noise);
                obs.pos += Vec2::new(s(), s());
                obs.vel += Vec2::new(s(), s());
            }
            o.humans.push(obs);
        }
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
    use crate::scenario::ScenarioLimits;

    fn events() -> StepEvents {
        StepEvents { d_min: 2.0, hit_obstacle: false, d_g: 5.0, time: 1.0, theta_gl: 0.0, speed_ratio: 1.0 }
    }

    #[test]
    fn every_reward_branch_in_order() {
        let cfg = RewardConfig::default();
        let (r, dt, limit) = (0.3, 0.25, 25.0);
        let eval = |e: StepEvents| cfg.evaluate(&e, r, dt, limit);
        // 1. Collision beats everything, pedestrian or obstacle.
        assert_eq!(eval(StepEvents { d_min: -0.01, d_g: 0.1, time: 30.0, ..events() }), (-400.0, Outcome::Collision));
        assert_eq!(eval(StepEvents { hit_obstacle: true, ..events() }), (-400.0, Outcome::Collision));
        // 2. Goal: d_g < 2r, even at the time limit.
        assert_eq!(eval(StepEvents { d_g: 0.59, time: 25.0, ..events() }), (1500.0, Outcome::Success));
        assert_eq!(eval(StepEvents { d_g: 0.61, ..events() }).1, Outcome::Running);
        // 3. Timeout.
        assert_eq!(eval(StepEvents { time: 25.0, d_min: 0.1, ..events() }), (-1500.0, Outcome::Timeout));
        // 4. Discomfort: 200 (d_min − 0.5).
        let (rw, o) = eval(StepEvents { d_min: 0.2, ..events() });
        assert!((rw - 200.0 * (0.2 - 0.5)).abs() < 1e-12 && o == Outcome::Running);
        // 5. Progress: α (FOV − |θ|) T Δt v*.
        let (rw, _) = eval(StepEvents { theta_gl: -0.5, speed_ratio: 0.5, ..events() });
        let expected = 1.0 * (std::f64::consts::FRAC_PI_3 - 0.5) * 25.0 * 0.25 * 0.5;
        assert!((rw - expected).abs() < 1e-12);
        // Facing away from the local goal costs.
        assert!(eval(StepEvents { theta_gl: 2.0, ..events() }).0 < 0.0);
    }

    #[test]
    fn crowdnav_reward_branches() {
        let cfg = RewardConfig::crowdnav();
        let (r, dt, limit) = (0.3, 0.25, 25.0);
        let eval = |e: StepEvents| cfg.evaluate(&e, r, dt, limit);
        assert_eq!(eval(StepEvents { d_min: -0.01, ..events() }), (-0.25, Outcome::Collision));
        assert_eq!(eval(StepEvents { hit_obstacle: true, ..events() }), (-0.25, Outcome::Collision));
        assert_eq!(eval(StepEvents { d_g: 0.59, ..events() }), (1.0, Outcome::Success));
        assert_eq!(eval(StepEvents { time: 25.0, d_min: 0.1, ..events() }), (0.0, Outcome::Timeout));
        // Closer than 0.2 m: (d_min − 0.2) · 0.5 · Δt.
        let (rw, o) = eval(StepEvents { d_min: 0.05, ..events() });
        assert!((rw - (0.05 - 0.2) * 0.5 * 0.25).abs() < 1e-12 && o == Outcome::Running, "{rw}");
        // Otherwise 0, whatever the heading and speed: no progress term.
        assert_eq!(eval(StepEvents { d_min: 0.3, theta_gl: 2.0, ..events() }), (0.0, Outcome::Running));
        assert_eq!(eval(StepEvents { speed_ratio: 1.0, ..events() }), (0.0, Outcome::Running));
        // A config file that names only the variant keeps the paper's constants.
        let named: RewardConfig = serde_json::from_str(r#"{"variant": "crowdnav"}"#).unwrap();
        assert_eq!(named.variant, RewardVariant::Crowdnav);
        assert_eq!(named.goal, 1500.0);
    }

    fn scenario(text: &str) -> Scenario {
        Scenario::from_toml(text, "test.toml", ScenarioLimits::default()).unwrap()
    }

    const FAST_ROBOT: &str = r#"
name = "pass_through"
time_limit = 10.0
[robot]
start = [0.0, 0.0]
goal = [8.0, 0.0]
v_pref = 10.0
kinematics = "holonomic"
[[crowd.humans]]
start = [1.2, 0.0]
behavior = "static"
[map]
bounds = [[-2.0, -3.0], [10.0, 3.0]]
"#;

    #[test]
    fn a_fast_robot_passing_through_a_person_within_one_step_collides() {
        let mut env = Env::new(scenario(FAST_ROBOT), EnvConfig::default()).unwrap();
        env.reset(0).unwrap();
        // 2.5 m in one step: from 1.2 m in front of the person to 1.3 m past them.
        let step = env.step(Action::Xy { vx: 10.0, vy: 0.0 });
        let end_gap = (env.robot().pos - env.humans()[0].agent.pos).norm() - 0.6;
        assert!(end_gap > 0.5, "the end positions alone show no contact ({end_gap})");
        assert_eq!(step.info.outcome, Outcome::Collision);
        assert!(step.terminated && step.reward == -400.0);
        assert!(step.info.d_min < -0.5);
    }

    #[test]
    fn a_fast_robot_passing_through_a_wall_within_one_step_collides() {
        let text = FAST_ROBOT.replace(
            "[[crowd.humans]]\nstart = [1.2, 0.0]\nbehavior = \"static\"\n",
            "[[obstacles]]\nkind = \"segment\"\nfrom = [1.2, -1.0]\nto = [1.2, 1.0]\nthickness = 0.05\n",
        );
        let mut env = Env::new(scenario(&text), EnvConfig::default()).unwrap();
        env.reset(0).unwrap();
        let step = env.step(Action::Xy { vx: 10.0, vy: 0.0 });
        assert!(step.info.hit_obstacle);
        assert_eq!(step.info.outcome, Outcome::Collision);
    }

    #[test]
    fn a_fast_pedestrian_crossing_the_robot_within_one_step_collides() {
        let text = r#"
name = "crossing"
time_limit = 10.0
[robot]
start = [0.0, 0.0]
goal = [0.0, 5.0]
[crowd]
model = "orca"
[[crowd.humans]]
start = [-1.3, 0.0]
goal = [6.0, 0.0]
v_pref = 12.0
[map]
bounds = [[-3.0, -3.0], [8.0, 6.0]]
"#;
        let mut env = Env::new(scenario(text), EnvConfig::default()).unwrap();
        env.reset(0).unwrap();
        let step = env.step(Action::STOP);
        let end_gap = (env.robot().pos - env.humans()[0].agent.pos).norm() - 0.6;
        assert!(end_gap > 0.5, "the pedestrian ends past the robot ({end_gap})");
        assert_eq!(step.info.outcome, Outcome::Collision);
    }

    #[test]
    fn reaching_the_goal_and_timing_out_end_the_episode() {
        let text = r#"
name = "empty"
time_limit = 2.0
[robot]
start = [0.0, 0.0]
goal = [1.0, 0.0]
kinematics = "holonomic"
[map]
bounds = [[-2.0, -2.0], [3.0, 2.0]]
"#;
        let mut env = Env::new(scenario(text), EnvConfig::default()).unwrap();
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
