//! The replay's durable log: every accepted batch is appended, as the frame it arrived in, to
//! numbered segment files before it counts as inserted, so a SIGKILL loses nothing the replay
//! has counted (the write has reached the kernel; `fsync_every_s` bounds what a power cut
//! loses). Compaction never rewrites: the memory is a FIFO ring, so a segment whose
//! transitions have all been overwritten is deleted whole. On start the segments are read back
//! in order; a torn tail (a record cut short by a crash) is cut off and reported.
//!
//! Layout of `log_dir`: `LOCK` (held while a replay runs), `segment-<index>.log` files. A
//! segment is a header (`SSRL`, format u16, the replay's insertion count before its first
//! transition u64) and records (length u32, CRC32 of the frame u32, the `TransitionBatch`
//! frame), all little-endian.

use crate::memory::Memory;
use anyhow::{Context, Result};
use socialstar_proto::{self as proto, TransitionBatch};
use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

const MAGIC: [u8; 4] = *b"SSRL";
const FORMAT: u16 = 1;
const HEADER_LEN: usize = 4 + 2 + 8;
const RECORD_HEAD: usize = 8;
/// Segments per ring capacity: disk use stays within capacity × (1 + 1/SEGMENTS) transitions.
const SEGMENTS: u64 = 8;

/// One segment file: its index and how many transitions it holds.
struct Segment {
    index: u64,
    transitions: u64,
}

/// The open log: the segment being appended to, and the older ones still needed.
pub struct ReplayLog {
    dir: PathBuf,
    /// Held (locked) while this log is open, so two replays never share a directory.
    _lock: File,
    current: File,
    segments: VecDeque<Segment>,
    /// Transitions per segment before the next one starts.
    per_segment: u64,
    capacity: u64,
    /// Whether `current` has writes not yet fsync'd.
    dirty: bool,
}

/// What reading the log back found.
pub struct Restored {
    pub memory: Memory,
    /// Transitions read back (the memory keeps the newest `capacity` of them).
    pub transitions: u64,
    /// Bytes cut off the end of the newest segment (a write a crash interrupted).
    pub torn_bytes: u64,
}

fn segment_path(dir: &Path, index: u64) -> PathBuf {
    dir.join(format!("segment-{index:012}.log"))
}

/// The segment indices in `dir`, ascending.
fn segment_indices(dir: &Path) -> Result<Vec<u64>> {
    let mut indices = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let name = entry?.file_name();
        let name = name.to_string_lossy();
        if let Some(index) = name.strip_prefix("segment-").and_then(|n| n.strip_suffix(".log")) {
            if let Ok(index) = index.parse::<u64>() {
                indices.push(index);
            }
        }
    }
    indices.sort_unstable();
    Ok(indices)
}

