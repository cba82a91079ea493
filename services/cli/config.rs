//! The run configuration: `configs/default.toml` is built in; `--config FILE` replaces it.
//! Unknown keys are errors that name the file and the key. Each service's own config is built
//! here, by one method per service that `socialstar <service>` and `socialstar train` both
//! use, so a setting means the same in a deployment as in training.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use socialstar_agent::train::AgentConfig;
use socialstar_sim::env::EnvConfig;
use std::path::Path;

/// The built-in configuration (configs/default.toml).
pub const DEFAULT_TOML: &str = include_str!("../../configs/default.toml");

/// A whole configuration file. (Serialize: a configuration writes out as TOML that parses
/// back to it, which the fuzz tests check.)
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The environment: observation, reward and crowd-model constants.
    pub env: EnvConfig,
    /// The learning core: network, actions, DDQN and the training run.
    pub agent: AgentConfig,
    /// The Zenoh services' own settings.
    pub cluster: ClusterConfig,
    /// IARL's network, PPO and training run (used when `cluster.learner.algorithm = "ppo"`).
    pub iarl: socialstar_agent::iarl::train::IarlConfig,
}

/// `[cluster.*]`: each service's settings.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClusterConfig {
    pub worker: socialstar_worker::WorkerSettings,
    pub replay: socialstar_replay::ReplaySettings,
    pub learner: socialstar_learner::LearnerSettings,
    pub evaluator: socialstar_evaluator::EvaluatorSettings,
}

/// The commit this binary was built from (`-dirty` for uncommitted tracked changes), recorded
/// at build time by services/cli/build.rs; `None` for a build outside git without
/// `SOCIALSTAR_GIT_COMMIT`.
pub fn git_commit() -> Option<String> {
    option_env!("SOCIALSTAR_BUILD_COMMIT").map(str::to_owned)
}

impl Config {
    /// The router's config for run `run`.
    pub fn router(&self, run: &str) -> crate::router::RouterConfig {
        crate::router::RouterConfig { run: run.to_owned() }
    }

    /// The replay's config: its capacity is the agent's `dqn.replay_capacity` (the one key for
    /// it), and it serves nothing before the learner's `train.warmup` transitions.
    pub fn replay(&self, run: &str, id: String) -> socialstar_replay::ReplayConfig {
        let mut settings = self.cluster.replay.clone();
        settings.capacity = self.agent.dqn.replay_capacity;
        settings.min_size = settings.min_size.max(self.agent.train.warmup);
        socialstar_replay::ReplayConfig { run: run.to_owned(), id, settings }
    }

    /// The learner's config, recording this build's commit in its checkpoints.
    pub fn learner(&self, run: &str, id: String) -> socialstar_learner::LearnerConfig {
        socialstar_learner::LearnerConfig {
            run: run.to_owned(),
            id,
            env: self.env,
            agent: self.agent.clone(),
            settings: self.cluster.learner.clone(),
            iarl: self.iarl.clone(),
            git_commit: git_commit(),
        }
    }

    /// Worker `id`'s config.
    pub fn worker(&self, run: &str, id: String) -> socialstar_worker::WorkerConfig {
        socialstar_worker::WorkerConfig {
            run: run.to_owned(),
            id,
            seed: self.agent.train.seed,
            env: self.env,
            agent: self.agent.clone(),
            settings: self.cluster.worker.clone(),
            algorithm: self.cluster.learner.algorithm,
            iarl: self.iarl.clone(),
        }
    }

    /// The evaluator's config.
    pub fn evaluator(&self, run: &str, id: String) -> socialstar_evaluator::EvaluatorConfig {
        let mut settings = self.cluster.evaluator.clone();
        // A PPO learner broadcasts IARL's weights.
        if self.cluster.learner.algorithm == socialstar_agent::iarl::Algorithm::Ppo {
            settings.trained_policy.get_or_insert_with(|| "iarl".into());
        }
        socialstar_evaluator::EvaluatorConfig {
            run: run.to_owned(),
            id,
            env: self.env,
            agent: self.agent.clone(),
            iarl_network: self.iarl.network.clone(),
            settings,
            checkpoint_dir: self.cluster.learner.checkpoint_dir.clone(),
        }
    }

