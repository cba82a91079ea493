//! Transitions into the replay over Zenoh on loopback, codec cost included: a synthetic
//! producer encodes and publishes batches of 64 transitions (7 humans each) as fast as the
//! reliable, blocking publisher lets it; the replay service decodes, checks and stores them.
//! Measured: transitions stored per second, peer to peer and through a router, each without
//! and with the durable log (`log_dir` in a temporary folder, fsync every second).
//!
//! `cargo bench -p socialstar-replay --bench throughput [-- SECONDS]`

use socialstar_proto::{self as proto, keys, JointState, Transition, TransitionBatch, TransitionItem};
use socialstar_replay::{ReplayConfig, ReplayMetrics, ReplaySettings};
use socialstar_runtime::{prometheus::Registry, shutdown_channel, Mode, ZenohArgs};
use std::time::{Duration, Instant};

fn batch() -> TransitionBatch {
    let state = JointState { robot: [1.0, 0.1, 0.5, 0.0, 0.3, 1.0], humans: vec![[1.0, 2.0, -0.5, 0.2, 0.6]; 7] };
    let t = Transition {
        state: state.clone(),
        action: 3,
        reward: 0.5,
        next_state: state,
        terminated: false,
        truncated: false,
        dt: 0.25,
    };
    TransitionBatch {
        worker: "bench".into(),
        policy_version: 1,
        epsilon: 0.1,
        items: (0..64).map(|k| TransitionItem { episode: 0, step: k, transition: t.clone() }).collect(),
    }
}

async fn measure(via_router: bool, logged: bool, seconds: f64) -> anyhow::Result<f64> {
    let listen =
        ZenohArgs { listen: vec!["tcp/127.0.0.1:0".into()], no_multicast_scouting: true, ..ZenohArgs::default() };
    let (router, hub) = if via_router {
        let r = socialstar_runtime::open_session(&ZenohArgs { mode: Some(Mode::Router), ..listen.clone() }).await?;
        let ep = socialstar_runtime::listening_endpoints(&r).await.remove(0);
        (Some(r), ep)
    } else {
        (None, String::new())
    };
    let replay_args = if via_router {
        ZenohArgs { connect: vec![hub.clone()], no_multicast_scouting: true, ..ZenohArgs::default() }
    } else {
        listen.clone()
    };
    let replay_session = socialstar_runtime::open_session(&replay_args).await?;
    let producer_connect =
        if via_router { hub } else { socialstar_runtime::listening_endpoints(&replay_session).await.remove(0) };
    let registry = Registry::new();
    let metrics = ReplayMetrics::register(&registry)?;
    let (trigger, shutdown) = shutdown_channel();
    let log = tempfile::tempdir()?;
    let log_dir = logged.then(|| log.path().join("replay"));
    let settings = ReplaySettings { capacity: 200_000, log_dir, ..ReplaySettings::default() };
    let replay = tokio::spawn(socialstar_replay::run(
        ReplayConfig { run: "bench".into(), id: "replay".into(), settings },
        replay_session,
        metrics.clone(),
        shutdown,
    ));
    let producer = socialstar_runtime::open_session(&ZenohArgs {
        connect: vec![producer_connect],
        no_multicast_scouting: true,
        ..ZenohArgs::default()
    })
    .await?;
    let publisher = socialstar_runtime::reliable_publisher(&producer, keys::transitions("bench", "bench")).await?;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let msg = batch();
    let mut buf = Vec::new();
    let start_count = metrics.inserted.get();
    let started = Instant::now();
    let mut sent = 0u64;
    while started.elapsed().as_secs_f64() < seconds {
        proto::encode_into(&msg, &mut buf);
        publisher.put(buf.clone()).await.map_err(|e| anyhow::anyhow!("{e}"))?;
        sent += 64;
    }
    // Let the replay drain what is in flight, bounded.
    let deadline = Instant::now() + Duration::from_secs(10);
    while metrics.inserted.get() - start_count < sent && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let elapsed = started.elapsed().as_secs_f64();
    let stored = metrics.inserted.get() - start_count;
    trigger.trigger();
    let _ = replay.await;
    drop(router);
    Ok(stored as f64 / elapsed)
}

fn main() -> anyhow::Result<()> {
    let seconds: f64 = std::env::args().filter_map(|a| a.parse().ok()).next().unwrap_or(5.0);
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    for via_router in [false, true] {
        for logged in [false, true] {
            let rate = rt.block_on(measure(via_router, logged, seconds))?;
            let path = if via_router { "through a router" } else { "peer to peer" };
            println!("{path:<18} {:<10} {rate:>10.0} transitions/s", if logged { "logged" } else { "memory" });
        }
    }
    Ok(())
}
