//! Choosing the cluster's model among its kept checkpoints on the validation set (held-out
//! seeds and scenarios, `agent.train.validation_*`), as the single-process loop chooses among
//! its validations.
//!
//! The learner is one thread and the workers are held to its pace, so part of a core is idle
//! while the cluster trains: a background thread at the lowest priority validates each kept
//! checkpoint as it appears. After training, what it has not reached is validated on one thread
//! per core. The few best are then validated again on fresh rounds of the set
//! (`agent.train.confirm_top`, `confirm_rounds`): the top of some thirty noisy scores is mostly
//! luck, and more episodes for the finalists take it out. Ties go to the first in file order.

use crate::config::Config;
use crate::policies::load_learned;
use anyhow::{Context, Result};
use socialstar_agent::checkpoint;
use socialstar_agent::train::{Validation, ValidationSet};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Validation scores by checkpoint path.
pub type Scores = BTreeMap<PathBuf, Validation>;

/// How often the background thread looks for new kept checkpoints.
const POLL: Duration = Duration::from_secs(2);

/// The kept checkpoints in `dir`, oldest first. The learner renames a kept checkpoint into
/// place after its record, so every file listed here is whole.
fn kept_checkpoints(dir: &Path) -> Result<Vec<PathBuf>> {
    checkpoint::kept_checkpoints(dir).with_context(|| format!("cannot read {}", dir.display()))
}

/// One checkpoint's score on `set`, its greedy policy built as its record says.
fn validate(path: &Path, set: &mut ValidationSet, cfg: &Config) -> Result<Validation> {
    let mut policy = load_learned(cfg.agent.network.layout.policy_name(), path, cfg)?;
    set.run(&mut policy).with_context(|| format!("validating {}", path.display()))
}

/// Validates kept checkpoints in the background while training runs.
pub struct BackgroundValidation {
    stop: Arc<AtomicBool>,
    scores: Arc<Mutex<Scores>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl BackgroundValidation {
    /// Starts watching `dir`. A checkpoint it cannot validate is left to [`choose`], which
    /// reports the error.
    pub fn start(dir: PathBuf, cfg: &Config) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let scores = Arc::new(Mutex::new(Scores::new()));
        let mut set = ValidationSet::new(&cfg.agent, &cfg.env)?;
        let (cfg, flag, sink) = (cfg.clone(), stop.clone(), scores.clone());
        let thread = std::thread::Builder::new()
            .name("validation".into())
            .spawn(move || {
                socialstar_runtime::lower_thread_priority(19);
                let mut failed = std::collections::BTreeSet::new();
                while !flag.load(Ordering::Relaxed) {
                    let pending: Vec<PathBuf> = kept_checkpoints(&dir)
                        .unwrap_or_default()
                        .into_iter()
                        .filter(|p| !failed.contains(p) && sink.lock().is_ok_and(|s| !s.contains_key(p)))
                        .collect();
                    for path in pending {
                        if flag.load(Ordering::Relaxed) {
                            break;
                        }
                        match validate(&path, &mut set, &cfg) {
                            Ok(v) => {
                                if let Ok(mut s) = sink.lock() {
                                    s.insert(path, v);
                                }
                            }
                            Err(_) => {
                                failed.insert(path);
                            }
                        }
                    }
                    std::thread::sleep(POLL);
                }
            })
            .context("starting the validation thread")?;
        Ok(Self { stop, scores, thread: Some(thread) })
    }

