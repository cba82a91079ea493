//! The PPO learner (`cluster.learner.algorithm = "ppo"`, IARL): rollout segments in, policy
//! weights out.
//!
//! It publishes version v of the policy, gathers `iarl.ppo.envs` segments acted by exactly
//! (epoch, v) from any workers, runs PPO's epochs on them, and publishes v + 1. A segment of
//! any other version is stale: dropped and counted (`socialstar_learner_stale_segments_total`),
//! as is a segment that does not fit the network (`socialstar_rejected_messages_total`).
//! Checkpoints (IARL's record beside the weights) go to `checkpoint_dir/latest.safetensors`
//! every `checkpoint_every` updates and at shutdown, and a copy is kept every `keep_every`;
//! a restart resumes from the latest one's weights and update count in a new epoch (Adam's
//! moments start afresh).

use crate::{LearnerConfig, LearnerMetrics};
use anyhow::{Context, Result};
use socialstar_agent::checkpoint as common;
use socialstar_agent::iarl::checkpoint::{self, IarlRecord};
use socialstar_agent::iarl::net::IarlNet;
use socialstar_agent::iarl::ppo::{Ppo, Segment};
use socialstar_agent::iarl::wire;
use socialstar_proto::{self as proto, keys, RolloutSegment, Weights, WeightsKind};
use socialstar_runtime::ShutdownListener;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::{Session, Wait};

/// Runs the PPO learner until `shutdown` fires or `max_updates` are done.
pub(crate) async fn run(
    cfg: LearnerConfig,
    session: Session,
    metrics: LearnerMetrics,
    mut shutdown: ShutdownListener,
) -> Result<()> {
    cfg.iarl.validate().map_err(|m| anyhow::anyhow!("[iarl]: {m}"))?;
    let policy_pub = socialstar_runtime::reliable_publisher(&session, keys::weights_policy(&cfg.run)).await?;
    let _token = session
        .liveliness()
        .declare_token(keys::alive(&cfg.run, "learner", &cfg.id))
        .await
        .map_err(|e| anyhow::anyhow!("declaring the liveliness token: {e}"))?;
    // Room for a few rounds of segments; beyond it the newest are dropped and counted, so a
    // flood of segments cannot grow memory.
    let (tx, rx) = tokio::sync::mpsc::channel::<RolloutSegment>(4 * cfg.iarl.ppo.envs);
    let rejected = metrics.rejected.clone();
    let _rollouts = session
        .declare_subscriber(keys::rollouts_all(&cfg.run))
        .callback(move |sample| match proto::decode::<RolloutSegment>(&sample.payload().to_bytes()) {
            Ok(seg) => {
                if tx.try_send(seg).is_err() {
                    rejected.with_label_values(&["rollouts", "overflow"]).inc();
                }
            }
            Err(e) => rejected.with_label_values(&["rollouts", e.reason()]).inc(),
        })
        .await
        .map_err(|e| anyhow::anyhow!("declaring the rollouts subscriber: {e}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let updater = tokio::task::spawn_blocking(move || {
        train_loop(&cfg, rx, &stop2, &metrics, &mut |bytes| {
            policy_pub.put(bytes.to_vec()).wait().map_err(|e| anyhow::anyhow!("publishing weights: {e}"))
        })
    });
    tokio::pin!(updater);
    let result = tokio::select! {
        r = &mut updater => r,
        _ = shutdown.wait() => {
            stop.store(true, Ordering::Relaxed);
            updater.await
        }
    };
    result.context("the update thread panicked")?
}

