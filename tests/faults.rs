//! Fault test of the training cluster: router, replay (with its durable log), learner,
//! evaluator and two workers as separate `socialstar` processes on loopback, each killed with
//! SIGKILL in turn while the cluster trains, then restarted with the same flags:
//!
//! 1. the replay: it reads back at least every transition it had counted (0 lost), and the
//!    workers' stream goes on into the new process;
//! 2. the learner: it resumes from its state (its weights version does not go back to 0), in a
//!    new run epoch that the workers follow although its versions are lower than before;
//! 3. a worker: it comes back and publishes, the other one never stopped;
//! 4. the evaluator: it comes back and answers a query;
//! 5. the router, restarted on the same port: everyone reconnects and training goes on;
//! 6. the replay once more, at the end: the final count of transitions acknowledged and then
//!    lost is 0.
//!
//! Every other service stays up through each kill.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

mod common;
use common::{metric_sum, wait_for, write_config_with, Procs};

const RUN: &str = "faults";
const OVERALL: Duration = Duration::from_secs(420);
const STEP: Duration = Duration::from_secs(90);

/// What differs from the end-to-end tests' configuration: a replay that logs and never
/// overwrites within the test, and frequent learner checkpoints.
fn config_extra(log_dir: &str) -> String {
    format!(
        "\n[agent.dqn]\nreplay_capacity = 200000\n[cluster.replay]\nlog_dir = \"{log_dir}\"\n\
         [cluster.learner]\ncheckpoint_every = 200\nkeep_every = 0\n"
    )
}

struct Cluster {
    procs: Procs,
    /// Each service's process index and /metrics address.
    running: BTreeMap<&'static str, (usize, SocketAddr)>,
    args: BTreeMap<&'static str, Vec<String>>,
    dir: std::path::PathBuf,
    deadline: Instant,
}

impl Cluster {
    fn start(&mut self, name: &'static str) {
        let end = (Instant::now() + STEP).min(self.deadline);
        let (i, ready) = self.procs.spawn_ready(name, &self.args[name], &self.dir, end);
        self.running.insert(name, (i, ready.metrics.expect("--metrics was given")));
    }

    fn kill(&mut self, name: &'static str) {
        let (i, _) = self.running[name];
        self.procs.kill(i);
        eprintln!("[faults] killed {name} with SIGKILL");
    }

    fn get(&self, name: &str, metric: &str) -> Option<f64> {
        metric_sum(self.running[name].1, metric)
    }

    fn wait(&self, step: &str, f: impl FnMut() -> Option<()>) {
        wait_for(step, STEP, self.deadline, f);
    }
}

