//! The single-process training loop (Algorithm 1), composed from the same parts the cluster
//! distributes: environments on the procedural mix, the ε-greedy lookahead policy, the replay
//! memory and the DDQN learner. Validation on held-out scenarios selects the checkpoint.

use crate::actions::ActionConfig;
use crate::checkpoint::{self, CheckpointError, CheckpointRecord};
use crate::dqn::{DqnConfig, Network};
use crate::fastnet::{FastNet, FastNetError, FastTrainer, TrainerConfig};
use crate::features::FeatureLayout;
use crate::model::NetworkConfig;
use crate::policy::{SearchConfig, ValuePolicy};
use crate::procedural::{self, ProceduralConfig};
use crate::replay::{transition, NStep, ReplayMemory, TransitionBatch};
use candle_core::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use socialstar_sim::env::{Env, EnvConfig, EnvError, JointState, Outcome};
use socialstar_sim::eval::{run_episode, EpisodeRecord};
use socialstar_sim::scenario::Scenario;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The exploration schedule ε = max(ε_min, ε_start − decay · t), t the global step count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpsilonSchedule {
    pub start: f64,
    /// Table 1: 0.1.
    pub min: f64,
    /// Per environment step (Table 1: 1.5e-5).
    pub decay: f64,
    /// Draw a random action only among those the one-step lookahead does not see collide (not in
    /// the paper). The value learned is the ε-greedy policy's; with uniform random actions near
    /// people a tenth of the steps risk a collision the greedy robot would never take, and V
    /// learns that fear: the robot then waits and backs away where it could pass.
    pub safe: bool,
}

impl Default for EpsilonSchedule {
    fn default() -> Self {
        Self { start: 1.0, min: 0.1, decay: 1.5e-5, safe: false }
    }
}

impl EpsilonSchedule {
    /// ε after `steps` environment steps.
    pub fn at(&self, steps: u64) -> f64 {
        (self.start - self.decay * steps as f64).max(self.min)
    }
}

/// The training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Episodes to run (Table 1: 6000).
    pub episodes: u64,
    /// Stop early after this much wall time (s; 0 = no limit).
    pub max_wall_time_s: f64,
    /// Stop once this many environment steps are done (0 = no limit): a budget to match
    /// between policies (SARL* gets Social A*'s).
    pub max_env_steps: u64,
    pub epsilon: EpsilonSchedule,
    /// Transitions stored before the first update.
    pub warmup: usize,
    /// Updates per environment step (Algorithm 1: 1).
    pub updates_per_step: f64,
    /// Updates between copies of the learner's weights into the acting policy.
    pub policy_sync: u64,
    /// Base seed: scenario draws, episode seeds and initial weights derive from it.
    pub seed: u64,
    /// Train on this scenario (a shipped name or a file) instead of the procedural mix.
    pub scenario: Option<String>,
    pub procedural: ProceduralConfig,
    /// Episodes between validations (0 = only at the end).
    pub validate_every: u64,
    /// Procedural validation scenarios (drawn from a seed apart from training's).
    pub validation_scenarios: usize,
    /// Validation episodes on each shipped scenario in `validation_named`.
    pub validation_episodes: usize,
    /// Shipped scenarios validated on, at seeds from 1 000 000 (apart from the test seeds).
    pub validation_named: Vec<String>,
    /// Choosing among the cluster's kept checkpoints (`socialstar train`): the best this many by
    /// validation are validated again on `confirm_rounds` fresh sets of the same size (other
    /// procedural scenarios, other seeds), and the best over all their episodes is chosen. The
    /// best of some thirty noisy scores is most often lucky, not best; more episodes for the
    /// few near the top correct that at a small cost (0 = choose on validation alone).
    pub confirm_top: usize,
    /// Fresh validation sets for each of the `confirm_top` (see there).
    pub confirm_rounds: u64,
    /// Episodes per row of train_log.csv.
    pub log_every: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            episodes: 6000,
            max_wall_time_s: 0.0,
            max_env_steps: 0,
            epsilon: EpsilonSchedule::default(),
            warmup: 1000,
            updates_per_step: 1.0,
            policy_sync: 1,
            seed: 0,
            scenario: None,
            procedural: ProceduralConfig::default(),
            validate_every: 500,
            validation_scenarios: 60,
            validation_episodes: 40,
            validation_named: vec!["circle_crossing".into(), "paper_s4".into()],
            confirm_top: 4,
            confirm_rounds: 2,
            log_every: 50,
        }
    }
}

