//! A short learning test that fails without learning. In an empty room the lookahead's
//! progress reward alone drives the robot home, so the progress term is switched off (α = 0):
//! the only reward left is the goal's, and the check is that V has learnt to predict the
//! Monte-Carlo return of the states it visits.

use socialstar_agent::checkpoint;
use socialstar_agent::features::StateBatch;
use socialstar_agent::policy::ValuePolicy;
use socialstar_agent::train::{train, AgentConfig};
use socialstar_sim::env::{Env, EnvConfig, JointState};
use socialstar_sim::policy::Policy;
use socialstar_sim::scenario::Scenario;

const ROOM: &str = r#"
name = "room"
time_limit = 20.0
[robot]
start = [-1.3, 0.0]
goal = [1.3, 0.0]
v_pref = 1.0
kinematics = "holonomic"
[map]
bounds = [[-2.5, -2.0], [2.5, 2.0]]
"#;

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va.sqrt() * vb.sqrt()).max(1e-12)
}

/// Greedy episodes from random headings: (V(J_t), discounted return from t) for every step.
fn value_vs_return(policy: &mut ValuePolicy, env: &mut Env, scale: f64) -> (Vec<f64>, Vec<f64>, f64) {
    let (mut values, mut returns) = (Vec::new(), Vec::new());
    let mut successes = 0;
    let mut js = JointState::default();
    for seed in 0..20 {
        env.reset(seed).unwrap();
        policy.reset(seed, env.world());
        let mut states = StateBatch::new(7);
        let mut rewards = Vec::new();
        loop {
            env.observation().joint_state(7, &mut js);
            states.push(&js);
            let a = policy.act(env.observation(), env.world());
            let s = env.step(a);
            rewards.push(s.reward * scale);
            if s.terminated || s.truncated {
                break;
            }
        }
        successes += usize::from(env.outcome() == socialstar_sim::env::Outcome::Success);
        let discount = env.world().step_discount();
        let mut g = 0.0;
        let mut mc = vec![0.0; rewards.len()];
        for t in (0..rewards.len()).rev() {
            g = rewards[t] + discount * g;
            mc[t] = g;
        }
        let v = policy.values(&states);
        assert_eq!(v.len(), states.len());
        values.extend(v.iter().map(|x| *x as f64));
        returns.extend(mc);
    }
    (values, returns, successes as f64 / 20.0)
}

#[test]
fn value_learns_monte_carlo_returns_without_the_progress_reward() {
    let dir = tempfile::tempdir().unwrap();
    let room = dir.path().join("room.toml");
    std::fs::write(&room, ROOM).unwrap();
    let mut env_cfg = EnvConfig::default();
    env_cfg.reward.alpha = 0.0;
    // With γ = 0.99 one step is worth 0.25 % of the goal; γ = 0.9 gives V a slope to learn.
    env_cfg.gamma = 0.9;
    // As configs/default.toml: a timeout is a truncation (the state has no clock).
    env_cfg.reward.timeout = 0.0;
    let mut cfg = AgentConfig::default();
    cfg.dqn.reward_scale = 0.001;
    cfg.dqn.learning_rate = 1e-3;
    cfg.dqn.target_update = 200;
    cfg.dqn.timeout_terminal = false;
    cfg.train.scenario = Some(room.display().to_string());
    cfg.train.episodes = 150;
    cfg.train.warmup = 200;
    cfg.train.epsilon.decay = 1.0 / 2500.0;
    cfg.train.epsilon.min = 0.1;
    cfg.train.validation_scenarios = 0;
    cfg.train.validation_named = Vec::new();
    cfg.train.validate_every = 0;
    cfg.train.seed = 3;
    let mut last = None;
    let summary = train(&cfg, &env_cfg, "social-astar", dir.path(), None, &mut |row| last = Some(*row)).unwrap();
    eprintln!("last training window: {last:?}");
    assert!(summary.updates > 1000, "{summary:?}");

    let scenario = Scenario::from_toml(ROOM, "room", Default::default()).unwrap();
    let mut env = Env::new(scenario, env_cfg).unwrap();
    let (trained, _) = checkpoint::load(&summary.final_checkpoint, &candle_core::Device::Cpu).unwrap();
    let mut policy =
        ValuePolicy::from_network("social-astar", &trained, cfg.actions.clone(), 7, cfg.dqn.reward_scale).unwrap();
    let (v, g, success) = value_vs_return(&mut policy, &mut env, cfg.dqn.reward_scale);
    let r = pearson(&v, &g);

    // The same check on the untrained network: no correlation to speak of, and it wanders.
    let untrained = socialstar_agent::dqn::Network::new(&cfg.network, &candle_core::Device::Cpu, 3).unwrap();
    let mut fresh =
        ValuePolicy::from_network("social-astar", &untrained, cfg.actions.clone(), 7, cfg.dqn.reward_scale).unwrap();
    let (v0, g0, success0) = value_vs_return(&mut fresh, &mut env, cfg.dqn.reward_scale);
    let r0 = pearson(&v0, &g0);
    eprintln!("trained: r = {r:.3}, success {success}; untrained: r = {r0:.3}, success {success0}");
    assert!(r > 0.7, "V tracks the Monte-Carlo return after training (r = {r:.3})");
    assert!(success >= 0.9, "the trained policy reaches the goal (success {success})");
    assert!(success > success0 || r > r0 + 0.3, "learning made a difference");
}
