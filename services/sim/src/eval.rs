//! Running episodes and summarising them: the per-episode record, the trajectory kept for
//! figures, and metrics.json (docs/metrics.md). A figure with no defined value is `None` (JSON `null`),
//! never NaN or a made-up 0.

use crate::env::{Env, EnvError, Outcome};
use crate::geometry::Vec2;
use crate::policy::Policy;
use serde::{Deserialize, Serialize};

/// Where everything was at one decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub time: f64,
    pub robot: Vec2,
    pub heading: f64,
    pub local_goal: Vec2,
    /// True pedestrian positions, in the crowd's order.
    pub humans: Vec<Vec2>,
    /// The same pedestrians as the policy observed them at this decision (with the scenario's
    /// observation noise), in the crowd's order: kept so that a figure can set what the policy
    /// saw beside the truth (the paper's Fig. 5).
    pub observed_humans: Vec<Vec2>,
    /// Edge-to-edge distance to each pedestrian.
    pub distances: Vec<f64>,
}

/// What one episode looked like, for figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub frames: Vec<Frame>,
    /// The A* path from the start to the goal at the first decision.
    pub planned_path: Vec<Vec2>,
    pub start: Vec2,
    pub goal: Vec2,
    pub robot_radius: f64,
    pub human_radii: Vec<f64>,
}

/// One episode's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub seed: u64,
    pub outcome: Outcome,
    /// Time to the goal (s); `None` unless the episode succeeded.
    pub nav_time_s: Option<f64>,
    pub path_length_m: f64,
    /// Smallest robot-edge to pedestrian-edge distance (m); `None` with no pedestrian.
    pub min_distance_m: Option<f64>,
    /// Smallest centre-to-centre distance (m); `None` with no pedestrian.
    pub min_center_distance_m: Option<f64>,
    pub steps: usize,
    /// Steps with d_min < d_c.
    pub discomfort_steps: usize,
    /// Σ_t γ^{tΔt} r_t.
    pub discounted_return: f64,
    /// Σ_t r_t.
    pub total_reward: f64,
    /// The A* path length from the start to the goal (m): the shortest way SPL compares with.
    #[serde(default)]
    pub shortest_path_m: f64,
    /// Success weighted by path length: shortest / max(path, shortest) if it succeeded, else 0.
    #[serde(default)]
    pub spl: f64,
    /// Steps in which nobody came within [`PERSONAL_SPACE_M`] (edge to edge).
    #[serde(default)]
    pub personal_space_steps: usize,
    /// Steps in which the robot moved slower than [`STOPPED_SPEED`] (standing or turning in place).
    #[serde(default)]
    pub stopped_steps: usize,
    /// The same in seconds.
    #[serde(default)]
    pub stopped_s: f64,
    /// Heading change beyond what the A* path needs, per metre travelled (rad/m); `None` for a
    /// path under 0.5 m.
    #[serde(default)]
    pub path_irregularity: Option<f64>,
    #[serde(skip)]
    pub trajectory: Option<Trajectory>,
}

/// Personal space (m, edge to edge): a step keeps it when nobody comes closer.
pub const PERSONAL_SPACE_M: f64 = 0.5;
/// Below this speed over a step (m/s) the robot counts as stopped (freezing).
pub const STOPPED_SPEED: f64 = 0.05;

/// The turning an A* path from `pos` (heading `heading`) needs: from the heading onto the first
/// leg of the line-of-sight-smoothed path, then at each of its corners (rad).
fn required_turning(env: &Env, pos: Vec2, heading: f64) -> f64 {
    let field = &env.world().field;
    let mut cells = Vec::new();
    field.path_from(pos, f64::INFINITY, &mut cells);
    let mut points = vec![pos];
    points.extend(crate::grid::smooth_path(field.grid(), &cells));
    let mut turning = 0.0;
    let mut last = heading;
    for w in points.windows(2) {
        let d = w[1] - w[0];
        if d.norm() < 1e-6 {
            continue;
        }
        let dir = d.y.atan2(d.x);
        turning += crate::geometry::wrap_angle(dir - last).abs();
        last = dir;
    }
    turning
}