fn train_loop(
    cfg: &LearnerConfig,
    mut rx: tokio::sync::mpsc::Receiver<RolloutSegment>,
    stop: &AtomicBool,
    metrics: &LearnerMetrics,
    publish: &mut dyn FnMut(&[u8]) -> Result<()>,
) -> Result<()> {
    let (iarl, s) = (&cfg.iarl, &cfg.settings);
    let device = socialstar_agent::Device::Cpu;
    let latest = common::latest(&s.checkpoint_dir);
    let (net, mut updates, mut env_steps) = if latest.is_file() {
        let (net, record) = checkpoint::load(&latest, &device)
            .with_context(|| format!("resuming from {} (delete it to start afresh)", latest.display()))?;
        anyhow::ensure!(
            record.network == iarl.network,
            "{} holds an IARL network of other widths than [iarl.network]",
            latest.display()
        );
        (net, record.updates, record.env_steps)
    } else {
        (IarlNet::new(&iarl.network, &device)?, 0, 0)
    };
    let mut ppo = Ppo::new(net, iarl.ppo.clone(), iarl.seed ^ updates, &device)?;
    let epoch = proto::unix_ns_now() / 1_000_000;
    tracing::info!(epoch, updates, "PPO learner epoch");
    metrics.epoch.set(epoch as i64);
    let started = Instant::now();
    let mut buf = Vec::new();
    let mut send = |ppo: &Ppo, updates: u64, env_steps: u64, buf: &mut Vec<u8>| -> Result<()> {
        let bytes = common::vars_to_bytes(ppo.net.vars())?;
        let weights = Weights::new(WeightsKind::Policy, updates, updates, env_steps, bytes).in_epoch(epoch);
        proto::encode_into(&weights, buf);
        publish(buf)?;
        metrics.weights_version.set(updates as i64);
        Ok(())
    };
    let save = |ppo: &Ppo, updates: u64, env_steps: u64| -> Result<()> {
        let record = IarlRecord {
            policy: "iarl".into(),
            network: iarl.network.clone(),
            ppo: iarl.ppo.clone(),
            git_commit: cfg.git_commit.clone(),
            config: serde_json::json!({ "env": cfg.env, "iarl": iarl, "learner": s }),
            seed: iarl.seed,
            env_steps,
            episodes: 0,
            updates,
            wall_time_s: started.elapsed().as_secs_f64(),
            evaluation: serde_json::Value::Null,
            weights_crc32: None,
        };
        checkpoint::save(&latest, &ppo.net, &record)?;
        if s.keep_every > 0 && updates % s.keep_every == 0 {
            let kept = common::kept_dir(&s.checkpoint_dir);
            crate::keep(&latest, &kept, updates)?;
            if s.keep_limit > 0 {
                // Losing an old copy is no reason to stop training.
                if let Err(e) = crate::prune_kept(&kept, s.keep_limit) {
                    tracing::warn!(dir = %kept.display(), error = %format!("{e:#}"), "cannot prune kept checkpoints");
                }
            }
        }
        Ok(())
    };
    // Version v is the policy after v updates; the workers act with the newest they hold.
    send(&ppo, updates, env_steps, &mut buf)?;
    let mut last_broadcast = Instant::now();
    let mut pending: Vec<Segment> = Vec::with_capacity(iarl.ppo.envs);
    while !stop.load(Ordering::Relaxed) && (s.max_updates == 0 || updates < s.max_updates) {
        metrics.heartbeat.beat();
        let msg = match rx.try_recv() {
            Ok(m) => m,
            Err(tokio::sync::mpsc::error::TryRecvError::Empty) => {
                // Nothing yet: repeat the current weights now and then, so that a worker that
                // joined late (or missed them) gets a policy to act with.
                if last_broadcast.elapsed() > Duration::from_secs(2) {
                    send(&ppo, updates, env_steps, &mut buf)?;
                    last_broadcast = Instant::now();
                }
                std::thread::sleep(Duration::from_millis(s.poll_ms));
                continue;
            }
            Err(tokio::sync::mpsc::error::TryRecvError::Disconnected) => break,
        };
        if (msg.epoch, msg.policy_version) != (epoch, updates) {
            metrics.stale_segments.inc();
            continue;
        }
        match wire::from_wire(&msg, &iarl.network) {
            Ok(seg) => pending.push(seg),
            Err(e) => {
                let count = metrics.rejected.with_label_values(&["rollouts", "invalid"]);
                count.inc();
                if count.get().is_power_of_two() {
                    tracing::warn!(worker = %msg.worker, error = %e, "dropping a rollout segment");
                }
                continue;
            }
        }
        metrics.segments.inc();
        if pending.len() < iarl.ppo.envs {
            continue;
        }
        let t0 = Instant::now();
        // An update takes seconds: beat per minibatch, so /healthz sees it working.
        let stats = ppo.update_observed(&pending, &mut || metrics.heartbeat.beat())?;
        metrics.ppo_update_seconds.observe(t0.elapsed().as_secs_f64());
        env_steps += stats.samples as u64;
        pending.clear();
        updates += 1;
        metrics.updates.inc();
        metrics.loss.set(stats.policy_loss + iarl.ppo.value_coef * stats.value_loss);
        metrics.ppo_policy_loss.set(stats.policy_loss);
        metrics.ppo_value_loss.set(stats.value_loss);
        metrics.ppo_entropy.set(stats.entropy);
        metrics.ppo_approx_kl.set(stats.approx_kl);
        metrics.ppo_clip_fraction.set(stats.clip_fraction);
        send(&ppo, updates, env_steps, &mut buf)?;
        last_broadcast = Instant::now();
        if s.checkpoint_every > 0 && updates % s.checkpoint_every == 0 {
            save(&ppo, updates, env_steps)?;
        }
    }
    save(&ppo, updates, env_steps)?;
    tracing::info!(updates, env_steps, "PPO learner stopped");
    Ok(())
}
