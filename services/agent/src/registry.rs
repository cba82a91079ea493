//! Policies by name, as the command line and the evaluator know them: the simulator's
//! baselines and the learned policies loaded from checkpoints (default: the shipped model).
//!
//! A learned model's record says its feature layout. A SARL* model scores its lookahead with
//! the reward, γ and reward scale it was trained with (from its record, or from the cluster's
//! configuration for weights in flight), not with what the evaluation environment pays, and
//! carries the costmap check.

use crate::checkpoint::{self, CheckpointError};
use crate::dqn::Network;
use crate::fastnet::FastNetError;
use crate::features::FeatureLayout;
use crate::policy::ValuePolicy;
use candle_core::Device;
use socialstar_sim::env::{EnvConfig, RewardConfig, RewardVariant};
use socialstar_sim::policy::{baseline, Policy, BASELINES};
use std::path::{Path, PathBuf};

/// Learned policies and whether this version builds them.
pub const LEARNED: [(&str, bool); 3] = [("social-astar", true), ("sarl-star", true), ("iarl", true)];

/// Why a policy could not be had.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("unknown policy `{0}`; expected one of: social-astar, sarl-star, iarl, astar-follow, orca, sfm")]
    Unknown(String),
    #[error(
        "policy `{0}` is reserved but not built yet in this version; available: social-astar, sarl-star, astar-follow, orca, sfm"
    )]
    NotBuilt(String),
    #[error("policy `{name}` is not learned and takes no checkpoint (got {path})")]
    NoCheckpointWanted { name: String, path: String },
    #[error(
        "no checkpoint given and no shipped model configs/models/{0}.safetensors found \
         (pass --checkpoint FILE, or train one: see README.md)"
    )]
    NoShippedModel(String),
    // `error`, not `source`: the message holds it, and an error chain would print it twice.
    #[error("checkpoint {path}: {error}")]
    Checkpoint { path: String, error: CheckpointError },
    #[error("checkpoint {path} holds a `{found}` model, not `{name}`")]
    WrongPolicy { path: String, found: String, name: String },
    #[error("checkpoint {path}: {error}")]
    Weights { path: String, error: FastNetError },
    #[error(
        "checkpoint {path}: a `{name}` model needs the `{expected:?}` feature layout, its record says `{found:?}`"
    )]
    WrongLayout { path: String, name: String, expected: FeatureLayout, found: FeatureLayout },
    #[error("checkpoint {path}: the record's {key} is missing or invalid ({message}); a SARL* model scores with the reward it was trained on")]
    TrainingReward { path: String, key: &'static str, message: String },
    #[error("checkpoint {path}: the record's {key} is missing or invalid ({message})")]
    TrainingEnv { path: String, key: &'static str, message: String },
}

/// The layout a learned policy's model must have.
pub fn layout_of(name: &str) -> Option<FeatureLayout> {
    [FeatureLayout::SocialAStar, FeatureLayout::SarlStar].into_iter().find(|l| l.policy_name() == name)
}

/// The reward, γ and reward scale a SARL* model was trained with, from its record's `config`
/// (`{"agent": …, "env": …}`, as every trainer writes it).
fn training_reward(record: &checkpoint::CheckpointRecord, path: &str) -> Result<(RewardConfig, f64, f64), PolicyError> {
    let bad = |key: &'static str, message: String| PolicyError::TrainingReward { path: path.to_string(), key, message };
    let env = record.config.get("env").ok_or_else(|| bad("config.env", "absent".into()))?;
    let reward: RewardConfig = serde_json::from_value(env.get("reward").cloned().unwrap_or_default())
        .map_err(|e| bad("config.env.reward", e.to_string()))?;
    if reward.variant != RewardVariant::Crowdnav {
        return Err(bad("config.env.reward.variant", format!("{:?}, expected crowdnav", reward.variant)));
    }
    let gamma = env.get("gamma").and_then(|g| g.as_f64()).filter(|g| *g > 0.0 && *g <= 1.0);
    let gamma = gamma.ok_or_else(|| bad("config.env.gamma", "expected a number in (0, 1]".into()))?;
    let scale = record.config.pointer("/agent/dqn/reward_scale").and_then(|s| s.as_f64()).filter(|s| *s > 0.0);
    let scale = scale.ok_or_else(|| bad("config.agent.dqn.reward_scale", "expected a number > 0".into()))?;
    Ok((reward, gamma, scale))
}

/// Where the model shipped for `policy` lives: configs/models/<policy>.safetensors, looked up
/// from the working directory, then above the executable, then in the source tree.
pub fn shipped_model(policy: &str) -> Option<PathBuf> {
    let rel = PathBuf::from("configs/models").join(format!("{policy}.safetensors"));
    let mut candidates = vec![rel.clone()];
    if let Ok(exe) = std::env::current_exe() {
        candidates.extend(exe.ancestors().skip(1).take(4).map(|up| up.join(&rel)));
    }
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(&rel));
    candidates.into_iter().find(|p| p.is_file())
}