    /// Stops the thread (after the checkpoint it is on) and returns what it validated.
    pub fn finish(mut self) -> Scores {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.scores.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

impl Drop for BackgroundValidation {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Validates each `(checkpoint, round)` on one thread per core (training has ended, so the
/// cores are free); the scores come back in the order of `jobs`.
fn validate_all(jobs: &[(PathBuf, u64)], cfg: &Config) -> Result<Vec<Validation>> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, jobs.len().max(1));
    let run = |t: usize| -> Result<Vec<(usize, Validation)>> {
        let mut sets = BTreeMap::new();
        let mut out = Vec::new();
        for (i, (path, round)) in jobs.iter().enumerate().skip(t).step_by(threads) {
            let set = match sets.entry(*round) {
                std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::btree_map::Entry::Vacant(e) => {
                    e.insert(ValidationSet::round(&cfg.agent, &cfg.env, *round)?)
                }
            };
            out.push((i, validate(path, set, cfg)?));
        }
        Ok(out)
    };
    let mut scored = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads).map(|t| s.spawn(move || run(t))).collect();
        let mut all = Vec::new();
        for h in handles {
            all.extend(h.join().map_err(|_| anyhow::anyhow!("a validation thread panicked"))??);
        }
        Ok::<_, anyhow::Error>(all)
    })?;
    scored.sort_by_key(|(i, _)| *i);
    Ok(scored.into_iter().map(|(_, v)| v).collect())
}

/// The first of the highest score in `candidates`' order.
fn first_best<'a>(candidates: &'a [PathBuf], scores: &Scores) -> Result<(&'a PathBuf, Validation)> {
    let mut best: Option<(&PathBuf, Validation)> = None;
    for path in candidates {
        let v = *scores.get(path).context("a checkpoint went unvalidated")?;
        if best.is_none_or(|(_, b)| v.score() > b.score()) {
            best = Some((path, v));
        }
    }
    best.context("no checkpoint to validate")
}

/// The best of the kept checkpoints in `dir` and `last`, with its scores. `known` holds
/// validation scores already measured; the rest are measured here. Then the best
/// `agent.train.confirm_top` are validated on `confirm_rounds` fresh sets, and the choice is the
/// best over all their episodes.
pub fn choose(dir: &Path, last: PathBuf, cfg: &Config, known: Scores) -> Result<(PathBuf, Validation)> {
    let mut candidates = kept_checkpoints(dir)?;
    if !candidates.contains(&last) {
        candidates.push(last);
    }
    let missing: Vec<(PathBuf, u64)> =
        candidates.iter().filter(|p| !known.contains_key(*p)).map(|p| (p.clone(), 0)).collect();
    eprintln!(
        "choosing among {} checkpoints: {} validated during training, validating {}",
        candidates.len(),
        candidates.len() - missing.len(),
        missing.len()
    );
    let mut scores = known;
    scores.extend(missing.iter().map(|(p, _)| p.clone()).zip(validate_all(&missing, cfg)?));
    print_scores("validation", &candidates, &scores);
    // Confirmation: the top few (by score, ties in file order), each on fresh rounds.
    let t = &cfg.agent.train;
    if t.confirm_rounds == 0 || t.confirm_top == 0 {
        let (path, v) = first_best(&candidates, &scores)?;
        return Ok((path.clone(), v));
    }
    let mut ranked: Vec<&PathBuf> = candidates.iter().collect();
    ranked.sort_by(|a, b| scores[*b].score().total_cmp(&scores[*a].score()));
    ranked.truncate(t.confirm_top);
    let jobs: Vec<(PathBuf, u64)> =
        ranked.iter().flat_map(|p| (1..=t.confirm_rounds).map(move |k| ((*p).clone(), k))).collect();
    let mut pooled = Scores::new();
    for ((path, _), v) in jobs.iter().zip(validate_all(&jobs, cfg)?) {
        let so_far = *pooled.get(path).unwrap_or(&scores[path]);
        pooled.insert(path.clone(), so_far.pooled(&v));
    }
    let finalists: Vec<PathBuf> = candidates.iter().filter(|p| pooled.contains_key(*p)).cloned().collect();
    print_scores("confirmation", &finalists, &pooled);
    let (path, v) = first_best(&finalists, &pooled)?;
    Ok((path.clone(), v))
}

