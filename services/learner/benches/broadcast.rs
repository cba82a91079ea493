//! Weight broadcast under training load: the real services — router, replay, learner and
//! (default) 8 workers — in one process on loopback, training from scratch for a fixed time.
//! Measured from the services' own Prometheus metrics:
//! - publish → applied latency of the policy weights at every worker
//!   (`socialstar_worker_weights_latency_seconds`: the learner stamps each message, a worker
//!   observes when it first acts with it), p50 / p99 over all workers;
//! - the share of its time the learner waits for batches
//!   (`socialstar_learner_batch_wait_seconds_total`), before and after the replay's warm-up;
//! - policy lag (`socialstar_learner_policy_lag_versions`).
//!
//! `cargo bench -p socialstar-learner --bench broadcast [-- SECONDS [WORKERS [query|stream [STEPS_PER_UPDATE]]]]`
//!
//! STEPS_PER_UPDATE is `cluster.worker.steps_per_update` (default here: 1, one
//! environment step per learner update as `socialstar train` runs); 0 leaves the workers
//! unthrottled, the worst case: every simulation thread always runnable.

use anyhow::{Context, Result};
use prometheus::core::Collector;
use prometheus::Histogram;
use socialstar_agent::train::AgentConfig;
use socialstar_learner::{LearnerConfig, LearnerMetrics, LearnerSettings, Sampling};
use socialstar_replay::{ReplayConfig, ReplayMetrics, ReplaySettings};
use socialstar_runtime::{prometheus::Registry, shutdown_channel, Mode, ZenohArgs};
use socialstar_sim::env::EnvConfig;
use socialstar_worker::{WorkerConfig, WorkerMetrics, WorkerSettings};
use std::time::{Duration, Instant};

const RUN: &str = "bench";

/// Buckets summed over histograms: (upper bounds, cumulative counts, total count, sum).
fn merged(histograms: &[Histogram]) -> (Vec<f64>, Vec<u64>, u64, f64) {
    let (mut bounds, mut cumulative, mut count, mut sum) = (Vec::new(), Vec::new(), 0, 0.0);
    for h in histograms {
        for family in h.collect() {
            for m in family.get_metric() {
                let hist = m.get_histogram();
                count += hist.get_sample_count();
                sum += hist.get_sample_sum();
                for (k, b) in hist.get_bucket().iter().enumerate() {
                    if bounds.len() <= k {
                        bounds.push(b.upper_bound());
                        cumulative.push(0);
                    }
                    cumulative[k] += b.cumulative_count();
                }
            }
        }
    }
    (bounds, cumulative, count, sum)
}

/// Milliseconds, or "> largest bucket" when the quantile lies beyond it.
fn ms(seconds: f64) -> String {
    if seconds.is_finite() {
        format!("{:.1} ms", 1e3 * seconds)
    } else {
        "> 1000 ms".into()
    }
}

/// The q-quantile as Prometheus' `histogram_quantile` computes it (linear within a bucket).
fn quantile(q: f64, bounds: &[f64], cumulative: &[u64], count: u64) -> f64 {
    let rank = q * count as f64;
    let mut lower = (0.0, 0u64);
    for (b, c) in bounds.iter().zip(cumulative) {
        if *c as f64 >= rank {
            let within = (*c - lower.1) as f64;
            return lower.0 + (b - lower.0) * if within > 0.0 { (rank - lower.1 as f64) / within } else { 1.0 };
        }
        lower = (*b, *c);
    }
    f64::INFINITY
}