/// Everything the learning core is configured by.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    pub network: NetworkConfig,
    pub actions: ActionConfig,
    pub dqn: DqnConfig,
    pub train: TrainConfig,
    pub search: SearchConfig,
}

impl AgentConfig {
    /// Checks every section; messages name the key.
    pub fn validate(&self) -> Result<(), String> {
        self.network.validate()?;
        self.actions.validate()?;
        self.dqn.validate()?;
        self.search.validate()?;
        self.train.procedural.validate()?;
        let t = &self.train;
        if !(t.updates_per_step.is_finite() && t.updates_per_step >= 0.0 && t.updates_per_step <= 64.0) {
            return Err(format!("`train.updates_per_step` must be in [0, 64], got {}", t.updates_per_step));
        }
        if !(t.epsilon.start >= t.epsilon.min
            && t.epsilon.min >= 0.0
            && t.epsilon.start <= 1.0
            && t.epsilon.decay >= 0.0)
        {
            return Err("`train.epsilon` needs 0 ≤ min ≤ start ≤ 1 and decay ≥ 0".into());
        }
        if t.validation_scenarios >= ROUND_SEEDS as usize || t.validation_episodes >= ROUND_SEEDS as usize {
            return Err(format!(
                "`train.validation_scenarios` and `train.validation_episodes` must be < {ROUND_SEEDS}"
            ));
        }
        if t.confirm_rounds > 8 {
            return Err(format!("`train.confirm_rounds` must be ≤ 8, got {}", t.confirm_rounds));
        }
        if t.log_every == 0 {
            return Err("`train.log_every` must be ≥ 1".into());
        }
        if !(t.max_wall_time_s.is_finite() && t.max_wall_time_s >= 0.0) {
            return Err("`train.max_wall_time_s` must be ≥ 0".into());
        }
        Ok(())
    }
}

/// Errors of a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    #[error(transparent)]
    FastNet(#[from] FastNetError),
    #[error("cannot write the training log {path}: {message}")]
    Log { path: PathBuf, message: String },
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("training diverged: the loss became non-finite at update {updates} (lower agent.dqn.learning_rate or reward_scale)")]
    Diverged { updates: u64 },
}

/// One row of train_log.csv (docs/cli.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LogRow {
    pub wall_s: f64,
    pub env_steps: u64,
    pub episodes: u64,
    pub updates: u64,
    pub epsilon: f64,
    pub loss: f64,
    pub success_rate: f64,
    pub collision_rate: f64,
    pub timeout_rate: f64,
    pub mean_return: f64,
    pub weights_version: u64,
}

/// Outcomes and returns over the last `window` episodes.
#[derive(Debug, Clone)]
pub struct EpisodeWindow {
    window: usize,
    recent: VecDeque<(Outcome, f64)>,
}

impl EpisodeWindow {
    pub fn new(window: usize) -> Self {
        Self { window: window.max(1), recent: VecDeque::new() }
    }

    pub fn push(&mut self, outcome: Outcome, ret: f64) {
        if self.recent.len() == self.window {
            self.recent.pop_front();
        }
        self.recent.push_back((outcome, ret));
    }

    /// Share of the window with `outcome`.
    pub fn rate(&self, outcome: Outcome) -> f64 {
        if self.recent.is_empty() {
            return 0.0;
        }
        self.recent.iter().filter(|(o, _)| *o == outcome).count() as f64 / self.recent.len() as f64
    }

    /// Mean return over the window.
    pub fn mean_return(&self) -> f64 {
        if self.recent.is_empty() {
            return 0.0;
        }
        self.recent.iter().map(|(_, r)| r).sum::<f64>() / self.recent.len() as f64
    }
}

/// Validation scores of one checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    pub success_rate: f64,
    pub collision_rate: f64,
    pub mean_nav_time_s: f64,
    pub episodes: usize,
}

impl Validation {
    /// Higher is better: success first, then fewer collisions, then speed.
    pub fn score(&self) -> f64 {
        self.success_rate - 0.5 * self.collision_rate - 0.001 * self.mean_nav_time_s
    }

    /// The rates over the episodes of both (navigation time weighted by episodes).
    pub fn pooled(&self, other: &Validation) -> Validation {
        let (a, b) = (self.episodes as f64, other.episodes as f64);
        let n = (a + b).max(1.0);
        let mix = |x: f64, y: f64| (x * a + y * b) / n;
        Validation {
            success_rate: mix(self.success_rate, other.success_rate),
            collision_rate: mix(self.collision_rate, other.collision_rate),
            mean_nav_time_s: mix(self.mean_nav_time_s, other.mean_nav_time_s),
            episodes: self.episodes + other.episodes,
        }
    }
}

