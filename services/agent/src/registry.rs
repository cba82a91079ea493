//! Policies by name, as the command line and the evaluator know them: the simulator's
//! baselines and the learned policies loaded from checkpoints (default: the shipped model).

use crate::checkpoint::{self, CheckpointError};
use crate::dqn::Network;
use crate::policy::ValuePolicy;
use candle_core::Device;
use socialstar_sim::env::EnvConfig;
use socialstar_sim::policy::{baseline, Policy, BASELINES};
use std::path::{Path, PathBuf};

/// Learned policies and whether this version builds them.
pub const LEARNED: [(&str, bool); 3] = [("social-astar", true), ("sarl-star", false), ("iarl", false)];

/// Why a policy could not be had.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("unknown policy `{0}`; expected one of: social-astar, sarl-star, iarl, astar-follow, orca, sfm")]
    Unknown(String),
    #[error(
        "policy `{0}` is reserved but not built yet in this version; available: social-astar, astar-follow, orca, sfm"
    )]
    NotBuilt(String),
    #[error("policy `{name}` is not learned and takes no checkpoint (got {path})")]
    NoCheckpointWanted { name: String, path: String },
    #[error("no checkpoint given and no shipped model configs/models/{0}.safetensors found")]
    NoShippedModel(String),
    #[error("checkpoint {path}: {source}")]
    Checkpoint { path: String, source: CheckpointError },
    #[error("checkpoint {path} holds a `{found}` model, not `{name}`")]
    WrongPolicy { path: String, found: String, name: String },
    #[error("checkpoint {path}: {source}")]
    Weights { path: String, source: candle_core::Error },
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

/// A learned policy from a checkpoint file (weights + its JSON record).
pub fn load_learned(name: &str, path: &Path, env: &EnvConfig, reward_scale: f64) -> Result<ValuePolicy, PolicyError> {
    let shown = path.display().to_string();
    let (network, record) = checkpoint::load(path, &Device::Cpu)
        .map_err(|source| PolicyError::Checkpoint { path: shown.clone(), source })?;
    if record.policy != name {
        return Err(PolicyError::WrongPolicy { path: shown, found: record.policy, name: name.to_string() });
    }
    ValuePolicy::from_network(name, &network, record.actions, env.observed_humans, reward_scale)
        .map_err(|source| PolicyError::Weights { path: shown, source })
}

/// A learned policy from weights in memory (safetensors bytes) of the default architecture of
/// `record_like`.
pub fn from_bytes(
    name: &str,
    bytes: &[u8],
    network: &crate::model::NetworkConfig,
    actions: &crate::actions::ActionConfig,
    env: &EnvConfig,
    reward_scale: f64,
) -> Result<ValuePolicy, PolicyError> {
    let wrap = |source| PolicyError::Checkpoint { path: "received weights".into(), source };
    let mut net = Network::new(network, &Device::Cpu, 0).map_err(|e| wrap(CheckpointError::Candle(e)))?;
    checkpoint::load_bytes(&mut net, bytes).map_err(wrap)?;
    ValuePolicy::from_network(name, &net, actions.clone(), env.observed_humans, reward_scale)
        .map_err(|source| PolicyError::Weights { path: "received weights".into(), source })
}

/// The policy named `name`; a learned one from `checkpoint` or the shipped model.
pub fn by_name(
    name: &str,
    checkpoint: Option<&Path>,
    env: &EnvConfig,
    reward_scale: f64,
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
    Ok(Box::new(load_learned(name, &path, env, reward_scale)?))
}
