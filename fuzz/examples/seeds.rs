//! Writes the seed corpora of the fuzz targets into `<dir>/<target>/` (fuzz/seeds.sh runs it
//! into fuzz/corpus): valid frames of every message kind, eval requests and replies (a real
//! metrics.json among them), the shipped scenarios and one layout of every family, and the
//! shipped configurations. Generated, so that no binary blob is committed.

use socialstar_proto::{
    encode, encode_eval_reply, EpisodeSummary, EvalReply, JointState, Outcome, PriorityUpdate, SampleReply,
    SampleRequest, StreamDemand, Transition, TransitionBatch, TransitionItem, Weights, WeightsKind,
};
use socialstar_sim::env::{Env, EnvConfig};
use socialstar_sim::eval::{evaluate, Metrics};
use socialstar_sim::families::{Split, Spread, ALL};
use socialstar_sim::policy::AStarFollow;
use socialstar_sim::scenario::{Scenario, SHIPPED};
use std::path::{Path, PathBuf};

fn write(dir: &Path, target: &str, name: &str, bytes: &[u8]) {
    let d = dir.join(target);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    let p = d.join(format!("seed-{name}"));
    std::fs::write(&p, bytes).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
}

fn transition(humans: usize) -> Transition {
    let state =
        JointState { robot: [0.5, -1.0, 0.0, 0.25, 1.0, 4.0], humans: vec![[1.0, 2.0, 0.1, -0.1, 0.3]; humans] };
    Transition {
        state: state.clone(),
        action: 17,
        reward: -0.25,
        next_state: state,
        terminated: false,
        truncated: humans == 0,
        dt: 0.25,
    }
}

fn frames(dir: &Path) {
    let item = |step| TransitionItem { episode: 3, step, transition: transition(3) };
    let batch =
        TransitionBatch { worker: "w1".into(), policy_version: 12, epsilon: 0.1, items: vec![item(0), item(1)] };
    write(dir, "decode", "transitions", &encode(&batch));
    let empty = TransitionBatch { worker: "worker-2".into(), policy_version: 0, epsilon: 1.0, items: Vec::new() };
    write(dir, "decode", "transitions-empty", &encode(&empty));
    let episode = EpisodeSummary {
        worker: "w1".into(),
        episode: 41,
        outcome: Outcome::Success,
        discounted_return: 0.61,
        total_reward: 1.0,
        steps: 52,
        policy_version: 12,
        scenario: "circle_crossing".into(),
        demonstration: false,
    };
    write(dir, "decode", "episode", &encode(&episode));
    for (name, kind) in
        [("policy", WeightsKind::Policy), ("target", WeightsKind::Target), ("average", WeightsKind::Average)]
    {
        let bytes: Vec<u8> = (0..96u8).map(|b| b.wrapping_mul(37)).collect();
        write(dir, "decode", &format!("weights-{name}"), &encode(&Weights::new(kind, 7, 70, 700, bytes).in_epoch(2)));
    }
    write(dir, "decode", "sample-request", &encode(&SampleRequest { n: 64 }));
    let plain = SampleReply {
        transitions: vec![transition(2), transition(0)],
        policy_versions: vec![3, 4],
        inserted_total: 900,
        ids: Vec::new(),
        weights: Vec::new(),
    };
    write(dir, "decode", "sample-reply", &encode(&plain));
    let prioritized = SampleReply { ids: vec![5, 9], weights: vec![0.5, 1.0], ..plain };
    write(dir, "decode", "sample-reply-prioritized", &encode(&prioritized));
    let priorities = PriorityUpdate { ids: vec![5, 9, 300], priorities: vec![0.25, 2.0, 1e3] };
    write(dir, "decode", "priorities", &encode(&priorities));
    let demand = StreamDemand { learner: "learner".into(), n: 256, wanted_total: 4096 };
    write(dir, "decode", "demand", &encode(&demand));
}

fn eval_json(dir: &Path) {
    let requests = [
        ("request", r#"{"scenario": "paper_s3", "policy": "social-astar", "episodes": 20, "seed": 7}"#.to_owned()),
        (
            "request-checkpoint",
            r#"{"scenario": "circle_crossing", "policy": "social-astar", "checkpoint": "runs/x/latest"}"#.to_owned(),
        ),
        (
            "request-version",
            r#"{"scenario": "paper_s1", "policy": "orca", "episodes": 1000, "weights_version": 18020}"#.to_owned(),
        ),
        (
            "request-inline",
            serde_json::json!({"scenario_toml": SHIPPED[0].1, "policy": "astar-follow", "episodes": 2}).to_string(),
        ),
    ];
    for (name, text) in requests {
        write(dir, "eval_json", name, text.as_bytes());
    }
    // A real metrics.json: two episodes of the A* follower on circle_crossing.
    let scenario = Scenario::load("circle_crossing").unwrap_or_else(|e| panic!("{e}"));
    let name = scenario.spec.name.clone();
    let mut env = Env::new(scenario, EnvConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let records = evaluate(&mut env, &mut AStarFollow, 2, 0, 0).unwrap_or_else(|e| panic!("{e}"));
    let metrics = Metrics::summarize(&name, "astar-follow", 0, &records);
    let pretty = serde_json::to_string_pretty(&metrics).unwrap_or_else(|e| panic!("{e}")) + "\n";
    write(dir, "eval_json", "metrics-pretty", pretty.as_bytes());
    write(dir, "eval_json", "reply-metrics", &encode_eval_reply(&EvalReply::Ok(metrics)));
    write(dir, "eval_json", "reply-error", &encode_eval_reply(&EvalReply::error("busy: 2 queries in flight")));
}

fn scenarios(dir: &Path) {
    for (name, text) in SHIPPED {
        write(dir, "scenario", name, text.as_bytes());
    }
    for family in ALL {
        let s = family.scenario(Split::Test, 0, Spread::Wide).unwrap_or_else(|e| panic!("{}: {e}", family.name()));
        let text = toml::to_string(&s.spec).unwrap_or_else(|e| panic!("{}: {e}", family.name()));
        write(dir, "scenario", &format!("family-{}", family.name()), text.as_bytes());
    }
}

fn configs(dir: &Path, root: &Path) {
    for name in ["default", "paper", "sarl_star"] {
        let p = root.join(format!("configs/{name}.toml"));
        let text = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        write(dir, "config", name, &text);
    }
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = std::env::args().nth(1).map_or_else(|| root.join("fuzz/corpus"), PathBuf::from);
    frames(&dir);
    eval_json(&dir);
    scenarios(&dir);
    configs(&dir, &root);
    println!("seeds written under {}", dir.display());
}
