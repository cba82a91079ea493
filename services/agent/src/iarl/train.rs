//! Single-process IARL training: `ppo.envs` streams each roll out `ppo.steps` steps under the
//! current policy, PPO updates on the rollout, and so on until the step or time budget is
//! spent. Writes `ppo_log.csv` (one row per update: the return and outcomes of the episodes
//! that ended in it, and PPO's losses), checkpoints every `checkpoint_every` updates and the
//! final model.

use super::checkpoint::{self, IarlRecord};
use super::net::IarlNet;
use super::ppo::{Ppo, UpdateStats};
use super::rollout::{EpisodeEnd, Source, Stream};
use super::{IarlNetConfig, PpoConfig};
use crate::procedural::ProceduralConfig;
use candle_core::Device;
use serde::{Deserialize, Serialize};
use socialstar_sim::env::{EnvConfig, Outcome};
use std::path::Path;
use std::time::Instant;

/// `[iarl]`: IARL's whole training configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IarlConfig {
    pub network: IarlNetConfig,
    pub ppo: PpoConfig,
    /// The worlds it trains in (the procedural mix Social A* and SARL* train in).
    pub procedural: ProceduralConfig,
    /// Stop after this many environment steps (the reference: 2·10⁷).
    pub max_env_steps: u64,
    /// Stop after this much wall time (s).
    pub max_wall_time_s: f64,
    pub seed: u64,
}

impl Default for IarlConfig {
    fn default() -> Self {
        Self {
            network: IarlNetConfig::default(),
            ppo: PpoConfig::default(),
            procedural: ProceduralConfig::default(),
            max_env_steps: 20_000_000,
            max_wall_time_s: 7200.0,
            seed: 0,
        }
    }
}

impl IarlConfig {
    /// Checks every part; names the key that is wrong.
    pub fn validate(&self) -> Result<(), String> {
        self.network.validate()?;
        self.ppo.validate()?;
        self.procedural.validate()?;
        if !(self.max_wall_time_s.is_finite() && self.max_wall_time_s > 0.0) {
            return Err(format!("`iarl.max_wall_time_s` must be > 0 (got {})", self.max_wall_time_s));
        }
        if self.max_env_steps == 0 {
            return Err("`iarl.max_env_steps` must be ≥ 1".into());
        }
        Ok(())
    }
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct IarlSummary {
    pub updates: u64,
    pub env_steps: u64,
    pub episodes: u64,
    pub wall_time_s: f64,
}

/// One row of `train_log.csv`.
#[derive(Debug, Clone, Serialize)]
struct LogRow {
    update: u64,
    env_steps: u64,
    wall_time_s: f64,
    episodes: u64,
    /// Mean undiscounted return of the episodes that ended in this update (empty if none).
    mean_return: Option<f64>,
    success: Option<f64>,
    collision: Option<f64>,
    timeout: Option<f64>,
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    grad_norm: f64,
    approx_kl: f64,
    clip_fraction: f64,
}

fn row(update: u64, steps: u64, wall: f64, episodes: u64, ended: &[EpisodeEnd], s: &UpdateStats) -> LogRow {
    let n = ended.len() as f64;
    let share = |o: Outcome| (!ended.is_empty()).then(|| ended.iter().filter(|e| e.outcome == o).count() as f64 / n);
    LogRow {
        update,
        env_steps: steps,
        wall_time_s: wall,
        episodes,
        mean_return: (!ended.is_empty()).then(|| ended.iter().map(|e| e.reward).sum::<f64>() / n),
        success: share(Outcome::Success),
        collision: share(Outcome::Collision),
        timeout: share(Outcome::Timeout),
        policy_loss: s.policy_loss,
        value_loss: s.value_loss,
        entropy: s.entropy,
        grad_norm: s.grad_norm,
        approx_kl: s.approx_kl,
        clip_fraction: s.clip_fraction,
    }
}

/// Trains IARL in one process, writing into `out`: `ppo_log.csv`, `latest.safetensors`
/// (+ record) every `checkpoint_every` updates (0: none), and `model.safetensors` (+ record)
/// at the end. `config_json` is the whole configuration as given, kept in the records.
pub fn train(
    cfg: &IarlConfig,
    env: &EnvConfig,
    checkpoint_every: u64,
    out: &Path,
    config_json: serde_json::Value,
    git_commit: Option<String>,
    mut progress: impl FnMut(&str),
) -> Result<IarlSummary, String> {
    cfg.validate()?;
    let device = Device::Cpu;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let net = IarlNet::new(&cfg.network, &device).map_err(|e| e.to_string())?;
    let mut streams = (0..cfg.ppo.envs)
        .map(|i| {
            let source = Source::Procedural(cfg.procedural.clone());
            Stream::new(source, *env, &net, cfg.ppo.gamma, cfg.seed * 1000 + i as u64)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut ppo = Ppo::new(net, cfg.ppo.clone(), cfg.seed, &device).map_err(|e| e.to_string())?;
    let log_path = out.join("ppo_log.csv");
    let mut log = csv::Writer::from_path(&log_path).map_err(|e| format!("cannot write {}: {e}", log_path.display()))?;
    let started = Instant::now();
    let (mut updates, mut steps, mut episodes) = (0u64, 0u64, 0u64);
    let record = |updates: u64, steps: u64, episodes: u64, wall: f64| IarlRecord {
        policy: "iarl".into(),
        network: cfg.network.clone(),
        ppo: cfg.ppo.clone(),
        git_commit: git_commit.clone(),
        config: config_json.clone(),
        seed: cfg.seed,
        env_steps: steps,
        episodes,
        updates,
        wall_time_s: wall,
        evaluation: serde_json::Value::Null,
        weights_crc32: None,
    };
    while steps < cfg.max_env_steps && started.elapsed().as_secs_f64() < cfg.max_wall_time_s {
        let mut segments = Vec::with_capacity(streams.len());
        for s in &mut streams {
            segments.push(s.segment(&ppo.net, cfg.ppo.steps, updates).map_err(|e| e.to_string())?);
        }
        let stats = ppo.update(&segments).map_err(|e| e.to_string())?;
        updates += 1;
        steps += stats.samples as u64;
        let ended: Vec<EpisodeEnd> = streams.iter_mut().flat_map(|s| s.finished.drain(..)).collect();
        episodes += ended.len() as u64;
        let wall = started.elapsed().as_secs_f64();
        let r = row(updates, steps, wall, episodes, &ended, &stats);
        log.serialize(&r).map_err(|e| format!("cannot write {}: {e}", log_path.display()))?;
        log.flush().map_err(|e| format!("cannot write {}: {e}", log_path.display()))?;
        if updates % 10 == 0 {
            progress(&format!(
                "iarl update {updates}: {steps} steps, {episodes} episodes, {wall:.0} s, return {:?}, success {:?}",
                r.mean_return, r.success
            ));
        }
        if checkpoint_every > 0 && updates % checkpoint_every == 0 {
            checkpoint::save(&out.join("latest.safetensors"), &ppo.net, &record(updates, steps, episodes, wall))
                .map_err(|e| e.to_string())?;
        }
    }
    let wall = started.elapsed().as_secs_f64();
    checkpoint::save(&out.join("model.safetensors"), &ppo.net, &record(updates, steps, episodes, wall))
        .map_err(|e| e.to_string())?;
    Ok(IarlSummary { updates, env_steps: steps, episodes, wall_time_s: wall })
}
