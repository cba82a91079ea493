//! End to end: `socialstar train` with `cluster.learner.algorithm = "ppo"` trains IARL through
//! the in-process cluster (workers in rollout mode publishing segments, the PPO learner
//! broadcasting each new version), and the return rises. A small network on an open world
//! with nobody in it, so that a minute of PPO visibly learns to head for the goal; then the
//! model it wrote runs under `socialstar eval`.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_socialstar");

/// An open 14 m square, the goal 8 m away, 12 s to reach it: a random walk never does.
const SCENARIO: &str = r#"
name = "ppo_open"
time_step = 0.25
time_limit = 12.0
[robot]
start = [0.0, -4.0]
goal = [0.0, 4.0]
radius = 0.3
v_pref = 1.0
kinematics = "holonomic"
[crowd]
model = "orca"
robot_visible = false
observation_noise = 0.0
[crowd.generator]
kind = "circle_crossing"
count = 0
radius = 4.0
spawn_noise = 0.5
human_radius = 0.3
human_v_pref = 1.0
[map]
resolution = 0.1
bounds = [[-7.0, -7.0], [7.0, 7.0]]
"#;

fn config(scenario: &Path) -> String {
    format!(
        r#"
[cluster.learner]
algorithm = "ppo"
checkpoint_every = 5
keep_every = 0
[cluster.worker]
envs = 4
sim_nice = 0
scenario = "{}"
[iarl]
max_env_steps = 20000
max_wall_time_s = 240.0
[iarl.network]
max_humans = 4
self_attention = 16
heads = 2
attention = 8
rnn = 16
hidden = 32
embedding = 8
[iarl.ppo]
learning_rate = 3e-3
envs = 8
steps = 32
epochs = 4
"#,
        scenario.display()
    )
}

/// Runs `socialstar` with `args`, killed after `limit`; returns (success, stdout + stderr).
fn run(args: &[&str], limit: Duration) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let (out, err) = (dir.path().join("out"), dir.path().join("err"));
    let mut child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::from(std::fs::File::create(&out).unwrap()))
        .stderr(Stdio::from(std::fs::File::create(&err).unwrap()))
        .spawn()
        .unwrap();
    let deadline = Instant::now() + limit;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let text = std::fs::read_to_string(&out).unwrap_or_default() + &std::fs::read_to_string(&err).unwrap_or_default();
    (status.is_some_and(|s| s.success()), text)
}

#[test]
fn ppo_through_the_cluster_raises_the_return() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("open.toml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let cfg = dir.path().join("ppo.toml");
    std::fs::write(&cfg, config(&scenario)).unwrap();
    let out = dir.path().join("run");
    let (ok, log) = run(
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--workers",
            "2",
            "--eval-episodes",
            "5",
        ],
        Duration::from_secs(420),
    );
    assert!(ok, "train failed:\n{}", tail(&log));

    // train_log.csv: mean return of the last 100 episodes, logged every 50 episodes.
    let mut rows = csv::Reader::from_path(out.join("train_log.csv")).unwrap();
    let header = rows.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (ret, updates) = (col("mean_return"), col("updates"));
    let rows: Vec<csv::StringRecord> = rows.records().map(Result::unwrap).collect();
    assert!(rows.len() >= 4, "too few log rows: {rows:?}\n{}", tail(&log));
    let value = |r: &csv::StringRecord, c: usize| r[c].parse::<f64>().unwrap();
    let (first, last) = (value(&rows[0], ret), value(rows.last().unwrap(), ret));
    assert!(value(rows.last().unwrap(), updates) >= 10.0, "the learner made too few updates");
    // A random walk loses ~10 (it drifts away from the goal); heading for it earns ~+16.
    assert!(last > first + 5.0 && last > 0.0, "the return did not rise: {first:.2} → {last:.2}\n{}", tail(&log));

    // The model: IARL's record, and it runs as the `iarl` policy.
    let model = out.join("model.safetensors");
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.with_extension("json")).unwrap()).unwrap();
    assert_eq!(record["policy"], "iarl");
    assert!(record["updates"].as_u64().unwrap() >= 10 && record["env_steps"].as_u64().unwrap() >= 5000, "{record}");
    assert!(record["evaluation"]["circle_crossing"]["episodes"].as_u64() == Some(5), "{record}");
    let eval_dir = dir.path().join("eval");
    let (ok, log) = run(
        &[
            "eval",
            "--policy",
            "iarl",
            "--checkpoint",
            model.to_str().unwrap(),
            "--scenario",
            scenario.to_str().unwrap(),
            "--episodes",
            "3",
            "--out",
            eval_dir.to_str().unwrap(),
        ],
        Duration::from_secs(120),
    );
    assert!(ok, "eval failed:\n{}", tail(&log));
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(eval_dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!((metrics["policy"].as_str(), metrics["episodes"].as_u64()), (Some("iarl"), Some(3)));
}

fn tail(log: &str) -> String {
    let lines: Vec<&str> = log.lines().collect();
    lines[lines.len().saturating_sub(40)..].join("\n")
}
