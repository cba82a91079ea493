//! Running episodes and summarising them: the per-episode record, the trajectory kept for
//! figures, and metrics.json (SPEC §5). A figure with no defined value is `None` (JSON `null`),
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
    #[serde(skip)]
    pub trajectory: Option<Trajectory>,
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
    let (mut path, mut min_edge, mut min_center) = (0.0, f64::INFINITY, f64::INFINITY);
    let (mut ret, mut total, mut weight, mut discomfort_steps) = (0.0, 0.0, 1.0, 0);
    loop {
        let before = env.robot().pos;
        let action = policy.act(env.observation(), env.world());
        let step = env.step(action);
        path += (env.robot().pos - before).norm();
        min_edge = min_edge.min(step.info.d_min);
        min_center = min_center.min(step.info.d_min_center);
        if step.info.d_min < discomfort {
            discomfort_steps += 1;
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

/// metrics.json (SPEC §5).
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