/// Runs one episode of `policy` in `env` with `seed`; keeps the trajectory if `record`.
pub fn run_episode(env: &mut Env, policy: &mut dyn Policy, seed: u64, record: bool) -> Result<EpisodeRecord, EnvError> {
    env.reset(seed)?;
    policy.reset(seed, env.world());
    let discount = env.world().step_discount();
    let discomfort = env.world().reward.discomfort_distance;
    let mut trajectory = record.then(|| {
        let obs = env.observation();
        let mut planned_path = Vec::new();
        env.world().field.path_from(obs.pos, f64::INFINITY, &mut planned_path);
        Trajectory {
            frames: Vec::new(),
            planned_path,
            start: obs.pos,
            goal: obs.goal,
            robot_radius: obs.radius,
            human_radii: env.humans().iter().map(|h| h.agent.radius).collect(),
        }
    });
    let snapshot = |env: &Env, trajectory: &mut Option<Trajectory>| {
        if let Some(t) = trajectory.as_mut() {
            let r = env.robot();
            t.frames.push(Frame {
                time: env.time(),
                robot: r.pos,
                heading: r.heading,
                local_goal: env.observation().local_goal,
                humans: env.humans().iter().map(|h| h.agent.pos).collect(),
                observed_humans: env.observation().humans.iter().map(|h| h.pos).collect(),
                distances: env
                    .humans()
                    .iter()
                    .map(|h| (h.agent.pos - r.pos).norm() - h.agent.radius - r.radius)
                    .collect(),
            });
        }
    };
    snapshot(env, &mut trajectory);
    let has_humans = !env.humans().is_empty();
    let shortest = env.observation().d_g;
    let needed_turn = required_turning(env, env.robot().pos, env.robot().heading);
    let dt = env.world().dt;
    let (mut path, mut min_edge, mut min_center) = (0.0, f64::INFINITY, f64::INFINITY);
    let (mut ret, mut total, mut weight, mut discomfort_steps) = (0.0, 0.0, 1.0, 0);
    let (mut personal_space_steps, mut stopped_steps, mut turning) = (0, 0, 0.0);
    loop {
        let (before, heading) = (env.robot().pos, env.robot().heading);
        let action = policy.act(env.observation(), env.world());
        let step = env.step(action);
        let moved = (env.robot().pos - before).norm();
        path += moved;
        turning += crate::geometry::wrap_angle(env.robot().heading - heading).abs();
        min_edge = min_edge.min(step.info.d_min);
        min_center = min_center.min(step.info.d_min_center);
        if step.info.d_min < discomfort {
            discomfort_steps += 1;
        }
        if step.info.d_min >= PERSONAL_SPACE_M {
            personal_space_steps += 1;
        }
        if moved < STOPPED_SPEED * dt {
            stopped_steps += 1;
        }
        ret += weight * step.reward;
        total += step.reward;
        weight *= discount;
        snapshot(env, &mut trajectory);
        if step.terminated || step.truncated {
            break;
        }
    }
    let outcome = env.outcome();
    let spl = if outcome == Outcome::Success { shortest / path.max(shortest).max(1e-9) } else { 0.0 };
    Ok(EpisodeRecord {
        seed,
        outcome,
        nav_time_s: (outcome == Outcome::Success).then(|| env.time()),
        path_length_m: path,
        min_distance_m: has_humans.then_some(min_edge),
        min_center_distance_m: has_humans.then_some(min_center),
        steps: env.steps(),
        discomfort_steps,
        discounted_return: ret,
        total_reward: total,
        shortest_path_m: shortest,
        spl,
        personal_space_steps,
        stopped_steps,
        stopped_s: stopped_steps as f64 * dt,
        path_irregularity: (path >= 0.5).then(|| (turning - needed_turn).max(0.0) / path),
        trajectory,
    })
}

/// Mean and (population) standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

impl MeanStd {
    /// `None` for an empty sample.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let v: Vec<f64> = values.into_iter().collect();
        if v.is_empty() {
            return None;
        }
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        Some(Self { mean, std: var.sqrt() })
    }
}