/// One stderr line per checkpoint: `LABEL PATH (N episodes): success …, collision …, score …`.
fn print_scores(label: &str, paths: &[PathBuf], scores: &Scores) {
    for path in paths {
        let v = scores[path];
        eprintln!(
            "{label} {} ({} episodes): success {:.3}, collision {:.3}, score {:.3}",
            path.display(),
            v.episodes,
            v.success_rate,
            v.collision_rate,
            v.score()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped model under `kept/` twice (weights and record), and a tiny validation set.
    fn setup() -> (tempfile::TempDir, PathBuf, Config) {
        let dir = tempfile::tempdir().unwrap();
        let kept = checkpoint::kept_dir(dir.path());
        std::fs::create_dir_all(&kept).unwrap();
        let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/models/social-astar.safetensors");
        for n in [1, 2] {
            let to = kept.join(checkpoint::kept_name(n));
            std::fs::copy(&model, &to).unwrap();
            std::fs::copy(model.with_extension("json"), to.with_extension("json")).unwrap();
        }
        let mut cfg = Config::load(None).unwrap();
        cfg.agent.train.validation_scenarios = 2;
        cfg.agent.train.validation_episodes = 2;
        cfg.agent.train.confirm_top = 2;
        cfg.agent.train.confirm_rounds = 1;
        (dir, kept, cfg)
    }

    #[test]
    fn background_scores_are_reused_and_ties_go_to_the_first() {
        let (_dir, kept, cfg) = setup();
        let background = BackgroundValidation::start(kept.clone(), &cfg).unwrap();
        let t0 = std::time::Instant::now();
        while background.scores.lock().unwrap().len() < 2 {
            assert!(t0.elapsed() < Duration::from_secs(120), "the background thread validated nothing");
            std::thread::sleep(Duration::from_millis(50));
        }
        let mut known = background.finish();
        assert_eq!(known.len(), 2);
        let (first, last) = (kept.join("updates-000000001.safetensors"), kept.join("updates-000000002.safetensors"));
        // The same model twice, so equal scores: the first in file order wins, and `last`
        // (validated here, not in the background) is a candidate too.
        known.remove(&last);
        let (chosen, v) = choose(&kept, last, &cfg, known).unwrap();
        assert_eq!(chosen, first);
        // Validation plus one confirmation round of the same size.
        assert_eq!(v.episodes, 2 * (2 + 2 * cfg.agent.train.validation_named.len()));
    }

    #[test]
    fn confirmation_overturns_a_lucky_validation_score() {
        let (_dir, kept, cfg) = setup();
        // updates-3: untrained weights, given a perfect validation score it did not earn.
        let lucky = kept.join("updates-000000003.safetensors");
        let record = socialstar_agent::checkpoint::load_record(&kept.join("updates-000000001.safetensors")).unwrap();
        let net = socialstar_agent::dqn::Network::new(&record.network, &socialstar_agent::Device::Cpu, 7).unwrap();
        socialstar_agent::checkpoint::save(&lucky, &net, &record).unwrap();
        let fake = |success_rate| Validation { success_rate, collision_rate: 0.0, mean_nav_time_s: 10.0, episodes: 6 };
        let known: Scores =
            [(kept.join("updates-000000001.safetensors"), fake(0.5)), (lucky.clone(), fake(1.0))].into_iter().collect();
        let last = kept.join("updates-000000002.safetensors");
        let mut alone = cfg.clone();
        alone.agent.train.confirm_rounds = 0;
        let (chosen, _) = choose(&kept, last.clone(), &alone, known.clone()).unwrap();
        assert_eq!(chosen, lucky, "on validation alone the lucky score wins");
        let (chosen, _) = choose(&kept, last, &cfg, known).unwrap();
        assert_ne!(chosen, lucky, "confirmed on fresh episodes, the untrained network must lose");
    }

    #[test]
    fn a_broken_checkpoint_is_reported_not_skipped() {
        let (_dir, kept, cfg) = setup();
        let broken = kept.join("updates-000000003.safetensors");
        std::fs::write(&broken, b"not weights").unwrap();
        std::fs::copy(kept.join("updates-000000001.json"), broken.with_extension("json")).unwrap();
        let err = choose(&kept, kept.join("updates-000000001.safetensors"), &cfg, Scores::new()).unwrap_err();
        assert!(format!("{err:#}").contains("updates-000000003"), "{err:#}");
    }
}