#[test]
fn every_service_killed_in_turn_comes_back_and_no_acknowledged_transition_is_lost() {
    let t0 = Instant::now();
    let tmp = tempfile::tempdir().unwrap();
    let cfg_path = tmp.path().join("faults.toml");
    let log_dir = tmp.path().join("replay-log");
    write_config_with(&cfg_path, &config_extra(log_dir.to_str().unwrap()));
    let cfg = cfg_path.to_str().unwrap().to_string();
    let ckpt = tmp.path().join("ckpt");
    let ckpt_s = ckpt.to_str().unwrap().to_string();

    let mut cluster = Cluster {
        procs: Procs::default(),
        running: BTreeMap::new(),
        args: BTreeMap::new(),
        dir: tmp.path().to_path_buf(),
        deadline: t0 + OVERALL,
    };
    let router_args =
        ["router", "--run", RUN, "--listen", "tcp/127.0.0.1:0", "--metrics", "127.0.0.1:0"].map(String::from);
    cluster.args.insert("router", router_args.to_vec());
    let end = (Instant::now() + STEP).min(cluster.deadline);
    let (i, router) = cluster.procs.spawn_ready("router", &router_args, tmp.path(), end);
    let endpoint = router.endpoint("tcp").expect("the router listens on loopback TCP");
    cluster.running.insert("router", (i, router.metrics.unwrap()));
    // Restarted, the router must come back where the others look for it.
    cluster.args.insert(
        "router",
        ["router", "--run", RUN, "--listen", endpoint.as_str(), "--metrics", "127.0.0.1:0"].map(String::from).to_vec(),
    );
    // Clients of the router, as deployed (deploy/launch.sh, compose): all traffic passes it.
    let common = [
        "--connect",
        endpoint.as_str(),
        "--mode",
        "client",
        "--run",
        RUN,
        "--metrics",
        "127.0.0.1:0",
        "--config",
        cfg.as_str(),
    ];
    let with = |extra: &[&str]| -> Vec<String> { extra.iter().chain(common.iter()).map(|s| s.to_string()).collect() };
    cluster.args.insert("replay", with(&["replay", "--id", "replay"]));
    cluster.args.insert("learner", with(&["learner", "--id", "learner", "--checkpoint-dir", &ckpt_s]));
    cluster.args.insert("evaluator", with(&["evaluator", "--id", "evaluator"]));
    cluster.args.insert("w1", with(&["worker", "--id", "w1"]));
    cluster.args.insert("w2", with(&["worker", "--id", "w2"]));
    for name in ["replay", "learner", "evaluator", "w1", "w2"] {
        cluster.start(name);
    }
    eprintln!("[faults] cluster up in {:.1} s", t0.elapsed().as_secs_f64());
    let published = |c: &Cluster, w: &str| c.get(w, "socialstar_worker_transitions_published_total");
    let learner_state = ckpt.join("learner.state");
    cluster.wait("0. training: the learner has checkpointed its state", || {
        (learner_state.is_file() && cluster.get("learner", "socialstar_learner_weights_version")? >= 10.0).then_some(())
    });

    // --- 1. the replay
    kill_replay_and_count(&mut cluster, "1");
    let before = (published(&cluster, "w1").unwrap(), published(&cluster, "w2").unwrap());
    cluster.wait("1c. the workers' transitions reach the new replay", || {
        let w1_on = published(&cluster, "w1")? > before.0;
        (w1_on && cluster.get("replay", "socialstar_replay_inserted_total")? > 0.0).then_some(())
    });
    cluster.procs.assert_alive("1");

    // --- 2. the learner
    let old_epoch = cluster.get("w1", "socialstar_worker_weights_epoch").unwrap();
    let worker_version = cluster.get("w1", "socialstar_worker_weights_version").unwrap();
    cluster.kill("learner");
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ckpt.join("latest.json")).unwrap()).unwrap();
    let checkpointed = record["updates"].as_u64().expect("the record counts updates");
    // The workers stay up (their throttle holds them until updates come again).
    std::thread::sleep(Duration::from_secs(1));
    cluster.procs.assert_alive("2a. the learner is down");
    cluster.start("learner");
    let resumed_version = cluster.get("learner", "socialstar_learner_weights_version").unwrap();
    let publish_every = 5.0; // tests/common OVERRIDES
    assert!(
        resumed_version >= (checkpointed as f64 / publish_every).floor(),
        "the learner resumed at version {resumed_version}, its state was at {checkpointed} updates"
    );
    let new_epoch = cluster.get("learner", "socialstar_learner_epoch").unwrap();
    assert!(new_epoch > old_epoch, "epoch {new_epoch} after {old_epoch}");
    cluster.wait("2b. the workers follow the restarted learner", || {
        let epoch = cluster.get("w1", "socialstar_worker_weights_epoch")?;
        let updates = cluster.get("learner", "socialstar_learner_updates_total")?;
        (epoch == new_epoch && updates > 0.0).then_some(())
    });
    eprintln!(
        "[faults] learner: killed with workers at version {worker_version}; resumed at {resumed_version} \
         ({checkpointed} updates checkpointed), epoch {old_epoch} -> {new_epoch}"
    );
    cluster.procs.assert_alive("2");

    // --- 2c. a stalled learner (SIGSTOP: the slowest there is): the workers' throttle holds
    // them, and nobody's memory grows while it lasts
    let (learner, _) = cluster.running["learner"];
    let rss = |c: &Cluster| -> Vec<u64> {
        ["replay", "w1", "w2"].iter().map(|s| c.procs.rss_kib(c.running[*s].0).unwrap_or(0)).collect()
    };
    cluster.procs.signal(learner, "STOP");
    std::thread::sleep(Duration::from_secs(4));
    let (steps, memory) = (cluster.get("w1", "socialstar_worker_env_steps_total").unwrap(), rss(&cluster));
    std::thread::sleep(Duration::from_secs(6));
    let (steps_after, memory_after) = (cluster.get("w1", "socialstar_worker_env_steps_total").unwrap(), rss(&cluster));
    cluster.procs.signal(learner, "CONT");
    eprintln!(
        "[faults] stalled learner: w1 stepped {} in 6 s; RSS KiB {memory:?} -> {memory_after:?}",
        steps_after - steps
    );
    // A free-running worker takes thousands of steps in 6 s; the throttle allows it the steps
    // of the updates the learner made before it stopped.
    assert!(steps_after - steps < 200.0, "the workers ran on without the learner: {} steps", steps_after - steps);
    for (before, after) in memory.iter().zip(&memory_after) {
        assert!(
            *after < before + before / 10 + 4096,
            "memory grew while the learner was stalled: {memory:?} -> {memory_after:?}"
        );
    }
    let updates = cluster.get("learner", "socialstar_learner_updates_total").unwrap();
    cluster.wait("2d. the learner goes on after the stall", || {
        (cluster.get("learner", "socialstar_learner_updates_total")? > updates).then_some(())
    });

    // --- 3. a worker
    cluster.kill("w2");
    let w1_before = published(&cluster, "w1").unwrap();
    cluster.start("w2");
    cluster.wait("3. the restarted worker publishes, the other never stopped", || {
        (published(&cluster, "w2")? > 0.0 && published(&cluster, "w1")? > w1_before).then_some(())
    });
    cluster.procs.assert_alive("3");

    // --- 4. the evaluator
    cluster.kill("evaluator");
    cluster.start("evaluator");
    let (ok, out, err) = common::query(&endpoint, RUN, "60", &[], "social-astar");
    assert!(ok, "the restarted evaluator did not answer: {out} {err}");
    cluster.procs.assert_alive("4");

    // --- 5. the router, on the same port
    cluster.kill("router");
    std::thread::sleep(Duration::from_secs(1));
    cluster.start("router");
    let inserted = cluster.get("replay", "socialstar_replay_inserted_total").unwrap();
    let updates = cluster.get("learner", "socialstar_learner_updates_total").unwrap();
    cluster.wait("5. everyone reconnects: transitions and updates go on", || {
        let alive = cluster.get("router", "socialstar_workers_alive")?;
        let more = cluster.get("replay", "socialstar_replay_inserted_total")? > inserted + 100.0;
        let learning = cluster.get("learner", "socialstar_learner_updates_total")? > updates;
        (alive == 2.0 && more && learning).then_some(())
    });
    cluster.procs.assert_alive("5");

    // --- 6. the replay once more: the final count
    let acknowledged = kill_replay_and_count(&mut cluster, "6");
    cluster.procs.assert_alive("6");
    eprintln!(
        "[faults] done in {:.1} s: {acknowledged} transitions acknowledged by the replay, 0 lost",
        t0.elapsed().as_secs_f64()
    );
}