    /// Reads `path`, or the built-in default when `None`.
    pub fn load(path: Option<&Path>) -> Result<Self> {
        match path {
            None => Self::parse(DEFAULT_TOML, "built-in configs/default.toml"),
            Some(p) => {
                let text =
                    std::fs::read_to_string(p).with_context(|| format!("cannot read config file {}", p.display()))?;
                Self::parse(&text, &p.display().to_string())
            }
        }
    }

    /// Parses and validates `text`; `source` names it in messages.
    pub(crate) fn parse(text: &str, source: &str) -> Result<Self> {
        let cfg: Self = toml::from_str(text).map_err(|e| anyhow::anyhow!("{source}: {}", e.to_string().trim_end()))?;
        cfg.validate().with_context(|| format!("{source}: invalid configuration"))?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<()> {
        let e = &self.env;
        anyhow::ensure!(
            e.observed_humans >= 1 && e.observed_humans <= 64,
            "`env.observed_humans` must be in 1..=64, got {}",
            e.observed_humans
        );
        anyhow::ensure!(
            e.lookahead.is_finite() && e.lookahead > 0.0,
            "`env.lookahead` must be > 0 m, got {}",
            e.lookahead
        );
        anyhow::ensure!(
            e.max_rotation.is_finite() && e.max_rotation > 0.0,
            "`env.max_rotation` must be > 0 rad, got {}",
            e.max_rotation
        );
        anyhow::ensure!(e.gamma > 0.0 && e.gamma <= 1.0, "`env.gamma` must be in (0, 1], got {}", e.gamma);
        let r = &e.reward;
        for (key, v) in [
            ("collision", r.collision),
            ("goal", r.goal),
            ("timeout", r.timeout),
            ("discomfort_distance", r.discomfort_distance),
            ("discomfort_scale", r.discomfort_scale),
            ("goal_offset_radii", r.goal_offset_radii),
            ("fov", r.fov),
            ("alpha", r.alpha),
            ("progress_time", r.progress_time),
        ] {
            anyhow::ensure!(v.is_finite(), "`env.reward.{key}` must be a finite number, got {v}");
        }
        anyhow::ensure!(r.goal_offset_radii > 0.0, "`env.reward.goal_offset_radii` must be > 0");
        e.sfm.validate().map_err(|m| anyhow::anyhow!("in [env.sfm]: {m}"))?;
        e.orca.validate().map_err(|m| anyhow::anyhow!("in [env.orca]: {m}"))?;
        self.agent.validate().map_err(|m| anyhow::anyhow!("in [agent]: {m}"))?;
        self.iarl.validate().map_err(|m| anyhow::anyhow!("in [iarl]: {m}"))?;
        self.cluster.validate()
    }
}

impl ClusterConfig {
    /// Every `[cluster.*]` table's own checks; the message names the table and the key.
    pub fn validate(&self) -> Result<()> {
        let table = |name: &str, checked: std::result::Result<(), String>| {
            checked.map_err(|m| anyhow::anyhow!("in [cluster.{name}]: {m}"))
        };
        table("worker", self.worker.validate())?;
        table("replay", self.replay.validate())?;
        table("learner", self.learner.validate())?;
        table("evaluator", self.evaluator.validate())
    }
}

// An explicit path: fuzz/ compiles this file in by `#[path]`, where a plain `mod fuzz;` would
// be looked for beside it (rustfmt does, even where the cfg leaves it out).
#[cfg(test)]
#[path = "config/fuzz.rs"]
mod fuzz;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_config_parses() {
        Config::load(None).unwrap();
    }