/// metrics.json (docs/metrics.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub scenario: String,
    pub policy: String,
    pub episodes: usize,
    pub seed: u64,
    pub success_rate: f64,
    pub collision_rate: f64,
    pub timeout_rate: f64,
    /// Over successful episodes.
    pub nav_time_s: Option<MeanStd>,
    /// Over all episodes.
    pub path_length_m: Option<MeanStd>,
    /// Over episodes with pedestrians.
    pub min_distance_m: Option<MeanStd>,
    pub min_center_distance_m: Option<MeanStd>,
    /// Steps with d_min < d_c over all steps (CrowdNav's definition).
    pub discomfort_frequency: f64,
    /// Mean over episodes.
    pub discounted_return: Option<f64>,
    /// Success weighted by path length, mean over all episodes (Anderson et al. 2018).
    #[serde(default)]
    pub spl: f64,
    /// Steps in which nobody came within 0.5 m (edge to edge), over all steps.
    #[serde(default)]
    pub personal_space_compliance: f64,
    /// Steps the robot stood still or turned in place (< 0.05 m/s), over all steps.
    #[serde(default)]
    pub stopped_share: f64,
    /// Seconds stopped per episode.
    #[serde(default)]
    pub stopped_s: Option<MeanStd>,
    /// Unneeded turning per metre (rad/m), over episodes that moved at least 0.5 m.
    #[serde(default)]
    pub path_irregularity: Option<MeanStd>,
    /// Every episode's record (its trajectory is not serialised).
    pub per_episode: Vec<EpisodeRecord>,
}

impl Metrics {
    /// Summarises `records` of `policy` on `scenario`, first seed `seed`.
    pub fn summarize(scenario: &str, policy: &str, seed: u64, records: &[EpisodeRecord]) -> Self {
        let n = records.len();
        let rate = |o: Outcome| {
            if n == 0 {
                0.0
            } else {
                records.iter().filter(|r| r.outcome == o).count() as f64 / n as f64
            }
        };
        let steps: usize = records.iter().map(|r| r.steps).sum();
        let discomfort: usize = records.iter().map(|r| r.discomfort_steps).sum();
        let share = |count: usize| if steps == 0 { 0.0 } else { count as f64 / steps as f64 };
        let personal: usize = records.iter().map(|r| r.personal_space_steps).sum();
        let stopped: usize = records.iter().map(|r| r.stopped_steps).sum();
        Self {
            scenario: scenario.to_string(),
            policy: policy.to_string(),
            episodes: n,
            seed,
            success_rate: rate(Outcome::Success),
            collision_rate: rate(Outcome::Collision),
            timeout_rate: rate(Outcome::Timeout),
            nav_time_s: MeanStd::of(records.iter().filter_map(|r| r.nav_time_s)),
            path_length_m: MeanStd::of(records.iter().map(|r| r.path_length_m)),
            min_distance_m: MeanStd::of(records.iter().filter_map(|r| r.min_distance_m)),
            min_center_distance_m: MeanStd::of(records.iter().filter_map(|r| r.min_center_distance_m)),
            discomfort_frequency: if steps == 0 { 0.0 } else { discomfort as f64 / steps as f64 },
            discounted_return: MeanStd::of(records.iter().map(|r| r.discounted_return)).map(|m| m.mean),
            spl: if n == 0 { 0.0 } else { records.iter().map(|r| r.spl).sum::<f64>() / n as f64 },
            personal_space_compliance: share(personal),
            stopped_share: share(stopped),
            stopped_s: MeanStd::of(records.iter().map(|r| r.stopped_s)),
            path_irregularity: MeanStd::of(records.iter().filter_map(|r| r.path_irregularity)),
            per_episode: records.iter().map(|r| EpisodeRecord { trajectory: None, ..r.clone() }).collect(),
        }
    }
}

/// Runs `episodes` episodes with seeds `seed`, `seed + 1`, …; keeps the trajectories of the
/// first `record` episodes.
pub fn evaluate(
    env: &mut Env,
    policy: &mut dyn Policy,
    episodes: usize,
    seed: u64,
    record: usize,
) -> Result<Vec<EpisodeRecord>, EnvError> {
    (0..episodes).map(|i| run_episode(env, policy, seed.wrapping_add(i as u64), i < record)).collect()
}
