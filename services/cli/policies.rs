//! Policies by name for the command line (the agent's registry with this run's config).

use crate::config::Config;
use anyhow::Result;
use socialstar_agent::policy::ValuePolicy;
use socialstar_agent::registry::{self, PolicyOptions};
use socialstar_sim::policy::Policy;
use std::path::Path;

/// The policy named on the command line, with its checkpoint for a learned one.
pub fn by_name(name: &str, checkpoint: Option<&Path>, cfg: &Config) -> Result<Box<dyn Policy + Send>> {
    Ok(registry::by_name(name, checkpoint, &cfg.env, PolicyOptions::of(&cfg.agent))?)
}

/// Loads a learned policy from a checkpoint (weights + its JSON record).
pub fn load_learned(name: &str, path: &Path, cfg: &Config) -> Result<ValuePolicy> {
    Ok(registry::load_learned(name, path, &cfg.env, PolicyOptions::of(&cfg.agent))?)
}