    #[test]
    fn unknown_key_names_file_and_key() {
        let err = Config::parse("[env]\nlookahed = 2.0\n", "x.toml").unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("x.toml") && msg.contains("lookahed"), "{msg}");
    }

    #[test]
    fn every_checked_table_names_its_bad_key() {
        for (text, table, key) in [
            ("[cluster.worker]\nenvs = 0\n", "cluster.worker", "envs"),
            ("[cluster.worker]\npublish_batch = 0\n", "cluster.worker", "publish_batch"),
            ("[cluster.learner]\nprefetch = 0\n", "cluster.learner", "prefetch"),
            ("[cluster.learner]\npublish_every = 0\n", "cluster.learner", "publish_every"),
            ("[cluster.learner]\nqueries_in_flight = 0\n", "cluster.learner", "queries_in_flight"),
            ("[cluster.evaluator]\nperiodic_every_s = inf\n", "cluster.evaluator", "periodic_every_s"),
            ("[cluster.evaluator]\nperiodic_every_s = 1e-9\n", "cluster.evaluator", "periodic_every_s"),
            ("[cluster.evaluator]\nkeep_versions = 0\n", "cluster.evaluator", "keep_versions"),
            ("[cluster.replay]\nfsync_every_s = inf\n", "cluster.replay", "fsync_every_s"),
            ("[cluster.replay]\nmax_batch = 0\n", "cluster.replay", "max_batch"),
            // Found by fuzzing: [env.sfm] and [env.orca] took NaN and negative values unchecked
            // (the model fell back to its defaults without a word).
            ("[env.sfm]\nobstacle_factor = nan\n", "env.sfm", "obstacle_factor"),
            ("[env.sfm]\nrelaxation_time = 0.0\n", "env.sfm", "relaxation_time"),
            ("[env.orca]\ntime_horizon = -1.0\n", "env.orca", "time_horizon"),
            ("[env.orca]\nmax_neighbors = 1000\n", "env.orca", "max_neighbors"),
        ] {
            let err = Config::parse(text, "c.toml").unwrap_err();
            let msg = format!("{err:#}");
            assert!(msg.contains("c.toml") && msg.contains(table) && msg.contains(key), "{text}: {msg}");
        }
    }

    #[test]
    fn the_replay_capacity_has_one_key_and_every_service_config_is_built_alike() {
        // `[cluster.replay] capacity` is not a key: `agent.dqn.replay_capacity` is.
        let err = Config::parse("[cluster.replay]\ncapacity = 10\n", "c.toml").unwrap_err();
        assert!(format!("{err:#}").contains("capacity"), "{err:#}");
        let cfg =
            Config::parse("[agent.dqn]\nreplay_capacity = 1234\n[agent.train]\nwarmup = 2000\n", "c.toml").unwrap();
        let replay = cfg.replay("r1", "replay".into());
        assert_eq!((replay.run.as_str(), replay.settings.capacity, replay.settings.min_size), ("r1", 1234, 2000));
        assert_eq!(cfg.learner("r1", "l1".into()).git_commit, git_commit());
        assert_eq!(cfg.worker("r1", "w7".into()).id, "w7");
        assert_eq!(cfg.evaluator("r1", "e1".into()).settings, cfg.cluster.evaluator);
    }

    #[test]
    fn zenoh_takes_in_the_largest_frame_proto_accepts_and_not_much_more() {
        let frame = socialstar_proto::MAX_PAYLOAD + socialstar_proto::HEADER_LEN;
        let limit = socialstar_runtime::MAX_MESSAGE_BYTES;
        assert!((frame..=frame + 4096).contains(&limit), "limit {limit} for frames of up to {frame} bytes");
    }

    #[test]
    fn replay_settings_are_checked() {
        let err = Config::parse("[cluster.replay]\nprioritized = true\npriority_alpha = 2.0\n", "y.toml").unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("y.toml") && msg.contains("priority_alpha"), "{msg}");
        let ok = Config::parse("[cluster.replay]\nprioritized = true\nlog_dir = \"replay-log\"\n", "z.toml").unwrap();
        assert!(ok.cluster.replay.prioritized);
    }
}
