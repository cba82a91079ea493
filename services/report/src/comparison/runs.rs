//! The report's episodes: which to run (every available policy, 5 trials on each paper scenario
//! and `circle_episodes` on circle_crossing), running them on `spec.threads` threads, and their
//! records by policy and scenario.

use std::collections::BTreeMap;

use socialstar_sim::env::Env;
use socialstar_sim::eval::EpisodeRecord;
use socialstar_sim::scenario::Scenario;

use super::{PolicyStatus, ReportSpec, FIRST_REFERENCE, MAX_REFERENCE_EPISODES, PAPER_SCENARIOS, REFERENCE_SETTINGS};
use crate::error::ReportError;
use crate::jobs::PolicyCache;
use crate::paper::TRIALS;

/// One episode to run.
#[derive(Debug, Clone, Copy)]
struct Job {
    policy: usize,
    scenario: usize,
    seed: u64,
    record: bool,
}

/// The records of every available policy on every scenario.
pub(super) struct Runs {
    pub scenarios: Vec<Scenario>,
    /// (policy, scenario) → records in seed order.
    pub records: BTreeMap<(usize, usize), Vec<EpisodeRecord>>,
}

impl Runs {
    pub fn get(&self, policy: usize, scenario: usize) -> Option<&[EpisodeRecord]> {
        self.records.get(&(policy, scenario)).map(Vec::as_slice)
    }
}

/// Runs every episode of the report on `scenarios` (the paper's, then circle_crossing); returns
/// the records and the number of episodes.
pub(super) fn run_all(spec: &ReportSpec, scenarios: Vec<Scenario>) -> Result<(Runs, usize), ReportError> {
    let mut jobs = Vec::new();
    // Learned policies first: their episodes are the slow ones, and starting them first keeps
    // the threads busy to the end.
    let mut order: Vec<usize> = (0..spec.policies.len()).collect();
    order.sort_by_key(|&p| !matches!(&spec.policies[p].status, PolicyStatus::Available { model: Some(_), .. }));
    for &p in &order {
        if !spec.policies[p].is_available() {
            continue;
        }
        for s in 0..PAPER_SCENARIOS.len() {
            for i in 0..TRIALS {
                jobs.push(Job { policy: p, scenario: s, seed: spec.seed.wrapping_add(i as u64), record: true });
            }
        }
        for i in 0..spec.circle_episodes {
            let seed = spec.seed.wrapping_add(i as u64);
            jobs.push(Job { policy: p, scenario: PAPER_SCENARIOS.len(), seed, record: i == 0 });
        }
        for (k, (name, _)) in REFERENCE_SETTINGS.iter().enumerate() {
            if spec.policies[p].name == *name {
                for i in 0..spec.circle_episodes.min(MAX_REFERENCE_EPISODES) {
                    let seed = spec.seed.wrapping_add(i as u64);
                    jobs.push(Job { policy: p, scenario: FIRST_REFERENCE + k, seed, record: false });
                }
            }
        }
    }
    let records = run_jobs(spec, &scenarios, &jobs)?;
    let mut runs = Runs { scenarios, records: BTreeMap::new() };
    for (job, record) in jobs.iter().zip(records) {
        runs.records.entry((job.policy, job.scenario)).or_default().push(record);
    }
    for list in runs.records.values_mut() {
        // Jobs were pushed in seed order per (policy, scenario); keep it explicit all the same.
        list.sort_by_key(|r| r.seed.wrapping_sub(spec.seed));
    }
    Ok((runs, jobs.len()))
}

/// Runs `jobs` on `spec.threads` threads; the records come back in job order.
fn run_jobs(spec: &ReportSpec, scenarios: &[Scenario], jobs: &[Job]) -> Result<Vec<EpisodeRecord>, ReportError> {
    type Cache = (Vec<Option<Env>>, PolicyCache);
    let init = || -> Cache { ((0..scenarios.len()).map(|_| None).collect(), PolicyCache::new(&spec.policies)) };
    crate::jobs::run_in_order(
        spec.threads,
        jobs,
        init,
        |job, (envs, policies): &mut Cache| run_job(spec, scenarios, job, envs, policies),
        || ReportError::Invalid("an episode thread panicked".into()),
    )
}

fn run_job(
    spec: &ReportSpec,
    scenarios: &[Scenario],
    job: &Job,
    envs: &mut [Option<Env>],
    policies: &mut PolicyCache,
) -> Result<EpisodeRecord, ReportError> {
    let entry = &spec.policies[job.policy];
    let scenario = &scenarios[job.scenario];
    let env = match &mut envs[job.scenario] {
        Some(env) => env,
        slot => slot.insert(
            Env::new(scenario.clone(), spec.env)
                .map_err(|e| ReportError::Scenario { scenario: scenario.spec.name.clone(), message: e.to_string() })?,
        ),
    };
    let record = policies.run_episode(&spec.policies, job.policy, env, &scenario.spec.name, job.seed, job.record)?;
    record.ok_or_else(|| ReportError::Policy { policy: entry.name.clone(), message: "not available".into() })
}