impl ReplayLog {
    /// Opens (creating) the log in `dir` and restores `memory`'s contents from it; `memory` must
    /// be empty. Fails, touching nothing, when another replay holds the directory or a segment
    /// is not a log this build reads.
    pub fn open(dir: &Path, mut memory: Memory) -> Result<(Self, Restored)> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating the replay log {}", dir.display()))?;
        let lock_path = dir.join("LOCK");
        let lock = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .with_context(|| format!("opening {}", lock_path.display()))?;
        socialstar_runtime::try_lock_exclusive(&lock)
            .map_err(|_| anyhow::anyhow!("{}: another replay is using this log", dir.display()))?;
        let capacity = memory.settings.capacity as u64;
        let per_segment = capacity.div_ceil(SEGMENTS).max(1);
        let indices = segment_indices(dir)?;
        let mut segments = VecDeque::new();
        let (mut transitions, mut torn_bytes) = (0u64, 0u64);
        let mut first_inserted = None;
        for (k, &index) in indices.iter().enumerate() {
            let path = segment_path(dir, index);
            let newest = k + 1 == indices.len();
            let read = read_segment(&path, &mut memory)?;
            let Some(read) = read else {
                // A crash while the newest segment was being created: it holds nothing.
                anyhow::ensure!(newest, "{}: a segment without its header, and newer ones follow", path.display());
                std::fs::remove_file(&path).with_context(|| format!("deleting {}", path.display()))?;
                continue;
            };
            first_inserted.get_or_insert(read.first_inserted);
            if read.valid_len < read.file_len {
                let cut = read.file_len - read.valid_len;
                anyhow::ensure!(
                    newest,
                    "{}: {cut} bytes after offset {} are not whole records, and newer segments follow \
                     (the log was damaged, not cut short by a crash); move the directory aside to start afresh",
                    path.display(),
                    read.valid_len
                );
                // A crash cut the last write short: drop the partial record, so appends go on
                // from a whole one.
                let file = OpenOptions::new().write(true).open(&path)?;
                file.set_len(read.valid_len).with_context(|| format!("truncating {}", path.display()))?;
                file.sync_all()?;
                torn_bytes = cut;
            }
            transitions += read.transitions;
            segments.push_back(Segment { index, transitions: read.transitions });
        }
        // The global step count goes on from the oldest segment's; ids and the limiter restart
        // with the restored transitions.
        memory.offset = first_inserted.unwrap_or(0);
        let next_index = indices.last().map_or(0, |i| i + 1);
        let current = create_segment(dir, next_index, memory.inserted())?;
        segments.push_back(Segment { index: next_index, transitions: 0 });
        let log = Self { dir: dir.to_path_buf(), _lock: lock, current, segments, per_segment, capacity, dirty: false };
        Ok((log, Restored { memory, transitions, torn_bytes }))
    }

    /// Appends one accepted batch (its frame as received, `count` transitions). `inserted_before`
    /// is the memory's insertion count before this batch; a new segment records it. Call with
    /// the memory locked, so that the log's order is the ring's.
    pub fn append(&mut self, frame: &[u8], count: u64, inserted_before: u64) -> Result<()> {
        let len = u32::try_from(frame.len()).context("a transitions frame over 4 GiB")?;
        let mut head = [0u8; RECORD_HEAD];
        head[..4].copy_from_slice(&len.to_le_bytes());
        head[4..].copy_from_slice(&crc32fast::hash(frame).to_le_bytes());
        if self.segments.back().is_some_and(|s| s.transitions >= self.per_segment) {
            self.rotate(inserted_before)?;
        }
        // One write: a crash leaves the record whole or torn at the end, never interleaved.
        let mut record = Vec::with_capacity(RECORD_HEAD + frame.len());
        record.extend_from_slice(&head);
        record.extend_from_slice(frame);
        self.current.write_all(&record).context("appending to the replay log")?;
        self.dirty = true;
        if let Some(s) = self.segments.back_mut() {
            s.transitions += count;
        }
        Ok(())
    }

    /// Starts the next segment and deletes the ones the ring has overwritten whole.
    fn rotate(&mut self, inserted_before: u64) -> Result<()> {
        self.current.sync_data().context("syncing the replay log")?;
        let index = self.segments.back().map_or(0, |s| s.index + 1);
        self.current = create_segment(&self.dir, index, inserted_before)?;
        self.dirty = false;
        self.segments.push_back(Segment { index, transitions: 0 });
        // The oldest segment goes once the newer ones hold a whole ring.
        loop {
            let newer: u64 = self.segments.iter().skip(1).map(|s| s.transitions).sum();
            match self.segments.front() {
                Some(old) if self.segments.len() > 1 && newer >= self.capacity => {
                    let path = segment_path(&self.dir, old.index);
                    std::fs::remove_file(&path).with_context(|| format!("deleting {}", path.display()))?;
                    self.segments.pop_front();
                }
                _ => break,
            }
        }
        Ok(())
    }

    /// A handle to fsync the current segment off the insert path, or `None` when nothing was
    /// written since the last one.
    pub fn take_unsynced(&mut self) -> Option<File> {
        if !std::mem::take(&mut self.dirty) {
            return None;
        }
        self.current.try_clone().ok()
    }

    /// Bytes the log's segments hold on disk.
    pub fn disk_bytes(&self) -> u64 {
        self.segments
            .iter()
            .filter_map(|s| std::fs::metadata(segment_path(&self.dir, s.index)).ok())
            .map(|m| m.len())
            .sum()
    }

    /// Flushes everything to disk (at shutdown).
    pub fn sync(&mut self) -> Result<()> {
        self.dirty = false;
        self.current.sync_all().context("syncing the replay log")
    }
}

