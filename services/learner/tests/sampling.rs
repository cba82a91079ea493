//! The learner trains from the real replay service over Zenoh (loopback peers) in each way of
//! serving batches — queries, the stream, and the stream with prioritized replay, whose
//! priorities must come back to the replay.

use socialstar_agent::train::AgentConfig;
use socialstar_learner::{LearnerConfig, LearnerMetrics, LearnerSettings, Sampling};
use socialstar_proto::{self as proto, keys, JointState, Transition, TransitionBatch, TransitionItem};
use socialstar_replay::{ReplayConfig, ReplayMetrics, ReplaySettings};
use socialstar_runtime::{prometheus::Registry, shutdown_channel, ZenohArgs};
use socialstar_sim::env::EnvConfig;
use std::time::{Duration, Instant};

const RUN: &str = "sampling";
const UPDATES: u64 = 40;

fn batch(k: u32) -> TransitionBatch {
    let state = |x: f32| JointState { robot: [x, 0.1, 0.5, 0.0, 0.3, 1.0], humans: vec![[1.0, x, -0.5, 0.2, 0.6]; 3] };
    TransitionBatch {
        worker: "w1".into(),
        policy_version: 0,
        epsilon: 1.0,
        items: (0..64)
            .map(|i| TransitionItem {
                episode: k as u64,
                step: i,
                transition: Transition {
                    state: state(i as f32 * 0.1),
                    action: 0,
                    reward: (i % 7) as f32,
                    next_state: state(i as f32 * 0.1 + 0.05),
                    terminated: i % 16 == 15,
                    truncated: false,
                    dt: 0.25,
                },
            })
            .collect(),
    }
}

/// Runs replay + learner until the learner has done `UPDATES` updates; returns the replay's
/// metrics.
async fn train(sampling: Sampling, prioritized: bool) -> anyhow::Result<ReplayMetrics> {
    let listen =
        ZenohArgs { listen: vec!["tcp/127.0.0.1:0".into()], no_multicast_scouting: true, ..ZenohArgs::default() };
    let replay_session = socialstar_runtime::open_session(&listen).await?;
    let hub = socialstar_runtime::listening_endpoints(&replay_session).await.remove(0);
    let peer = ZenohArgs { connect: vec![hub], no_multicast_scouting: true, ..ZenohArgs::default() };
    let (trigger, shutdown) = shutdown_channel();
    let replay_metrics = ReplayMetrics::register(&Registry::new())?;
    let settings = ReplaySettings { min_size: 128, prioritized, ..ReplaySettings::default() };
    let replay = tokio::spawn(socialstar_replay::run(
        ReplayConfig { run: RUN.into(), id: "replay".into(), settings },
        replay_session,
        replay_metrics.clone(),
        shutdown.clone(),
    ));

    let dir = tempfile::tempdir()?;
    let mut agent = AgentConfig::default();
    agent.dqn.batch_size = 32;
    let env = EnvConfig { observed_humans: 3, ..EnvConfig::default() };
    let learner_metrics = LearnerMetrics::register(&Registry::new())?;
    let lc = LearnerConfig {
        run: RUN.into(),
        id: "learner".into(),
        env,
        agent,
        settings: LearnerSettings {
            sampling,
            checkpoint_dir: dir.path().into(),
            max_updates: UPDATES,
            ..LearnerSettings::default()
        },
        iarl: Default::default(),
        git_commit: None,
    };
    let learner = tokio::spawn(socialstar_learner::run(
        lc,
        socialstar_runtime::open_session(&peer).await?,
        learner_metrics.clone(),
        shutdown.clone(),
    ));

    let producer = socialstar_runtime::open_session(&peer).await?;
    let publisher = socialstar_runtime::reliable_publisher(&producer, keys::transitions(RUN, "w1")).await?;
    let started = Instant::now();
    let mut k = 0;
    while !learner.is_finished() {
        anyhow::ensure!(started.elapsed() < Duration::from_secs(60), "{sampling:?}: the learner did not finish");
        if k < 8 {
            publisher.put(proto::encode(&batch(k))).await.map_err(|e| anyhow::anyhow!("{e}"))?;
            k += 1;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    learner.await??;
    anyhow::ensure!(learner_metrics.updates.get() == UPDATES, "updates {}", learner_metrics.updates.get());
    // Priorities travel back asynchronously.
    let deadline = Instant::now() + Duration::from_secs(5);
    while prioritized && replay_metrics.priority_updates.get() < UPDATES * 32 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    trigger.trigger();
    replay.await??;
    Ok(replay_metrics)
}

#[tokio::test(flavor = "multi_thread")]
async fn every_sampling_mode_feeds_the_learner() -> anyhow::Result<()> {
    for (sampling, prioritized) in [(Sampling::Query, false), (Sampling::Stream, false), (Sampling::Stream, true)] {
        let m = train(sampling, prioritized).await?;
        assert!(m.sampled.get() >= UPDATES * 32, "{sampling:?}: sampled only {}", m.sampled.get());
        if sampling == Sampling::Stream {
            // The stream serves what was asked for: the updates plus at most the prefetch window.
            let prefetch = LearnerSettings::default().prefetch as u64;
            assert!(m.sampled.get() <= (UPDATES + prefetch + 2) * 32, "stream over-served: {}", m.sampled.get());
        }
        let received = m.priority_updates.get();
        if prioritized {
            assert_eq!(received, UPDATES * 32, "every sampled transition's priority comes back");
        } else {
            assert_eq!(received, 0, "uniform replay gets no priorities");
        }
        assert_eq!(m.rejected.with_label_values(&["replay", "malformed"]).get(), 0);
    }
    Ok(())
}