/// Whether `name` is a learned policy this version builds.
pub fn is_learned(name: &str) -> bool {
    LEARNED.iter().any(|(n, built)| *n == name && *built)
}

/// Checks a policy name without building anything.
pub fn check_name(name: &str) -> Result<(), PolicyError> {
    if BASELINES.contains(&name) || is_learned(name) {
        return Ok(());
    }
    match LEARNED.iter().find(|(n, _)| *n == name) {
        Some(_) => Err(PolicyError::NotBuilt(name.to_string())),
        None => Err(PolicyError::Unknown(name.to_string())),
    }
}

/// How a learned policy decides, beyond its weights: the reward scale its lookahead scores with
/// and the width of Social A*'s decision-time search (see [`crate::policy::SearchConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyOptions {
    pub reward_scale: f64,
    pub search_width: usize,
}

impl PolicyOptions {
    /// The options a run's agent configuration gives.
    pub fn of(agent: &crate::train::AgentConfig) -> Self {
        Self { reward_scale: agent.dqn.reward_scale, search_width: agent.search.width }
    }
}

/// A learned policy from a checkpoint file (weights + its JSON record). The reward scale of
/// `opts` is the caller's for Social A*; a SARL* model uses its record's reward, γ and scale, and
/// no search.
pub fn load_learned(name: &str, path: &Path, env: &EnvConfig, opts: PolicyOptions) -> Result<ValuePolicy, PolicyError> {
    let shown = path.display().to_string();
    let (network, record) =
        checkpoint::load(path, &Device::Cpu).map_err(|error| PolicyError::Checkpoint { path: shown.clone(), error })?;
    if record.policy != name {
        return Err(PolicyError::WrongPolicy { path: shown, found: record.policy, name: name.to_string() });
    }
    if let Some(expected) = layout_of(name).filter(|l| *l != record.network.layout) {
        return Err(PolicyError::WrongLayout {
            path: shown,
            name: name.to_string(),
            expected,
            found: record.network.layout,
        });
    }
    let trained = match record.network.layout {
        FeatureLayout::SarlStar => Some(training_reward(&record, &shown)?),
        FeatureLayout::SocialAStar => None,
    };
    let scale = trained.map_or(opts.reward_scale, |(_, _, s)| s);
    let mut policy = ValuePolicy::from_network(name, &network, record.actions, env.observed_humans, scale)
        .map_err(|error| PolicyError::Weights { path: shown, error })?;
    match trained {
        Some((reward, gamma, _)) => policy.set_lookahead_reward(reward, gamma),
        None => policy.set_search_width(opts.search_width),
    }
    Ok(policy)
}

/// A learned policy from a checkpoint together with the environment constants it was trained
/// under (its record's `config.env` and reward scale), for tools that replay a model as trained.
pub fn load_as_trained(path: &Path) -> Result<(ValuePolicy, EnvConfig), PolicyError> {
    let shown = path.display().to_string();
    let record =
        checkpoint::load_record(path).map_err(|error| PolicyError::Checkpoint { path: shown.clone(), error })?;
    let bad = |key: &'static str, message: String| PolicyError::TrainingEnv { path: shown.clone(), key, message };
    let env: EnvConfig = serde_json::from_value(record.config.get("env").cloned().unwrap_or_default())
        .map_err(|e| bad("config.env", e.to_string()))?;
    let scale = record.config.pointer("/agent/dqn/reward_scale").and_then(|s| s.as_f64()).filter(|s| *s > 0.0);
    let scale = scale.ok_or_else(|| bad("config.agent.dqn.reward_scale", "expected a number > 0".into()))?;
    // Records from before the search existed have none: they were used with Eq. 5 alone.
    let width = record.config.pointer("/agent/search/width").and_then(|w| w.as_u64()).unwrap_or(0) as usize;
    let opts = PolicyOptions { reward_scale: scale, search_width: width };
    Ok((load_learned(&record.policy, path, &env, opts)?, env))
}