/// Seeds set apart for each validation round: round k uses episode seeds from
/// 1 000 000 + k·ROUND_SEEDS (named scenarios) and 2 000 000 + k·ROUND_SEEDS (procedural).
const ROUND_SEEDS: u64 = 100_000;

/// The held-out validation set: procedural scenarios from their own seed plus shipped ones at
/// seeds far from the test seeds.
pub struct ValidationSet {
    cases: Vec<(Env, Vec<u64>)>,
}

impl ValidationSet {
    /// The validation set (round 0).
    pub fn new(cfg: &AgentConfig, env_cfg: &EnvConfig) -> Result<Self, TrainError> {
        Self::round(cfg, env_cfg, 0)
    }

    /// Round `k` of the validation set: the same size and kinds of case, but its own procedural
    /// scenarios and seeds, disjoint from every other round's and from the test seeds.
    pub fn round(cfg: &AgentConfig, env_cfg: &EnvConfig, k: u64) -> Result<Self, TrainError> {
        let mut cases = Vec::new();
        let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0000_0000_0001 ^ cfg.train.seed ^ (k << 40));
        let offset = k * ROUND_SEEDS;
        for i in 0..cfg.train.validation_scenarios {
            let s = procedural::sample_for_validation(&cfg.train.procedural, &mut rng);
            cases.push((Env::new(s, *env_cfg)?, vec![2_000_000 + offset + i as u64]));
        }
        for name in &cfg.train.validation_named {
            let s = Scenario::load(name).map_err(EnvError::from)?;
            let seeds = (0..cfg.train.validation_episodes as u64).map(|j| 1_000_000 + offset + j).collect();
            cases.push((Env::new(s, *env_cfg)?, seeds));
        }
        Ok(Self { cases })
    }

    /// Runs the greedy policy on every case.
    pub fn run(&mut self, policy: &mut ValuePolicy) -> Result<Validation, TrainError> {
        let eps = policy.epsilon;
        policy.epsilon = 0.0;
        let mut records: Vec<EpisodeRecord> = Vec::new();
        for (env, seeds) in &mut self.cases {
            for &seed in seeds.iter() {
                records.push(run_episode(env, policy, seed, false)?);
            }
        }
        policy.epsilon = eps;
        let n = records.len().max(1) as f64;
        let times: Vec<f64> = records.iter().filter_map(|r| r.nav_time_s).collect();
        Ok(Validation {
            success_rate: records.iter().filter(|r| r.outcome == Outcome::Success).count() as f64 / n,
            collision_rate: records.iter().filter(|r| r.outcome == Outcome::Collision).count() as f64 / n,
            mean_nav_time_s: if times.is_empty() { 0.0 } else { times.iter().sum::<f64>() / times.len() as f64 },
            episodes: records.len(),
        })
    }
}

/// What a finished run reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    pub episodes: u64,
    pub env_steps: u64,
    pub updates: u64,
    pub wall_time_s: f64,
    pub best_validation: Option<Validation>,
    pub best_checkpoint: Option<PathBuf>,
    pub final_checkpoint: PathBuf,
}

/// Progress callback: called after every episode with the latest log row.
pub type Progress<'a> = &'a mut dyn FnMut(&LogRow);

/// Fills the joint state of the environment's current observation in `layout`.
fn observe(env: &Env, layout: FeatureLayout, n: usize, out: &mut JointState) {
    layout.observe(env.observation(), env.world().kinematics, n, out);
}

