//! IARL checkpoints: the same files as every model here (safetensors weights, a JSON record
//! beside them with the weights' CRC32, both written durably; [`crate::checkpoint`]), with a
//! record of IARL's own configuration.

use super::net::IarlNet;
use super::{IarlNetConfig, PpoConfig};
use crate::checkpoint::{self as common, CheckpointError};
use candle_core::Device;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The JSON record beside IARL weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IarlRecord {
    /// Always `iarl`.
    pub policy: String,
    pub network: IarlNetConfig,
    pub ppo: PpoConfig,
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
    #[serde(default)]
    pub evaluation: serde_json::Value,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights_crc32: Option<u32>,
}

/// Writes the weights and the record (with the weights' CRC32).
pub fn save(path: &Path, net: &IarlNet, record: &IarlRecord) -> Result<(), CheckpointError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|error| CheckpointError::Write { path: dir.to_path_buf(), error })?;
    }
    let bytes = common::vars_to_bytes(net.vars())?;
    let record = IarlRecord { weights_crc32: Some(crc32fast::hash(&bytes)), ..record.clone() };
    let json = serde_json::to_vec_pretty(&record).map_err(|e| CheckpointError::Format(e.to_string()))?;
    common::write_durable(path, &bytes)?;
    common::write_durable(&common::record_path(path), &json)
}

/// Reads the record beside `path`.
pub fn load_record(path: &Path) -> Result<IarlRecord, CheckpointError> {
    let rpath = common::record_path(path);
    let text = std::fs::read_to_string(&rpath).map_err(|error| CheckpointError::Read { path: rpath.clone(), error })?;
    let record: IarlRecord = serde_json::from_str(&text)
        .map_err(|e| CheckpointError::Record { path: rpath.clone(), message: e.to_string() })?;
    if record.policy != "iarl" {
        let message = format!("the record is for `{}`, not `iarl`", record.policy);
        return Err(CheckpointError::Record { path: rpath, message });
    }
    record.network.validate().map_err(|message| CheckpointError::Record { path: rpath, message })?;
    Ok(record)
}

/// Loads weights and record; a torn pair or a weights file of another shape is refused.
pub fn load(path: &Path, device: &Device) -> Result<(IarlNet, IarlRecord), CheckpointError> {
    let record = load_record(path)?;
    let bytes = std::fs::read(path).map_err(|error| CheckpointError::Read { path: path.to_path_buf(), error })?;
    if let Some(expected) = record.weights_crc32 {
        let found = crc32fast::hash(&bytes);
        if found != expected {
            return Err(CheckpointError::Torn { path: path.to_path_buf(), expected, found });
        }
    }
    let net = IarlNet::new(&record.network, device)?;
    common::load_vars_bytes(net.vars(), &bytes).map_err(|e| match e {
        CheckpointError::Format(m) => CheckpointError::Format(format!("{}: {m}", path.display())),
        other => other,
    })?;
    Ok((net, record))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> IarlNetConfig {
        IarlNetConfig {
            self_attention: 16,
            heads: 2,
            hidden: 8,
            rnn: 4,
            attention: 4,
            embedding: 4,
            ..Default::default()
        }
    }

    fn record(cfg: &IarlNetConfig) -> IarlRecord {
        IarlRecord {
            policy: "iarl".into(),
            network: cfg.clone(),
            ppo: PpoConfig::default(),
            git_commit: None,
            config: serde_json::Value::Null,
            seed: 0,
            env_steps: 10,
            episodes: 1,
            updates: 1,
            wall_time_s: 1.0,
            evaluation: serde_json::Value::Null,
            weights_crc32: None,
        }
    }

    #[test]
    fn a_saved_model_loads_back_identical_and_a_torn_one_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("iarl.safetensors");
        let cfg = small();
        let net = IarlNet::new(&cfg, &Device::Cpu).unwrap();
        save(&path, &net, &record(&cfg)).unwrap();
        let (back, rec) = load(&path, &Device::Cpu).unwrap();
        assert_eq!(rec.network, cfg);
        let values = |n: &IarlNet| {
            let data = n.vars().data().lock().unwrap();
            let mut all: Vec<(String, Vec<f32>)> = data
                .iter()
                .map(|(k, v)| (k.clone(), v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap()))
                .collect();
            all.sort_by(|a, b| a.0.cmp(&b.0));
            all
        };
        assert_eq!(values(&back), values(&net));
        // Other weights beside the record: a torn pair.
        let other = IarlNet::new(&cfg, &Device::Cpu).unwrap();
        std::fs::write(&path, common::vars_to_bytes(other.vars()).unwrap()).unwrap();
        assert!(matches!(load(&path, &Device::Cpu), Err(CheckpointError::Torn { .. })));
    }
}