/// Kills the replay right after reading how many transitions it has acknowledged (its run's
/// insert position, `socialstar_replay_position`) and holds, restarts it, and checks that it
/// comes back at least there: every transition acknowledged, and more that arrived between the
/// reading and the kill, with as many held (a full ring stays full). Returns its position.
fn kill_replay_and_count(cluster: &mut Cluster, step: &str) -> f64 {
    let counts = |c: &Cluster| -> Option<(f64, f64)> {
        Some((c.get("replay", "socialstar_replay_position")?, c.get("replay", "socialstar_replay_size")?))
    };
    let (acknowledged, held) = counts(cluster).expect("the replay answers");
    assert!(acknowledged > 0.0, "step {step}: nothing to lose yet");
    cluster.kill("replay");
    cluster.start("replay");
    // /metrics is up before the log is read: wait for the counts (a replay that read nothing
    // back stays at 0, and the step fails below).
    let (mut position, mut holds) = (0.0, 0.0);
    let end = Instant::now() + Duration::from_secs(20);
    while Instant::now() < end {
        (position, holds) = counts(cluster).unwrap_or((0.0, 0.0));
        if position >= acknowledged && holds >= held {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let restored = cluster.get("replay", "socialstar_replay_restored").unwrap_or(0.0);
    let lost = (acknowledged - position).max(held - holds).max(0.0);
    eprintln!(
        "[faults] step {step}: the replay had acknowledged {acknowledged} and held {held}; restarted, it read \
         {restored} back: position {position}, holding {holds}: {lost} lost"
    );
    assert_eq!(lost, 0.0, "step {step}: acknowledged transitions were lost");
    position
}