/// Runs training into `out_dir` (checkpoints, train_log.csv). `policy_name` names the model.
pub fn train(
    cfg: &AgentConfig,
    env_cfg: &EnvConfig,
    policy_name: &str,
    out_dir: &Path,
    git_commit: Option<String>,
    progress: Progress,
) -> Result<TrainSummary, TrainError> {
    cfg.validate().map_err(TrainError::Config)?;
    let started = Instant::now();
    let device = Device::Cpu;
    let t = &cfg.train;
    let n = env_cfg.observed_humans;
    // Weight initialisation follows the run's seed. The candle network holds the weights for
    // checkpoints; updates run on the FastNet trainer (tested equal to the candle learner).
    let save_net = Network::new(&cfg.network, &device, t.seed)?;
    let mut learner = FastTrainer::new(FastNet::from_network(&save_net)?, TrainerConfig::from(&cfg.dqn));
    let mut policy =
        ValuePolicy::new(policy_name, learner.online().clone(), cfg.actions.clone(), n, cfg.dqn.reward_scale);
    let layout = cfg.network.layout;
    let mut replay = ReplayMemory::with_layout(cfg.dqn.replay_capacity, n, layout);
    let mut n_step = NStep::new(cfg.dqn.n_step, env_cfg.gamma);
    let mut batch = TransitionBatch::with_layout(n, layout);
    let mut sample_rng = ChaCha8Rng::seed_from_u64(t.seed ^ 0x5a3b_1e00);
    let mut scenario_rng = ChaCha8Rng::seed_from_u64(t.seed ^ 0x0c3a_7105);
    let fixed = t.scenario.as_deref().map(Scenario::load).transpose().map_err(EnvError::from)?;
    let mut fixed_env = fixed.map(|s| Env::new(s, *env_cfg)).transpose()?;
    let mut validation = ValidationSet::new(cfg, env_cfg)?;
    std::fs::create_dir_all(out_dir)
        .map_err(|e| TrainError::Log { path: out_dir.to_path_buf(), message: e.to_string() })?;
    let log_path = out_dir.join("train_log.csv");
    let mut log = csv::Writer::from_path(&log_path)
        .map_err(|e| TrainError::Log { path: log_path.clone(), message: e.to_string() })?;
    let mut window = EpisodeWindow::new(100);
    let (mut js, mut js_next) = (JointState::default(), JointState::default());
    let (mut env_steps, mut update_credit, mut loss_avg) = (0u64, 0.0f64, 0.0f64);
    let mut best: Option<(Validation, PathBuf)> = None;
    let record =
        |learner: &FastTrainer, episodes: u64, env_steps: u64, evaluation: serde_json::Value| CheckpointRecord {
            policy: policy_name.to_string(),
            network: cfg.network.clone(),
            actions: cfg.actions.clone(),
            git_commit: git_commit.clone(),
            config: serde_json::json!({ "agent": cfg, "env": env_cfg }),
            seed: t.seed,
            env_steps,
            episodes,
            updates: learner.updates(),
            wall_time_s: started.elapsed().as_secs_f64(),
            evaluation,
            weights_crc32: None,
        };
    let mut episodes = 0u64;
    // The budget is checked after each episode, so the last one is validated before the stop.
    while episodes < t.episodes {
        let mut procedural_env;
        let env: &mut Env = match fixed_env.as_mut() {
            Some(e) => e,
            None => {
                procedural_env = Env::new(procedural::sample(&t.procedural, &mut scenario_rng), *env_cfg)?;
                &mut procedural_env
            }
        };
        let seed = t.seed.wrapping_mul(1_000_003).wrapping_add(episodes);
        env.reset(seed)?;
        socialstar_sim::policy::Policy::reset(&mut policy, seed, env.world());
        let discount = env.world().step_discount();
        let (mut ret, mut weight) = (0.0, 1.0);
        loop {
            policy.epsilon = t.epsilon.at(env_steps);
            policy.safe_exploration = t.epsilon.safe;
            observe(env, layout, n, &mut js);
            let (index, action) = policy.select(env.observation(), env.world());
            let step = env.step(action);
            observe(env, layout, n, &mut js_next);
            ret += weight * step.reward;
            weight *= discount;
            let stored = transition(&js, index, &step, &js_next, env.world().dt);
            n_step.push(0, stored, |_, t| replay.push(&t, env_cfg.gamma, cfg.dqn.timeout_terminal));
            env_steps += 1;
            if replay.len() >= t.warmup.max(1) {
                update_credit += t.updates_per_step;
                while update_credit >= 1.0 {
                    update_credit -= 1.0;
                    replay.sample(cfg.dqn.batch_size, &mut sample_rng, &mut batch);
                    // This loop makes its own transitions: a non-finite one means divergence.
                    let loss = match learner.update(&batch) {
                        Ok(loss) => loss as f64,
                        Err(FastNetError::NonFinite { .. }) => {
                            return Err(TrainError::Diverged { updates: learner.updates() })
                        }
                        Err(e) => return Err(e.into()),
                    };
                    loss_avg = if learner.updates() == 1 { loss } else { 0.99 * loss_avg + 0.01 * loss };
                    if learner.updates() % t.policy_sync.max(1) == 0 {
                        policy.set_weights(learner.online());
                    }
                }
            }
            if step.terminated || step.truncated {
                break;
            }
        }
        episodes += 1;
        window.push(env.outcome(), ret);
        let row = LogRow {
            wall_s: started.elapsed().as_secs_f64(),
            env_steps,
            episodes,
            updates: learner.updates(),
            epsilon: t.epsilon.at(env_steps),
            loss: loss_avg,
            success_rate: window.rate(Outcome::Success),
            collision_rate: window.rate(Outcome::Collision),
            timeout_rate: window.rate(Outcome::Timeout),
            mean_return: window.mean_return(),
            weights_version: learner.updates() / t.policy_sync.max(1),
        };
        progress(&row);
        if episodes % t.log_every == 0 || episodes == t.episodes {
            log.serialize(row).map_err(|e| TrainError::Log { path: log_path.clone(), message: e.to_string() })?;
            log.flush().map_err(|e| TrainError::Log { path: log_path.clone(), message: e.to_string() })?;
        }
        let out_of_budget = (t.max_wall_time_s > 0.0 && started.elapsed().as_secs_f64() > t.max_wall_time_s)
            || (t.max_env_steps > 0 && env_steps >= t.max_env_steps);
        let validate_now =
            (t.validate_every > 0 && episodes % t.validate_every == 0) || episodes == t.episodes || out_of_budget;
        if validate_now && learner.updates() > 0 {
            policy.set_weights(learner.averaged());
            let v = validation.run(&mut policy)?;
            policy.set_weights(learner.online());
            if best.as_ref().is_none_or(|(b, _)| v.score() > b.score()) {
                let path = out_dir.join("best.safetensors");
                learner.averaged().write_into(&save_net)?;
                let rec = record(&learner, episodes, env_steps, serde_json::json!({ "validation": v }));
                checkpoint::save(&path, &save_net, &rec)?;
                best = Some((v, path));
            }
        }
        if out_of_budget {
            break;
        }
    }
    log.flush().map_err(|e| TrainError::Log { path: log_path.clone(), message: e.to_string() })?;
    let final_path = out_dir.join("final.safetensors");
    learner.averaged().write_into(&save_net)?;
    checkpoint::save(&final_path, &save_net, &record(&learner, episodes, env_steps, serde_json::Value::Null))?;
    Ok(TrainSummary {
        episodes,
        env_steps,
        updates: learner.updates(),
        wall_time_s: started.elapsed().as_secs_f64(),
        best_validation: best.as_ref().map(|(v, _)| *v),
        best_checkpoint: best.map(|(_, p)| p),
        final_checkpoint: final_path,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every (scenario, seed) a set runs.
    fn episodes(set: &ValidationSet) -> Vec<(String, u64)> {
        set.cases
            .iter()
            .flat_map(|(env, seeds)| seeds.iter().map(move |s| (format!("{:?}", env.scenario()), *s)))
            .collect()
    }

    #[test]
    fn validation_rounds_are_disjoint_and_round_zero_is_the_validation_set() {
        let cfg = AgentConfig {
            train: TrainConfig { validation_scenarios: 5, validation_episodes: 3, ..TrainConfig::default() },
            ..AgentConfig::default()
        };
        let env = EnvConfig::default();
        let zero = episodes(&ValidationSet::new(&cfg, &env).unwrap());
        assert_eq!(zero, episodes(&ValidationSet::round(&cfg, &env, 0).unwrap()));
        let one = episodes(&ValidationSet::round(&cfg, &env, 1).unwrap());
        let two = episodes(&ValidationSet::round(&cfg, &env, 2).unwrap());
        assert_eq!((zero.len(), one.len(), two.len()), (11, 11, 11));
        for (a, b) in [(&zero, &one), (&zero, &two), (&one, &two)] {
            assert!(a.iter().all(|e| !b.contains(e)), "rounds share an episode");
            assert!(a.iter().chain(b).all(|(_, s)| *s >= 1_000_000), "a validation seed among the test seeds");
        }
        // Other procedural worlds, not only other seeds.
        assert_ne!(zero[0].0, one[0].0);
    }

    #[test]
    fn pooled_validation_weights_by_episodes() {
        let a = Validation { success_rate: 1.0, collision_rate: 0.0, mean_nav_time_s: 10.0, episodes: 1 };
        let b = Validation { success_rate: 0.5, collision_rate: 0.5, mean_nav_time_s: 13.0, episodes: 3 };
        let p = a.pooled(&b);
        assert_eq!((p.success_rate, p.collision_rate, p.mean_nav_time_s, p.episodes), (0.625, 0.375, 12.25, 4));
    }
}
