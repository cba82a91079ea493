//! The learner's resumable state, `learner.state` in its checkpoint folder: the trainer's
//! online, target and averaged weights, Adam's moments and step, the update count, the policy
//! and target versions, the environment-step count and the run epoch. The checkpoints beside
//! it (`latest.safetensors`) hold only the average, for evaluation; a learner that resumed
//! from them would train on from the average with Adam zeroed and its versions reset.
//!
//! Written with [`checkpoint::write_durable`] after the previous state is renamed to
//! `learner.state.prev`, so a crash at any point leaves one whole state; a state whose CRC
//! fails (a damaged disk) gives way to the previous one, and the learner says so.
//!
//! File: `SSLS`, format u16, payload length u64, CRC32 of the payload u32, then the payload
//! (bincode 2, standard config), all little-endian.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use socialstar_agent::checkpoint;
use socialstar_agent::fastnet::TrainerState;
use std::path::{Path, PathBuf};

const MAGIC: [u8; 4] = *b"SSLS";
const FORMAT: u16 = 1;
const HEAD: usize = 4 + 2 + 8 + 4;
/// The largest state read back (a SARL network is ~1 MB of state).
const MAX_PAYLOAD: u64 = 1 << 30;

/// What a learner needs to go on where it stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// The network configuration, as JSON: a state of another architecture is refused.
    pub network_json: String,
    pub trainer: TrainerState,
    pub policy_version: u64,
    pub target_version: u64,
    pub env_steps: u64,
    /// The epoch the learner ran in; the next start takes a larger one.
    pub epoch: u64,
}

/// The state file in a checkpoint folder.
pub fn path(dir: &Path) -> PathBuf {
    dir.join("learner.state")
}

/// The state before the newest, kept as the fallback.
pub fn previous_path(dir: &Path) -> PathBuf {
    dir.join("learner.state.prev")
}

/// Writes `state` durably, keeping the one it replaces as the previous.
pub fn save(dir: &Path, state: &LearnerState) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let payload = bincode::serde::encode_to_vec(state, bincode::config::standard())?;
    let mut bytes = Vec::with_capacity(HEAD + payload.len());
    bytes.extend_from_slice(&MAGIC);
    bytes.extend_from_slice(&FORMAT.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    bytes.extend_from_slice(&payload);
    let (current, previous) = (path(dir), previous_path(dir));
    if current.is_file() {
        std::fs::rename(&current, &previous)
            .with_context(|| format!("renaming {} to {}", current.display(), previous.display()))?;
    }
    checkpoint::write_durable(&current, &bytes)?;
    Ok(())
}

/// Reads one state file; the error names the file and what is wrong with it.
pub fn read(file: &Path) -> Result<LearnerState> {
    let shown = file.display();
    let bytes = std::fs::read(file).with_context(|| format!("reading {shown}"))?;
    anyhow::ensure!(bytes.len() >= HEAD, "{shown} is cut short ({} bytes)", bytes.len());
    anyhow::ensure!(bytes[..4] == MAGIC, "{shown} is not a learner state (bad magic)");
    let format = u16::from_le_bytes([bytes[4], bytes[5]]);
    anyhow::ensure!(format == FORMAT, "{shown} is state format {format}, this build reads {FORMAT}");
    let len = u64::from_le_bytes(bytes[6..14].try_into().expect("8 bytes"));
    let crc = u32::from_le_bytes(bytes[14..18].try_into().expect("4 bytes"));
    anyhow::ensure!(
        len <= MAX_PAYLOAD && bytes.len() as u64 == HEAD as u64 + len,
        "{shown} is torn: {} bytes of payload, the header says {len}",
        bytes.len() - HEAD
    );
    let payload = &bytes[HEAD..];
    anyhow::ensure!(crc32fast::hash(payload) == crc, "{shown} is damaged: its CRC32 does not match");
    let (state, used): (LearnerState, usize) =
        bincode::serde::decode_from_slice(payload, bincode::config::standard().with_limit::<{ 1 << 30 }>())
            .map_err(|e| anyhow::anyhow!("{shown} does not decode: {e}"))?;
    anyhow::ensure!(used == payload.len(), "{shown} has {} trailing bytes", payload.len() - used);
    Ok(state)
}

/// The state to resume from in `dir`: the newest that reads, with the file it came from and,
/// when the newest did not read, why. `None` when there is no state file at all.
pub fn load(dir: &Path) -> Result<Option<(LearnerState, PathBuf, Option<String>)>> {
    let mut failed: Vec<String> = Vec::new();
    for file in [path(dir), previous_path(dir)] {
        if !file.is_file() {
            continue;
        }
        match read(&file) {
            Ok(state) => return Ok(Some((state, file, (!failed.is_empty()).then(|| failed.join("; "))))),
            Err(e) => failed.push(format!("{e:#}")),
        }
    }
    match failed.is_empty() {
        true => Ok(None),
        // Neither reads: nothing a crash could cause. Starting afresh would throw the run away.
        false => anyhow::bail!(
            "no learner state in {} reads: {}; move the folder aside to start afresh",
            dir.display(),
            failed.join("; ")
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(updates: u64) -> LearnerState {
        let v = |x: f32| vec![x; 5];
        LearnerState {
            network_json: "{}".into(),
            trainer: TrainerState {
                online: v(1.0),
                target: v(2.0),
                averaged: Some(v(3.0)),
                adam_m: v(0.1),
                adam_v: v(0.2),
                adam_steps: updates,
                updates,
            },
            policy_version: updates / 10,
            target_version: updates / 100,
            env_steps: updates * 4,
            epoch: 7,
        }
    }

    #[test]
    fn the_newest_whole_state_is_resumed_and_a_torn_one_gives_way_to_the_previous() {
        let dir = tempfile::tempdir().unwrap();
        assert!(load(dir.path()).unwrap().is_none(), "nothing yet");
        save(dir.path(), &state(1000)).unwrap();
        save(dir.path(), &state(2000)).unwrap();
        let (got, from, why) = load(dir.path()).unwrap().unwrap();
        assert_eq!((got, from, why), (state(2000), path(dir.path()), None));
        // The newest damaged (a flipped bit), then cut short: the previous is resumed, and why said.
        let whole = std::fs::read(path(dir.path())).unwrap();
        let mut flipped = whole.clone();
        *flipped.last_mut().unwrap() ^= 1;
        for bad in [flipped, whole[..whole.len() - 3].to_vec()] {
            std::fs::write(path(dir.path()), &bad).unwrap();
            let (got, from, why) = load(dir.path()).unwrap().unwrap();
            assert_eq!((got, from), (state(1000), previous_path(dir.path())));
            let why = why.expect("the fallback is said");
            assert!(why.contains("learner.state"), "{why}");
        }
        // A crash between the rename and the write: only the previous is there.
        std::fs::remove_file(path(dir.path())).unwrap();
        assert_eq!(load(dir.path()).unwrap().unwrap().0, state(1000));
        // Neither reads: refused, naming both, and nothing is deleted.
        std::fs::write(previous_path(dir.path()), b"junk").unwrap();
        std::fs::write(path(dir.path()), b"SSLS").unwrap();
        let e = format!("{:#}", load(dir.path()).unwrap_err());
        assert!(e.contains("learner.state ") && e.contains("learner.state.prev"), "{e}");
        assert!(path(dir.path()).is_file() && previous_path(dir.path()).is_file());
    }
}
