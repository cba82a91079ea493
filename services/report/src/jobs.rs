//! Running independent jobs on several threads with results in job order, so that what the
//! report, the suite and the sweep write never depends on the thread count; and the policies
//! each of their threads builds once and keeps.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use socialstar_sim::env::Env;
use socialstar_sim::eval::{run_episode, EpisodeRecord};
use socialstar_sim::policy::Policy;

use crate::comparison::{PolicyEntry, PolicyStatus};
use crate::error::ReportError;

/// Runs every job on `threads` threads (each with its own state from `init`, for caches such as
/// environments and policies) and returns the results in job order. On failure the error of
/// the lowest failing job is returned, the same whatever the threads, and no new job starts.
pub fn run_in_order<J, T, E, S>(
    threads: usize,
    jobs: &[J],
    init: impl Fn() -> S + Sync,
    run: impl Fn(&J, &mut S) -> Result<T, E> + Sync,
    panicked: impl Fn() -> E,
) -> Result<Vec<T>, E>
where
    J: Sync,
    T: Send,
    E: Send,
{
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let threads = threads.clamp(1, jobs.len().max(1));
    let worker = || {
        let mut state = init();
        let mut done = Vec::new();
        while !failed.load(Ordering::Relaxed) {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(job) = jobs.get(i) else { break };
            let result = run(job, &mut state);
            if result.is_err() {
                failed.store(true, Ordering::Relaxed);
            }
            done.push((i, result));
        }
        done
    };
    let finished: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads).map(|_| s.spawn(worker)).collect();
        handles.into_iter().map(|h| h.join()).collect()
    });
    let mut slots: Vec<Option<T>> = (0..jobs.len()).map(|_| None).collect();
    let mut first_error: Option<(usize, E)> = None;
    for part in finished {
        let Ok(part) = part else { return Err(panicked()) };
        for (i, result) in part {
            match result {
                Ok(r) => slots[i] = Some(r),
                Err(e) if first_error.as_ref().is_none_or(|(j, _)| i < *j) => first_error = Some((i, e)),
                Err(_) => {}
            }
        }
    }
    if let Some((_, e)) = first_error {
        return Err(e);
    }
    // Without an error every job ran, so every slot is filled.
    slots.into_iter().collect::<Option<Vec<_>>>().ok_or_else(panicked)
}

/// One thread's policies, each built from its factory when first needed and kept for the
/// thread's later jobs (the report, the suite and the sweep all run this way).
pub(crate) struct PolicyCache(Vec<Option<Box<dyn Policy + Send>>>);

impl PolicyCache {
    /// Room for every policy of `entries`, none built yet.
    pub(crate) fn new(entries: &[PolicyEntry]) -> Self {
        Self(entries.iter().map(|_| None).collect())
    }

    /// Policy `p` of `entries`, built on first use; `None` when it is not available.
    pub(crate) fn get(
        &mut self,
        entries: &[PolicyEntry],
        p: usize,
    ) -> Result<Option<&mut (dyn Policy + Send + 'static)>, ReportError> {
        let entry = &entries[p];
        let policy = match &mut self.0[p] {
            Some(policy) => policy,
            slot => {
                let PolicyStatus::Available { factory, .. } = &entry.status else { return Ok(None) };
                slot.insert(factory().map_err(|message| ReportError::Policy { policy: entry.name.clone(), message })?)
            }
        };
        Ok(Some(policy.as_mut()))
    }

    /// One episode of policy `p` of `entries` on `env` with `seed`, its trajectory kept if
    /// `record`; `None` when the policy is not available. An error names the policy, the
    /// `scenario` and the seed.
    pub(crate) fn run_episode(
        &mut self,
        entries: &[PolicyEntry],
        p: usize,
        env: &mut Env,
        scenario: &str,
        seed: u64,
        record: bool,
    ) -> Result<Option<EpisodeRecord>, ReportError> {
        let Some(policy) = self.get(entries, p)? else { return Ok(None) };
        run_episode(env, policy, seed, record).map(Some).map_err(|e| ReportError::Episode {
            policy: entries[p].name.clone(),
            scenario: scenario.to_string(),
            seed,
            message: e.to_string(),
        })
    }
}

/// Runs every job as [`run_in_order`] does, each thread with its own [`PolicyCache`] of
/// `policies`; `what` names the runner in the error of a thread that panicked ("a suite thread
/// panicked").
pub(crate) fn run_with_policies<J, T>(
    threads: usize,
    jobs: &[J],
    policies: &[PolicyEntry],
    what: &str,
    run: impl Fn(&J, &mut PolicyCache) -> Result<T, ReportError> + Sync,
) -> Result<Vec<T>, ReportError>
where
    J: Sync,
    T: Send,
{
    run_in_order(
        threads,
        jobs,
        || PolicyCache::new(policies),
        run,
        || ReportError::Invalid(format!("a {what} thread panicked")),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_job_order_and_the_first_error_wins() {
        let jobs: Vec<u32> = (0..100).collect();
        for threads in [1, 2, 7] {
            let out = run_in_order(
                threads,
                &jobs,
                || 0u32,
                |j, n| {
                    *n += 1;
                    Ok::<_, String>(j * 2)
                },
                || "panic".to_string(),
            );
            assert_eq!(out.unwrap(), jobs.iter().map(|j| j * 2).collect::<Vec<_>>());
            let err = run_in_order(threads, &jobs, || (), |j, _| if *j % 10 == 3 { Err(*j) } else { Ok(*j) }, || 999);
            assert_eq!(err.unwrap_err(), 3);
        }
    }
}
