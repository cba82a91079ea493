//! Replay snapshots: the memory written to one file (atomically) and restored from it on
//! start, every transition checked before it is trusted.

use crate::memory::Memory;
use crate::ReplaySettings;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use socialstar_proto::Transition;

/// The first bytes of a snapshot file, and its format version.
const SNAPSHOT_MAGIC: [u8; 4] = *b"SSRP";
const SNAPSHOT_FORMAT: u16 = 1;

/// What a snapshot file holds: the stored transitions oldest first, with the counters.
#[derive(Serialize, Deserialize)]
struct Snapshot {
    magic: [u8; 4],
    format: u16,
    inserted: u64,
    sampled: u64,
    items: Vec<(Transition, u64)>,
}

impl Memory {
    /// Writes the memory to `path` atomically (a temporary file renamed over it).
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        let ordered: Vec<(Transition, u64)> = if self.items.len() < self.settings.capacity {
            self.items.clone()
        } else {
            self.items[self.head..].iter().chain(&self.items[..self.head]).cloned().collect()
        };
        let snapshot = Snapshot {
            magic: SNAPSHOT_MAGIC,
            format: SNAPSHOT_FORMAT,
            inserted: self.inserted(),
            sampled: self.sampled,
            items: ordered,
        };
        let bytes = bincode::serde::encode_to_vec(&snapshot, bincode::config::standard())?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, &bytes).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
        Ok(())
    }

    /// A memory restored from a snapshot `save` wrote; every transition is checked first.
    /// Priorities start afresh (every transition at the top priority).
    pub fn load(settings: ReplaySettings, seed: u64, path: &std::path::Path) -> Result<Self> {
        let shown = path.display();
        let bytes = std::fs::read(path).with_context(|| format!("reading the replay snapshot {shown}"))?;
        let (snapshot, used): (Snapshot, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard().with_limit::<{ 1 << 32 }>())
                .map_err(|e| anyhow::anyhow!("{shown} is not a replay snapshot: {e}"))?;
        anyhow::ensure!(snapshot.magic == SNAPSHOT_MAGIC, "{shown} is not a replay snapshot (bad magic)");
        anyhow::ensure!(
            snapshot.format == SNAPSHOT_FORMAT,
            "{shown} is snapshot format {}, this build reads {SNAPSHOT_FORMAT}",
            snapshot.format
        );
        anyhow::ensure!(used == bytes.len(), "{shown} has {} trailing bytes", bytes.len() - used);
        if let Some(k) = snapshot.items.iter().position(|(t, _)| !t.is_plausible()) {
            anyhow::bail!("{shown}: transition {k} has non-finite numbers or too many pedestrians");
        }
        anyhow::ensure!(snapshot.inserted >= snapshot.items.len() as u64, "{shown}: counters disagree with the items");
        let mut memory = Memory::new(settings, seed);
        let keep = snapshot.items.len().saturating_sub(memory.settings.capacity);
        let kept = (snapshot.items.len() - keep) as u64;
        for (t, v) in snapshot.items.into_iter().skip(keep) {
            memory.insert(t, v);
        }
        // Ids and the limiter restart with the restored items; the global step count goes on.
        memory.offset = snapshot.inserted - kept;
        Ok(memory)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::tests::t;

    #[test]
    fn snapshots_restore_the_newest_transitions_and_bad_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("replay.snapshot");
        let settings = ReplaySettings { capacity: 4, min_size: 1, ..ReplaySettings::default() };
        let mut m = Memory::new(settings.clone(), 1);
        for k in 0..6 {
            m.insert(t(k as f32), k);
        }
        m.save(&path).unwrap();
        let back = Memory::load(settings.clone(), 1, &path).unwrap();
        assert_eq!(back.len(), 4);
        assert_eq!(back.inserted(), 6, "the global step count goes on");
        let rewards: Vec<f32> = back.items.iter().map(|(t, _)| t.reward).collect();
        assert_eq!(rewards, vec![2.0, 3.0, 4.0, 5.0], "oldest first, the newest kept");
        // A smaller memory keeps the newest.
        let small = Memory::load(ReplaySettings { capacity: 2, ..settings.clone() }, 1, &path).unwrap();
        assert_eq!(small.items.iter().map(|(t, _)| t.reward).collect::<Vec<_>>(), vec![4.0, 5.0]);
        assert_eq!(small.inserted(), 6);
        // Garbage, a truncated file and a foreign file are refused with the file named; the file stays.
        let original = std::fs::read(&path).unwrap();
        for bad in [b"not a snapshot".to_vec(), original[..original.len() / 2].to_vec()] {
            std::fs::write(&path, &bad).unwrap();
            let e = Memory::load(settings.clone(), 1, &path).err().unwrap().to_string();
            assert!(e.contains("replay.snapshot"), "{e}");
            assert_eq!(std::fs::read(&path).unwrap(), bad, "a bad snapshot is left as it was");
        }
    }
}
