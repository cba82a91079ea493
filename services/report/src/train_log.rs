//! Reading `train_log.csv` (docs/cli.md: wall_s, env_steps, episodes, updates, epsilon, loss,
//! success_rate, collision_rate, timeout_rate, mean_return, weights_version) for the reward
//! curve (the paper's Fig. 4). Only the columns a figure needs are read; the others may be
//! absent or added later.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::ReportError;

/// One row of a training log, as far as the figures need it.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct TrainLogRow {
    /// Wall time since the start of training (s).
    pub wall_s: f64,
    pub env_steps: u64,
    pub episodes: u64,
    /// Learner updates so far.
    pub updates: u64,
    /// Success rate over the log's window.
    pub success_rate: f64,
    /// Mean return over the log's window.
    pub mean_return: f64,
}

/// Reads a training log; a missing column or a malformed row is an error naming the file and
/// the line.
pub fn read(path: &Path) -> Result<Vec<TrainLogRow>, ReportError> {
    let err = |message: String| ReportError::TrainLog { path: path.to_path_buf(), message };
    let mut reader = csv::Reader::from_path(path).map_err(|e| err(e.to_string()))?;
    let mut rows = Vec::new();
    for row in reader.deserialize::<TrainLogRow>() {
        rows.push(row.map_err(|e| err(e.to_string()))?);
    }
    Ok(rows)
}

/// The training log shipped beside a model: `<stem>.train_log.csv` (how configs/models/ ships
/// them), else `train_log.csv` in the same folder (how `socialstar train` writes its run).
pub fn beside(model: &Path) -> Option<PathBuf> {
    let own = model.with_extension("train_log.csv");
    let folder = model.parent().map(|d| d.join("train_log.csv"));
    std::iter::once(own).chain(folder).find(|p| p.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_shipped_log_and_names_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("m.train_log.csv");
        std::fs::write(
            &good,
            "wall_s,env_steps,episodes,updates,epsilon,loss,success_rate,collision_rate,timeout_rate,mean_return,weights_version\n\
             1.5,100,10,90,0.9,0.1,0.2,0.3,0.5,-12.5,90\n",
        )
        .unwrap();
        let rows = read(&good).unwrap();
        assert_eq!(
            rows,
            vec![TrainLogRow {
                wall_s: 1.5,
                env_steps: 100,
                episodes: 10,
                updates: 90,
                success_rate: 0.2,
                mean_return: -12.5
            }]
        );
        assert_eq!(beside(&dir.path().join("m.safetensors")), Some(good.clone()));
        assert_eq!(beside(&dir.path().join("other.safetensors")), None);

        let bad = dir.path().join("bad.csv");
        std::fs::write(&bad, "wall_s,env_steps,episodes,updates,success_rate,mean_return\n1,1,1,1,0.5,x\n").unwrap();
        let e = read(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.csv"), "{e}");
        let e = read(&dir.path().join("missing.csv")).unwrap_err().to_string();
        assert!(e.contains("missing.csv"), "{e}");
    }
}
