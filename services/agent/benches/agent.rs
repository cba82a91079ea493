//! Agent benchmarks on one core, 7 pedestrians: the lookahead decision over the action set and
//! a learner update at batch 64. Run with `cargo bench -p socialstar-agent --bench agent`.

use candle_core::Device;
use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use socialstar_agent::actions::{ActionConfig, ActionSet};
use socialstar_agent::dqn::{DqnConfig, Learner, Network};
use socialstar_agent::lookahead::Lookahead;
use socialstar_agent::model::NetworkConfig;
use socialstar_agent::policy::ValuePolicy;
use socialstar_agent::replay::{ReplayMemory, Transition, TransitionBatch};
use socialstar_sim::env::{Env, EnvConfig, JointState};
use socialstar_sim::policy::{AStarFollow, Policy};
use socialstar_sim::robot::Action;
use socialstar_sim::scenario::{Kinematics, Scenario, ScenarioLimits};
use std::hint::black_box;

fn env(kinematics: &str) -> Env {
    let text = format!(
        "name = \"bench\"\ntime_limit = 1000.0\n[robot]\nstart = [0.0, -4.0]\ngoal = [0.0, 4.0]\nkinematics = \"{kinematics}\"\n\
         [crowd]\nobservation_noise = 0.05\n[crowd.generator]\nkind = \"circle_crossing\"\ncount = 7\nradius = 4.0\n\
         [[obstacles]]\nkind = \"segment\"\nfrom = [-1.5, 2.5]\nto = [1.5, 2.5]\nthickness = 0.2\n\
         [map]\nbounds = [[-7.0, -7.0], [7.0, 7.0]]\n"
    );
    let mut env =
        Env::new(Scenario::from_toml(&text, "bench", ScenarioLimits::default()).unwrap(), EnvConfig::default())
            .unwrap();
    env.reset(1).unwrap();
    for _ in 0..6 {
        let a = AStarFollow.act(env.observation(), env.world());
        env.step(a);
    }
    env
}

fn decision(c: &mut Criterion) {
    let mut group = c.benchmark_group("decision_7_humans");
    for (kin, kinematics) in [("holonomic", Kinematics::Holonomic), ("unicycle", Kinematics::Unicycle)] {
        let env = env(kin);
        let net = Network::new(&NetworkConfig::default(), &Device::Cpu, 0).unwrap();
        let mut policy = ValuePolicy::from_network("bench", &net, ActionConfig::default(), 7, 0.01).unwrap();
        let n_actions = ActionSet::new(kinematics, &ActionConfig::default()).len();
        group.bench_function(format!("{kin}_{n_actions}_actions"), |b| {
            b.iter(|| black_box(policy.select(env.observation(), env.world())))
        });
        let set = ActionSet::new(kinematics, &ActionConfig::default());
        let mut la = Lookahead::new(7);
        group.bench_function(format!("{kin}_expand_only"), |b| {
            b.iter(|| la.expand(env.observation(), env.world(), &set))
        });
    }
    group.finish();
}

fn update(c: &mut Criterion) {
    let mut env = env("unicycle");
    let mut replay = ReplayMemory::new(10_000, 7);
    let (mut js, mut next) = (JointState::default(), JointState::default());
    for k in 0..2000 {
        env.observation().joint_state(7, &mut js);
        let s = env.step(Action::Rot { v: 0.5, rotation: if k % 20 < 10 { 0.1 } else { -0.1 } });
        env.observation().joint_state(7, &mut next);
        let t = Transition {
            state: js.clone(),
            action: 0,
            reward: s.reward as f32,
            next_state: next.clone(),
            terminated: s.terminated,
            truncated: s.truncated,
            dt: 0.25,
        };
        replay.push(&t, 0.99, true);
        if s.terminated || s.truncated {
            env.reset(k).unwrap();
        }
    }
    let mut learner = Learner::new(&NetworkConfig::default(), DqnConfig::default(), &Device::Cpu, 0).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut batch = TransitionBatch::new(7);
    replay.sample(64, &mut rng, &mut batch);
    c.bench_function("learner_update_batch64_7_humans", |b| b.iter(|| black_box(learner.update(&batch).unwrap())));
}

criterion_group!(benches, decision, update);
criterion_main!(benches);