fn create_segment(dir: &Path, index: u64, first_inserted: u64) -> Result<File> {
    let path = segment_path(dir, index);
    let mut file = OpenOptions::new()
        .create_new(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("creating {}", path.display()))?;
    let mut header = Vec::with_capacity(HEADER_LEN);
    header.extend_from_slice(&MAGIC);
    header.extend_from_slice(&FORMAT.to_le_bytes());
    header.extend_from_slice(&first_inserted.to_le_bytes());
    file.write_all(&header).with_context(|| format!("writing {}", path.display()))?;
    file.sync_all()?;
    // The new name must survive a crash too.
    File::open(dir).and_then(|d| d.sync_all()).with_context(|| format!("syncing {}", dir.display()))?;
    Ok(file)
}

struct SegmentRead {
    first_inserted: u64,
    transitions: u64,
    /// Bytes of whole records (with the header); what follows is torn.
    valid_len: u64,
    file_len: u64,
}

/// Reads one segment into `memory`, checking every record; stops at the first record that is
/// cut short or fails its CRC. `None`: the file is shorter than its header.
fn read_segment(path: &Path, memory: &mut Memory) -> Result<Option<SegmentRead>> {
    let shown = path.display();
    let mut bytes = Vec::new();
    File::open(path).and_then(|mut f| f.read_to_end(&mut bytes)).with_context(|| format!("reading {shown}"))?;
    let file_len = bytes.len() as u64;
    if bytes.len() < HEADER_LEN {
        return Ok(None);
    }
    anyhow::ensure!(bytes[..4] == MAGIC, "{shown} is not a replay log segment (bad magic)");
    let format = u16::from_le_bytes([bytes[4], bytes[5]]);
    anyhow::ensure!(format == FORMAT, "{shown} is log format {format}, this build reads {FORMAT}");
    let first_inserted = u64::from_le_bytes(bytes[6..14].try_into().expect("8 bytes"));
    let (mut at, mut transitions) = (HEADER_LEN, 0u64);
    while bytes.len() - at >= RECORD_HEAD {
        let len = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")) as usize;
        let crc = u32::from_le_bytes(bytes[at + 4..at + 8].try_into().expect("4 bytes"));
        let Some(frame) = bytes.get(at + RECORD_HEAD..at + RECORD_HEAD + len) else { break };
        if crc32fast::hash(frame) != crc {
            break;
        }
        // A whole record that does not decode was written by another schema: refuse, rather
        // than lose it.
        let batch = proto::decode::<TransitionBatch>(frame)
            .map_err(|e| anyhow::anyhow!("{shown}: record at offset {at} does not decode ({e})"))?;
        if let Some(k) = batch.items.iter().position(|i| !i.transition.is_plausible()) {
            anyhow::bail!("{shown}: record at offset {at}, transition {k}: values out of bounds");
        }
        transitions += batch.items.len() as u64;
        for item in batch.items {
            memory.insert(item.transition, batch.policy_version);
        }
        at += RECORD_HEAD + len;
    }
    Ok(Some(SegmentRead { first_inserted, transitions, valid_len: at as u64, file_len }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::tests::t;
    use crate::ReplaySettings;
    use socialstar_proto::TransitionItem;

    fn frame(rewards: &[f32]) -> Vec<u8> {
        let items = rewards.iter().map(|&r| TransitionItem { episode: 0, step: 0, transition: t(r) }).collect();
        proto::encode(&TransitionBatch { worker: "w".into(), policy_version: 7, epsilon: 0.1, items })
    }

    fn settings(capacity: usize) -> ReplaySettings {
        ReplaySettings { capacity, min_size: 1, ..ReplaySettings::default() }
    }

    /// Appends `rewards` as one batch, as the service does.
    fn push(log: &mut ReplayLog, memory: &mut Memory, rewards: &[f32]) {
        log.append(&frame(rewards), rewards.len() as u64, memory.inserted()).unwrap();
        for &r in rewards {
            memory.insert(t(r), 7);
        }
    }

    fn rewards(m: &Memory) -> Vec<f32> {
        m.ordered().map(|(t, _)| t.reward).collect()
    }

    #[test]
    fn everything_appended_comes_back_after_a_kill_and_old_segments_go() {
        let dir = tempfile::tempdir().unwrap();
        let (mut log, restored) = ReplayLog::open(dir.path(), Memory::new(settings(16), 1)).unwrap();
        let mut memory = restored.memory;
        for k in 0..40 {
            push(&mut log, &mut memory, &[k as f32]);
        }
        // No sync, no shutdown: the process dies here (the file handles drop without a flush
        // of any user-space buffer, which the log does not have).
        drop(log);
        let (log, back) = ReplayLog::open(dir.path(), Memory::new(settings(16), 1)).unwrap();
        assert_eq!(rewards(&back.memory), (24..40).map(|k| k as f32).collect::<Vec<_>>());
        assert_eq!(back.memory.inserted(), 40, "the global step count goes on");
        assert_eq!(back.torn_bytes, 0);
        // 16 per ring, 2 per segment: what the ring overwrote is gone from disk.
        assert!(back.transitions <= 16 + 2, "compaction keeps about one ring: {}", back.transitions);
        drop(log);
        // A second replay on the same directory is refused while one holds it.
        let (_held, _) = ReplayLog::open(dir.path(), Memory::new(settings(16), 1)).unwrap();
        let e = ReplayLog::open(dir.path(), Memory::new(settings(16), 1)).err().unwrap().to_string();
        assert!(e.contains("another replay"), "{e}");
    }

    #[test]
    fn a_torn_tail_is_cut_off_and_said_and_damage_before_newer_segments_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (mut log, restored) = ReplayLog::open(dir.path(), Memory::new(settings(100), 1)).unwrap();
        let mut memory = restored.memory;
        push(&mut log, &mut memory, &[1.0, 2.0]);
        push(&mut log, &mut memory, &[3.0]);
        drop(log);
        // A crash in the middle of the last write.
        let newest = segment_path(dir.path(), *segment_indices(dir.path()).unwrap().last().unwrap());
        let whole = std::fs::read(&newest).unwrap();
        std::fs::write(&newest, &whole[..whole.len() - 5]).unwrap();
        let (mut log, back) = ReplayLog::open(dir.path(), Memory::new(settings(100), 1)).unwrap();
        assert_eq!(rewards(&back.memory), vec![1.0, 2.0], "the whole records are kept");
        assert!(back.torn_bytes > 0);
        let mut memory = back.memory;
        push(&mut log, &mut memory, &[4.0]);
        drop(log);
        let (log, back) = ReplayLog::open(dir.path(), Memory::new(settings(100), 1)).unwrap();
        assert_eq!(rewards(&back.memory), vec![1.0, 2.0, 4.0], "appends go on after the cut");
        drop(log);
        // Garbage in an older segment (newer ones follow) is damage, not a crash: refused, untouched.
        let oldest = segment_path(dir.path(), segment_indices(dir.path()).unwrap()[0]);
        let mut bytes = std::fs::read(&oldest).unwrap();
        bytes.extend_from_slice(b"garbage!garbage!");
        std::fs::write(&oldest, &bytes).unwrap();
        let e = ReplayLog::open(dir.path(), Memory::new(settings(100), 1)).err().unwrap().to_string();
        assert!(e.contains("not whole records"), "{e}");
        assert_eq!(std::fs::read(&oldest).unwrap(), bytes, "left as it was");
        // A foreign file named like a segment is refused with its name.
        std::fs::write(&oldest, b"not a log segment at all").unwrap();
        let e = ReplayLog::open(dir.path(), Memory::new(settings(100), 1)).err().unwrap().to_string();
        assert!(e.contains("segment-") && e.contains("bad magic"), "{e}");
    }
}
