//! Checkpoints: the weights as safetensors, with a JSON record beside them (same stem, `.json`)
//! holding what is needed to rebuild and trust the model: the network and action configuration,
//! the training configuration, seed, steps, wall time and evaluation. Weights also travel as
//! in-memory safetensors bytes (the learner broadcasts them).
//!
//! Loading validates every tensor's name and shape before any variable changes, so a bad file
//! or message never leaves a half-written model.

use crate::actions::ActionConfig;
use crate::dqn::Network;
use crate::model::NetworkConfig;
use candle_core::Device;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What went wrong with a checkpoint; each variant names the file or the tensor.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    // `error`, not `source`: the message holds it, and an error chain would print it twice.
    #[error("cannot read {path}: {error}")]
    Read { path: PathBuf, error: std::io::Error },
    #[error("cannot write {path}: {error}")]
    Write { path: PathBuf, error: std::io::Error },
    #[error("{path}: the record is not valid JSON for a checkpoint: {message}")]
    Record { path: PathBuf, message: String },
    #[error("weights are not valid safetensors: {0}")]
    Format(String),
    #[error("weights lack tensor `{0}`")]
    Missing(String),
    #[error("weights tensor `{name}` has shape {found:?}, the network expects {expected:?}")]
    Shape { name: String, expected: Vec<usize>, found: Vec<usize> },
    #[error("weights carry unexpected tensor `{0}` (another architecture?)")]
    Unexpected(String),
    #[error("weights tensor `{0}` holds a non-finite value")]
    NonFinite(String),
    #[error("{path}: the weights are not the ones its record was written with (a torn pair: CRC32 {found:08x}, the record says {expected:08x})")]
    Torn { path: PathBuf, expected: u32, found: u32 },
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// The JSON record saved beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointRecord {
    /// The policy these weights are for (`social-astar`, `sarl-star`).
    pub policy: String,
    pub network: NetworkConfig,
    pub actions: ActionConfig,
    /// The git commit the trainer was built from, when known.
    #[serde(default)]
    pub git_commit: Option<String>,
    /// The whole training configuration, as given.
    #[serde(default)]
    pub config: serde_json::Value,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub env_steps: u64,
    #[serde(default)]
    pub episodes: u64,
    #[serde(default)]
    pub updates: u64,
    #[serde(default)]
    pub wall_time_s: f64,
    /// Evaluation figures (e.g. metrics.json objects by scenario).
    #[serde(default)]
    pub evaluation: serde_json::Value,
    /// CRC32 of the weights file this record was written with ([`save`] fills it in): a
    /// reader that finds other weights beside it has a torn pair. Absent in older records.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights_crc32: Option<u32>,
}

/// A learner's checkpoint folder: its newest checkpoint, written every `checkpoint_every`
/// updates and resumed from.
pub fn latest(dir: &Path) -> PathBuf {
    dir.join("latest.safetensors")
}

/// A learner's checkpoint folder: where it keeps a copy every `keep_every` updates, for
/// validation-based selection.
pub fn kept_dir(dir: &Path) -> PathBuf {
    dir.join("kept")
}

/// The weights file of the copy kept after `updates` updates, in [`kept_dir`]. Zero-padded, so
/// that names sort by age.
pub fn kept_name(updates: u64) -> String {
    format!("updates-{updates:09}.safetensors")
}

/// The kept checkpoints' weights files in `kept`, oldest first; a missing folder has none yet.
pub fn kept_checkpoints(kept: &Path) -> std::io::Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(kept) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e),
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            name.starts_with("updates-") && name.ends_with(".safetensors")
        })
        .collect();
    paths.sort();
    Ok(paths)
}

/// The record's path for a weights path: same stem, `.json`.
pub fn record_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

/// The network's weights as safetensors bytes.
pub fn to_bytes(net: &Network) -> Result<Vec<u8>, CheckpointError> {
    vars_to_bytes(&net.vars)
}

/// Every variable of `vars` as safetensors bytes (any network built on a var map).
pub fn vars_to_bytes(vars: &candle_nn::VarMap) -> Result<Vec<u8>, CheckpointError> {
    let data = vars.data().lock().map_err(|_| CheckpointError::Format("poisoned weights lock".into()))?;
    let tensors: Vec<(String, candle_core::Tensor)> =
        data.iter().map(|(k, v)| (k.clone(), v.as_tensor().clone())).collect();
    drop(data);
    safetensors::serialize(tensors.iter().map(|(k, t)| (k.as_str(), t)), None)
        .map_err(|e| CheckpointError::Format(e.to_string()))
}

