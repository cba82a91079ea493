//! Policies by name: the baselines from the simulator and the learned ones from checkpoints.

use crate::config::Config;
use anyhow::{bail, Context, Result};
use candle_core::Device;
use socialstar_agent::checkpoint;
use socialstar_agent::policy::ValuePolicy;
use socialstar_sim::policy::{baseline, Policy, BASELINES};
use std::path::{Path, PathBuf};

/// Learned policies and whether they are built in this version.
const LEARNED: [(&str, bool); 3] = [("social-astar", true), ("sarl-star", false), ("iarl", false)];

/// Where the model shipped for `policy` lives: configs/models/<policy>.safetensors, looked up
/// from the working directory, then beside the executable's checkout, then the source tree.
pub fn shipped_model(policy: &str) -> Option<PathBuf> {
    let rel = PathBuf::from("configs/models").join(format!("{policy}.safetensors"));
    let mut candidates = vec![rel.clone()];
    if let Ok(exe) = std::env::current_exe() {
        for up in exe.ancestors().skip(1).take(4) {
            candidates.push(up.join(&rel));
        }
    }
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(&rel));
    candidates.into_iter().find(|p| p.is_file())
}

/// The policy named on the command line, with its checkpoint for a learned one.
pub fn by_name(name: &str, checkpoint: Option<&Path>, cfg: &Config) -> Result<Box<dyn Policy + Send>> {
    if let Some(p) = baseline(name, cfg.env.orca, cfg.env.sfm) {
        if let Some(c) = checkpoint {
            bail!("--checkpoint {}: policy `{name}` is not learned and takes no checkpoint", c.display());
        }
        return Ok(p);
    }
    let all: Vec<&str> = LEARNED.iter().map(|(n, _)| *n).chain(BASELINES).collect();
    match LEARNED.iter().find(|(n, _)| *n == name) {
        None => bail!("unknown policy `{name}`; expected one of: {}", all.join(", ")),
        Some((_, false)) => bail!(
            "policy `{name}` is reserved but not built yet in this version; available: social-astar, {}",
            BASELINES.join(", ")
        ),
        Some(_) => {}
    }
    let path = match checkpoint {
        Some(p) => p.to_path_buf(),
        None => shipped_model(name).with_context(|| {
            format!("no --checkpoint given and no shipped model configs/models/{name}.safetensors found")
        })?,
    };
    Ok(Box::new(load_learned(name, &path, cfg)?))
}

/// Loads a learned policy from a checkpoint (weights + its JSON record).
pub fn load_learned(name: &str, path: &Path, cfg: &Config) -> Result<ValuePolicy> {
    let (network, record) =
        checkpoint::load(path, &Device::Cpu).with_context(|| format!("loading checkpoint {}", path.display()))?;
    if record.policy != name {
        bail!("checkpoint {} is a `{}` model, not `{name}`", path.display(), record.policy);
    }
    ValuePolicy::from_network(name, &network, record.actions, cfg.env.observed_humans, cfg.agent.dqn.reward_scale)
        .with_context(|| format!("reading the weights of {}", path.display()))
}