#[tokio::main(flavor = "multi_thread")]
async fn main() -> Result<()> {
    let mut args = std::env::args().skip(1).filter(|a| a != "--bench");
    let seconds: f64 = args.next().map(|s| s.parse()).transpose().context("SECONDS")?.unwrap_or(60.0);
    let workers: usize = args.next().map(|s| s.parse()).transpose().context("WORKERS")?.unwrap_or(8);
    let sampling = match args.next().as_deref() {
        None | Some("query") => Sampling::Query,
        Some("stream") => Sampling::Stream,
        Some(other) => anyhow::bail!("SAMPLING must be query or stream, not {other:?}"),
    };
    let steps_per_update: f64 = args.next().map(|s| s.parse()).transpose().context("STEPS_PER_UPDATE")?.unwrap_or(1.0);
    let router = socialstar_runtime::open_session(&ZenohArgs {
        mode: Some(Mode::Router),
        listen: vec!["tcp/127.0.0.1:0".into()],
        no_multicast_scouting: true,
        ..ZenohArgs::default()
    })
    .await?;
    let hub = socialstar_runtime::listening_endpoints(&router).await.remove(0);
    let peer = ZenohArgs { connect: vec![hub], no_multicast_scouting: true, ..ZenohArgs::default() };
    let (trigger, shutdown) = shutdown_channel();
    let (env, agent) = (EnvConfig::default(), AgentConfig::default());
    let mut tasks = tokio::task::JoinSet::new();

    let replay = ReplaySettings { min_size: agent.train.warmup, ..ReplaySettings::default() };
    let metrics = ReplayMetrics::register(&Registry::new())?;
    tasks.spawn(socialstar_replay::run(
        ReplayConfig { run: RUN.into(), id: "replay".into(), settings: replay },
        socialstar_runtime::open_session(&peer).await?,
        metrics,
        shutdown.clone(),
    ));

    let checkpoints = tempfile::tempdir()?;
    let learner_metrics = LearnerMetrics::register(&Registry::new())?;
    let settings =
        LearnerSettings { checkpoint_dir: checkpoints.path().into(), checkpoint_every: 0, ..Default::default() };
    let lc = LearnerConfig {
        run: RUN.into(),
        id: "learner".into(),
        env,
        agent: agent.clone(),
        settings,
        iarl: Default::default(),
        git_commit: None,
    };
    tasks.spawn(socialstar_learner::run(
        lc,
        socialstar_runtime::open_session(&peer).await?,
        learner_metrics.clone(),
        shutdown.clone(),
    ));

    let mut latency = Vec::new();
    for k in 0..workers {
        let m = WorkerMetrics::register(&Registry::new())?;
        latency.push(m.weights_latency_seconds.clone());
        let wc = WorkerConfig {
            run: RUN.into(),
            id: format!("w{k}"),
            seed: 0,
            env,
            agent: agent.clone(),
            settings: WorkerSettings { steps_per_update: Some(steps_per_update), ..WorkerSettings::default() },
            algorithm: Default::default(),
            iarl: Default::default(),
        };
        tasks.spawn(socialstar_worker::run(wc, socialstar_runtime::open_session(&peer).await?, m, shutdown.clone()));
    }

    let started = Instant::now();
    // The learner's clock starts with its first update (the replay's warm-up is not waiting
    // for the workers' pace but for `min_size`).
    let mut warm: Option<(Instant, f64)> = None;
    while started.elapsed().as_secs_f64() < seconds {
        tokio::time::sleep(Duration::from_millis(100)).await;
        if warm.is_none() && learner_metrics.updates.get() > 0 {
            warm = Some((Instant::now(), learner_metrics.batch_wait_seconds.get()));
        }
        if let Some(done) = tasks.try_join_next() {
            done??;
            anyhow::bail!("a service stopped early");
        }
    }
    let wall = started.elapsed().as_secs_f64();
    let (wait, updates) = (learner_metrics.batch_wait_seconds.get(), learner_metrics.updates.get());
    trigger.trigger();
    while let Some(done) = tasks.join_next().await {
        done??;
    }

    let (bounds, cumulative, count, sum) = merged(&latency);
    println!("{workers} workers, {sampling:?} sampling, steps per update {steps_per_update}, {wall:.0} s, {updates} updates, {count} weight applications");
    if count > 0 {
        println!(
            "publish → applied: p50 {}, p99 {}, mean {} (targets: p50 ≤ 20 ms, p99 ≤ 100 ms)",
            ms(quantile(0.5, &bounds, &cumulative, count)),
            ms(quantile(0.99, &bounds, &cumulative, count)),
            ms(sum / count as f64)
        );
    }
    println!("learner batch wait: {:.1} % of the whole run", 100.0 * wait / wall);
    if let Some((at, wait0)) = warm {
        let span = at.elapsed().as_secs_f64().max(1e-9);
        println!("learner batch wait after the first update: {:.2} % (target < 5 %)", 100.0 * (wait - wait0) / span);
    }
    let (lb, lc, ln, ls) = merged(std::slice::from_ref(&learner_metrics.policy_lag));
    if ln > 0 {
        println!(
            "policy lag: mean {:.1} versions, p50 {:.1}, p99 {:.1}",
            ls / ln as f64,
            quantile(0.5, &lb, &lc, ln),
            quantile(0.99, &lb, &lc, ln)
        );
    }
    Ok(())
}