/// Replaces the network's weights with `bytes` after checking every name, shape and value.
pub fn load_bytes(net: &mut Network, bytes: &[u8]) -> Result<(), CheckpointError> {
    load_vars_bytes(&net.vars, bytes)
}

/// Replaces every variable of `vars` with `bytes` after checking every name, shape and value;
/// nothing changes unless all of them pass. The variables are F32, as every trained network.
pub fn load_vars_bytes(vars: &candle_nn::VarMap, bytes: &[u8]) -> Result<(), CheckpointError> {
    let loaded = candle_core::safetensors::load_buffer(bytes, &Device::Cpu)
        .map_err(|e| CheckpointError::Format(e.to_string()))?;
    let data = vars.data().lock().map_err(|_| CheckpointError::Format("poisoned weights lock".into()))?;
    for name in loaded.keys() {
        if !data.contains_key(name) {
            return Err(CheckpointError::Unexpected(name.clone()));
        }
    }
    for (name, var) in data.iter() {
        let t = loaded.get(name).ok_or_else(|| CheckpointError::Missing(name.clone()))?;
        if t.dims() != var.dims() {
            return Err(CheckpointError::Shape {
                name: name.clone(),
                expected: var.dims().to_vec(),
                found: t.dims().to_vec(),
            });
        }
        let t = t.to_dtype(candle_core::DType::F32)?;
        let all_finite = t.flatten_all()?.to_vec1::<f32>()?.iter().all(|x| x.is_finite());
        if !all_finite {
            return Err(CheckpointError::NonFinite(name.clone()));
        }
    }
    for (name, t) in loaded {
        // Every name and shape was checked above, so each set succeeds.
        if let Some(var) = data.get(&name) {
            var.set(&t.to_dtype(candle_core::DType::F32)?)?;
        }
    }
    Ok(())
}

/// Writes `weights` (safetensors) and its record beside it, each durably (see
/// [`write_durable`]); the record carries the weights' CRC32, so that a reader between the two
/// renames, or after a crash there, finds a torn pair ([`CheckpointError::Torn`]) rather than
/// weights that are not the record's.
pub fn save(path: &Path, net: &Network, record: &CheckpointRecord) -> Result<(), CheckpointError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|error| CheckpointError::Write { path: dir.to_path_buf(), error })?;
    }
    let bytes = to_bytes(net)?;
    let record = CheckpointRecord { weights_crc32: Some(crc32fast::hash(&bytes)), ..record.clone() };
    let json = serde_json::to_vec_pretty(&record).map_err(|e| CheckpointError::Format(e.to_string()))?;
    write_durable(path, &bytes)?;
    write_durable(&record_path(path), &json)
}

/// Writes `bytes` to `path` through a temporary file that is fsync'd before it is renamed over
/// `path`, and the folder after: a crash leaves the old file or the new one, whole, never a
/// torn one, and once this returns the new one survives a power cut.
pub fn write_durable(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    use std::io::Write;
    let write_err = |path: &Path| {
        let path = path.to_path_buf();
        move |error| CheckpointError::Write { path, error }
    };
    let tmp = path.with_extension("tmp");
    let mut file = std::fs::File::create(&tmp).map_err(write_err(&tmp))?;
    file.write_all(bytes).and_then(|()| file.sync_all()).map_err(write_err(&tmp))?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(write_err(path))?;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::File::open(dir).and_then(|d| d.sync_all()).map_err(write_err(dir))
}

/// Reads a checkpoint's record.
pub fn load_record(path: &Path) -> Result<CheckpointRecord, CheckpointError> {
    let rpath = record_path(path);
    let text = std::fs::read_to_string(&rpath).map_err(|error| CheckpointError::Read { path: rpath.clone(), error })?;
    serde_json::from_str(&text).map_err(|e| CheckpointError::Record { path: rpath, message: e.to_string() })
}

/// Loads weights and record: the record says how to build the network, then the weights fill it.
pub fn load(path: &Path, device: &Device) -> Result<(Network, CheckpointRecord), CheckpointError> {
    let record = load_record(path)?;
    record.network.validate().map_err(|message| CheckpointError::Record { path: record_path(path), message })?;
    let bytes = std::fs::read(path).map_err(|error| CheckpointError::Read { path: path.to_path_buf(), error })?;
    if let Some(expected) = record.weights_crc32 {
        let found = crc32fast::hash(&bytes);
        if found != expected {
            return Err(CheckpointError::Torn { path: path.to_path_buf(), expected, found });
        }
    }
    let mut net = Network::new(&record.network, device, 0)?;
    load_bytes(&mut net, &bytes).map_err(|e| match e {
        CheckpointError::Format(m) => CheckpointError::Format(format!("{}: {m}", path.display())),
        other => other,
    })?;
    Ok((net, record))
}
