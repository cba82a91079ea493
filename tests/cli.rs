//! End-to-end tests of the `socialstar` binary: the eval command's outputs and its errors.

use std::path::Path;
use std::process::{Command, Output};

fn socialstar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_socialstar")).args(args).output().expect("run socialstar")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

#[test]
fn eval_writes_every_metrics_key_and_a_picture() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s4");
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenarios/paper_s4.toml");
    let o = socialstar(&[
        "eval",
        "--scenario",
        scenario,
        "--policy",
        "astar-follow",
        "--episodes",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    for key in [
        "scenario",
        "policy",
        "episodes",
        "seed",
        "success_rate",
        "collision_rate",
        "timeout_rate",
        "nav_time_s",
        "path_length_m",
        "min_distance_m",
        "min_center_distance_m",
        "discomfort_frequency",
        "discounted_return",
        "per_episode",
    ] {
        assert!(m.get(key).is_some(), "metrics.json lacks `{key}`");
    }
    assert_eq!(m["scenario"], "paper_s4");
    assert_eq!(m["episodes"], 5);
    let rates = ["success_rate", "collision_rate", "timeout_rate"].map(|k| m[k].as_f64().unwrap());
    assert!((rates.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    let per = m["per_episode"].as_array().unwrap();
    assert_eq!(per.len(), 5);
    for (i, e) in per.iter().enumerate() {
        assert_eq!(e["seed"], i as u64);
        for key in ["outcome", "nav_time_s", "path_length_m", "min_distance_m", "steps"] {
            assert!(e.get(key).is_some(), "per_episode lacks `{key}`");
        }
        // A figure with no defined value is null, never a made-up 0.
        if e["outcome"] != "success" {
            assert!(e["nav_time_s"].is_null());
        }
    }
    let svg = std::fs::read_to_string(out.join("trajectories.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("goal") && svg.contains("seed 0"));
}

#[test]
fn a_shipped_scenario_name_works_from_any_directory() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_socialstar"))
        .current_dir(dir.path())
        .args(["eval", "--scenario", "circle_crossing", "--policy", "orca", "--episodes", "2", "--out", "here"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(Path::new(&dir.path().join("here/metrics.json")).is_file());
}

#[test]
fn bad_input_is_refused_with_a_message_that_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--scenario".into(), "no_such.toml".into(), "--policy".into(), "orca".into()], "no_such.toml"),
        (
            vec!["--scenario".into(), "paper_s1".into(), "--policy".into(), "teleport".into()],
            "unknown policy `teleport`",
        ),
        (
            vec![
                "--scenario".into(),
                "paper_s1".into(),
                "--policy".into(),
                "iarl".into(),
                "--checkpoint".into(),
                dir.path().join("none.safetensors").display().to_string(),
            ],
            "none.json",
        ),
        (
            vec![
                "--scenario".into(),
                "paper_s1".into(),
                "--policy".into(),
                "orca".into(),
                "--checkpoint".into(),
                "x.safetensors".into(),
            ],
            "takes no checkpoint",
        ),
        (
            vec![
                "--scenario".into(),
                "paper_s1".into(),
                "--policy".into(),
                "social-astar".into(),
                "--checkpoint".into(),
                "missing.safetensors".into(),
            ],
            "missing",
        ),
    ];
    for (args, expected) in cases {
        let mut full = vec!["eval".to_string()];
        full.extend(args);
        full.extend(["--out".to_string(), dir.path().join("o").display().to_string()]);
        let refs: Vec<&str> = full.iter().map(|s| s.as_str()).collect();
        let o = socialstar(&refs);
        assert!(!o.status.success(), "{full:?} should fail");
        assert!(stderr(&o).contains(expected), "{full:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    }
    // A scenario file with an unknown key: the file and the key are named.
    let bad = dir.path().join("bad.toml");
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/scenarios/paper_s1.toml")).unwrap();
    std::fs::write(&bad, text.replace("time_limit", "time_limimt")).unwrap();
    let o = socialstar(&["eval", "--scenario", bad.to_str().unwrap(), "--policy", "orca"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("bad.toml") && e.contains("time_limimt"), "{e}");
    // A config file with an unknown key.
    let cfg = dir.path().join("cfg.toml");
    std::fs::write(&cfg, "[env]\nlookahed = 2.0\n").unwrap();
    let o = socialstar(&["eval", "--scenario", "paper_s1", "--policy", "orca", "--config", cfg.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("cfg.toml") && stderr(&o).contains("lookahed"), "{}", stderr(&o));
}

#[test]
fn the_shipped_model_is_used_without_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s4");
    let o = socialstar(&[
        "eval",
        "--scenario",
        "paper_s4",
        "--policy",
        "social-astar",
        "--episodes",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["policy"], "social-astar");
    assert_eq!(m["success_rate"], 1.0, "the shipped model passes the wall of scenario 4: {m}");
}

/// SARL*'s fair budget (issue 5): the environment steps of the whole run that made the shipped
/// Social A* model, which is the last row of its training log. Re-shipping either must keep them
/// equal.
#[test]
fn sarl_star_trains_on_the_shipped_social_astar_runs_budget() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let log = socialstar_report::train_log::read(&root.join("configs/models/social-astar.train_log.csv")).unwrap();
    let run_steps = log.last().unwrap().env_steps;
    let cfg: toml::Value =
        toml::from_str(&std::fs::read_to_string(root.join("configs/sarl_star.toml")).unwrap()).unwrap();
    let budget = cfg["agent"]["train"]["max_env_steps"].as_integer().unwrap();
    assert_eq!(budget as u64, run_steps);
}

/// The README's main command, the whole cluster in one process, for a few seconds: it keeps
/// checkpoints, validates every one of them (on one thread per core) and the last, reports each
/// in file order, and writes the chosen model, the log, Fig. 4 and the final evaluation.
#[test]
fn train_runs_the_cluster_and_chooses_a_kept_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("quick.toml");
    let default = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/default.toml")).unwrap();
    // Small validation set and frequent kept checkpoints, so a 20-second run has several.
    let quick = default
        .replace("validation_scenarios = 80", "validation_scenarios = 4")
        .replace("validation_episodes = 50", "validation_episodes = 3")
        .replace("warmup = 1000", "warmup = 200");
    assert_ne!(quick, default, "configs/default.toml changed: update this test's replacements");
    std::fs::write(&config, format!("{quick}\n[cluster.learner]\nkeep_every = 500\n")).unwrap();
    let out = dir.path().join("run");
    let o = socialstar(&[
        "train",
        "--config",
        config.to_str().unwrap(),
        "--max-minutes",
        "0.33",
        "--eval-episodes",
        "5",
        "--workers",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let validated: Vec<&str> = err.lines().filter(|l| l.starts_with("validation ")).collect();
    assert!(validated.len() >= 3, "expected ≥ 2 kept checkpoints and the last one validated:\n{err}");
    assert!(validated.last().unwrap().contains("latest.safetensors"), "{err}");
    let kept: Vec<&str> = validated.iter().filter(|l| l.contains("/kept/")).copied().collect();
    let mut sorted = kept.clone();
    sorted.sort();
    assert_eq!(kept, sorted, "validation lines out of file order");
    // The best few are confirmed on fresh rounds, and the choice is one of them.
    let confirmed: Vec<&str> = err.lines().filter(|l| l.starts_with("confirmation ")).collect();
    assert_eq!(confirmed.len(), validated.len().min(4), "{err}");
    let chosen = err.lines().find_map(|l| l.strip_prefix("evaluating ")).and_then(|l| l.split(' ').next());
    let chosen = chosen.unwrap_or_else(|| panic!("no `evaluating` line:\n{err}"));
    assert!(confirmed.iter().any(|l| l.contains(chosen)), "{chosen} was not a finalist:\n{err}");
    for f in ["model.safetensors", "model.json", "train_log.csv", "reward_curve.svg", "eval/metrics.json"] {
        assert!(out.join(f).is_file(), "{f} missing:\n{err}");
    }
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap()).unwrap();
    assert_eq!(record["evaluation"]["circle_crossing"]["episodes"], 5);
    // Validation (4 procedural + 3 episodes of each named scenario) and the confirmation rounds
    // of the same.
    let train = &record["config"]["agent"]["train"];
    let named = train["validation_named"].as_array().unwrap().len() as u64;
    let rounds = 1 + train["confirm_rounds"].as_u64().unwrap();
    assert_eq!(record["evaluation"]["validation"]["episodes"], rounds * (4 + named * 3), "{record}");
}