/// A learned policy from weights in memory (safetensors bytes) of the architecture `network`,
/// trained under `env` and deciding by `opts` (a cluster's own configuration).
pub fn from_bytes(
    name: &str,
    bytes: &[u8],
    network: &crate::model::NetworkConfig,
    actions: &crate::actions::ActionConfig,
    env: &EnvConfig,
    opts: PolicyOptions,
) -> Result<ValuePolicy, PolicyError> {
    if let Some(expected) = layout_of(name).filter(|l| *l != network.layout) {
        return Err(PolicyError::WrongLayout {
            path: "received weights".into(),
            name: name.to_string(),
            expected,
            found: network.layout,
        });
    }
    let wrap = |error| PolicyError::Checkpoint { path: "received weights".into(), error };
    let mut net = Network::new(network, &Device::Cpu, 0).map_err(|e| wrap(CheckpointError::Candle(e)))?;
    checkpoint::load_bytes(&mut net, bytes).map_err(wrap)?;
    let mut policy = ValuePolicy::from_network(name, &net, actions.clone(), env.observed_humans, opts.reward_scale)
        .map_err(|error| PolicyError::Weights { path: "received weights".into(), error })?;
    if network.layout == FeatureLayout::SarlStar {
        policy.set_lookahead_reward(env.reward, env.gamma);
    } else {
        policy.set_search_width(opts.search_width);
    }
    Ok(policy)
}

/// The policy named `name`; a learned one from `checkpoint` or the shipped model.
pub fn by_name(
    name: &str,
    checkpoint: Option<&Path>,
    env: &EnvConfig,
    opts: PolicyOptions,
) -> Result<Box<dyn Policy + Send>, PolicyError> {
    if let Some(p) = baseline(name, env.orca, env.sfm) {
        if let Some(c) = checkpoint {
            return Err(PolicyError::NoCheckpointWanted { name: name.to_string(), path: c.display().to_string() });
        }
        return Ok(p);
    }
    check_name(name)?;
    let path = match checkpoint {
        Some(p) => p.to_path_buf(),
        None => shipped_model(name).ok_or_else(|| PolicyError::NoShippedModel(name.to_string()))?,
    };
    if name == "iarl" {
        return Ok(Box::new(load_iarl(&path)?));
    }
    Ok(Box::new(load_learned(name, &path, env, opts)?))
}

/// IARL from weights in memory (safetensors bytes) of the network `network` (a cluster's own
/// `[iarl.network]`).
pub fn iarl_from_bytes(
    bytes: &[u8],
    network: &crate::iarl::IarlNetConfig,
) -> Result<crate::iarl::policy::IarlPolicy, PolicyError> {
    let wrap = |error| PolicyError::Checkpoint { path: "received weights".into(), error };
    let net = crate::iarl::net::IarlNet::new(network, &Device::Cpu).map_err(|e| wrap(CheckpointError::Candle(e)))?;
    checkpoint::load_vars_bytes(net.vars(), bytes).map_err(wrap)?;
    crate::iarl::policy::IarlPolicy::new(net).map_err(|e| wrap(CheckpointError::Candle(e)))
}

/// IARL from a checkpoint (its own record and network; [`crate::iarl`]).
pub fn load_iarl(path: &Path) -> Result<crate::iarl::policy::IarlPolicy, PolicyError> {
    let shown = path.display().to_string();
    let (net, _) = crate::iarl::checkpoint::load(path, &Device::Cpu)
        .map_err(|error| PolicyError::Checkpoint { path: shown.clone(), error })?;
    crate::iarl::policy::IarlPolicy::new(net)
        .map_err(|e| PolicyError::Checkpoint { path: shown, error: CheckpointError::Candle(e) })
}
