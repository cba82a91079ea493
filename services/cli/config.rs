//! The run configuration: `configs/default.toml` is built in; `--config FILE` replaces it.
//! Unknown keys are errors that name the file and the key.

use anyhow::{Context, Result};
use serde::Deserialize;
use socialstar_agent::train::AgentConfig;
use socialstar_sim::env::EnvConfig;
use std::path::Path;

/// The built-in configuration (configs/default.toml).
pub const DEFAULT_TOML: &str = include_str!("../../configs/default.toml");

/// A whole configuration file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The environment: observation, reward and crowd-model constants.
    pub env: EnvConfig,
    /// The learning core: network, actions, DDQN and the training run.
    pub agent: AgentConfig,
    /// The Zenoh services' own settings.
    pub cluster: ClusterConfig,
}

/// `[cluster.*]`: each service's settings.
#[derive(Debug, Clone, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClusterConfig {
    pub worker: socialstar_worker::WorkerSettings,
    pub replay: socialstar_replay::ReplaySettings,
    pub learner: socialstar_learner::LearnerSettings,
    pub evaluator: socialstar_evaluator::EvaluatorSettings,
}

impl Config {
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

    fn parse(text: &str, source: &str) -> Result<Self> {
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
        self.agent.validate().map_err(|m| anyhow::anyhow!("in [agent]: {m}"))?;
        self.cluster.replay.validate().map_err(|m| anyhow::anyhow!("in [cluster.replay]: {m}"))?;
        Ok(())
    }
}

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
    fn replay_settings_are_checked() {
        let err = Config::parse("[cluster.replay]\nprioritized = true\npriority_alpha = 2.0\n", "y.toml").unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("y.toml") && msg.contains("priority_alpha"), "{msg}");
        let ok = Config::parse("[cluster.replay]\nprioritized = true\nsnapshot = \"r.snap\"\n", "z.toml").unwrap();
        assert!(ok.cluster.replay.prioritized);
    }
}
