//! The SARL* baseline: CrowdNav's rotated state worked by hand, the costmap check, checkpoints
//! of the SARL* layout, and that imitation of ORCA lowers the Monte-Carlo regression loss.

mod common;

use candle_core::Device;
use socialstar_agent::actions::{ActionConfig, ActionSet};
use socialstar_agent::checkpoint::{self, CheckpointRecord};
use socialstar_agent::dqn::{DqnConfig, Network};
use socialstar_agent::fastnet::{FastNet, FastTrainer, TrainerConfig, Workspace};
use socialstar_agent::features::{FeatureLayout, StateBatch};
use socialstar_agent::lookahead::Lookahead;
use socialstar_agent::model::NetworkConfig;
use socialstar_agent::policy::ValuePolicy;
use socialstar_agent::registry::{self, PolicyError};
use socialstar_agent::replay::{Transition, TransitionBatch};
use socialstar_agent::sarl_star::{self, COSTMAP_HORIZON_S};
use socialstar_sim::env::{Env, EnvConfig, HumanObs, JointState, Observation, RewardConfig};
use socialstar_sim::policy::baseline;
use socialstar_sim::robot::Action;
use socialstar_sim::scenario::{Kinematics, Scenario, ScenarioLimits};
use socialstar_sim::Vec2;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
use std::time::Instant;

fn sarl_config() -> NetworkConfig {
    NetworkConfig { layout: FeatureLayout::SarlStar, ..NetworkConfig::default() }
}

fn observation() -> Observation {
    Observation {
        pos: Vec2::new(1.0, 1.0),
        vel: Vec2::new(0.0, 0.5),
        heading: 0.0,
        radius: 0.3,
        v_pref: 1.0,
        goal: Vec2::new(1.0, 9.0),
        local_goal: Vec2::new(1.0, 3.5),
        d_g: 8.0,
        theta_gl: -FRAC_PI_2,
        time: 0.0,
        humans: vec![HumanObs { pos: Vec2::new(3.0, 2.0), vel: Vec2::new(0.5, -1.0), radius: 0.4 }],
    }
}

fn close(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
}

#[test]
fn crowdnav_rotated_state_by_hand() {
    // Robot at (1, 1) facing +x, local goal 2.5 m straight up: the frame's x-axis is world +y,
    // so a world vector (a, b) reads (b, −a). The pedestrian is at (+2, +1) from the robot.
    let obs = observation();
    let mut js = JointState::default();
    FeatureLayout::SarlStar.observe(&obs, Kinematics::Unicycle, 7, &mut js);
    // [d_g = |g^l − p| (not the A* length 8), v_pref, θ = 0 − π/2, r, v_x', v_y'].
    let expected_robot = [2.5, 1.0, -FRAC_PI_2 as f32, 0.3, 0.5, 0.0];
    assert!(close(&js.robot, &expected_robot), "{:?}", js.robot);
    let mut batch = StateBatch::with_layout(3, FeatureLayout::SarlStar);
    batch.push(&js);
    assert_eq!((batch.robot_dim(), batch.human_dim()), (6, 7));
    // [p_x', p_y', v_x', v_y', r_k, d_a = √5, r_k + r]; two padded slots.
    let d_a = 5f32.sqrt();
    assert!(close(&batch.humans[..7], &[1.0, -2.0, -1.0, -0.5, 0.4, d_a, 0.7]), "{:?}", &batch.humans[..7]);
    assert!(batch.humans[7..].iter().all(|x| *x == 0.0));
    assert_eq!(batch.mask, vec![1.0, 0.0, 0.0]);
    // A holonomic robot has no heading: θ = 0, as CrowdNav's rotate().
    FeatureLayout::SarlStar.observe(&obs, Kinematics::Holonomic, 7, &mut js);
    assert_eq!(js.robot[2], 0.0);
    // Social A*'s layout of the same observation is unchanged: A* length, θ, v, r, v_pref.
    FeatureLayout::SocialAStar.observe(&obs, Kinematics::Unicycle, 7, &mut js);
    assert!(close(&js.robot, &[8.0, -FRAC_PI_2 as f32, 0.5, 0.0, 0.3, 1.0]), "{:?}", js.robot);
    let mut social = StateBatch::new(3);
    social.push(&js);
    assert!(close(&social.humans[..5], &[1.0, -2.0, -1.0, -0.5, 0.7]));
}

fn room(extra: &str, kinematics: &str) -> Env {
    let text = format!(
        "name = \"room\"\ntime_limit = 30.0\n[robot]\nstart = [0.0, 0.0]\ngoal = [0.0, 3.0]\nheading = 0.0\n\
         kinematics = \"{kinematics}\"\n{extra}[map]\nbounds = [[-4.0, -4.0], [4.0, 4.0]]\n"
    );
    let s = Scenario::from_toml(&text, "room", ScenarioLimits::default()).unwrap();
    Env::new(s, EnvConfig { reward: RewardConfig::crowdnav(), ..EnvConfig::default() }).unwrap()
}

fn segment(from: [f64; 2], to: [f64; 2]) -> String {
    format!("[[obstacles]]\nkind = \"segment\"\nfrom = {from:?}\nto = {to:?}\nthickness = 0.1\n")
}

fn sarl_policy(seed: u64) -> ValuePolicy {
    let net = Network::new(&sarl_config(), &Device::Cpu, seed).unwrap();
    ValuePolicy::from_network("sarl-star", &net, ActionConfig::default(), 7, 1.0).unwrap()
}

#[test]
fn costmap_drops_wall_facing_actions() {
    // A wall 0.8 m ahead across the robot's heading (+x); the goal is up, past its end.
    let env = room(&segment([0.8, -2.0], [0.8, 1.0]), "unicycle");
    let mut obs = env.observation().clone();
    obs.pos = Vec2::zeros();
    obs.heading = 0.0;
    obs.local_goal = Vec2::new(2.0, 0.0);
    let set = ActionSet::new(Kinematics::Unicycle, &ActionConfig::default());
    let mut la = Lookahead::with_layout(7, FeatureLayout::SarlStar);
    la.expand_with(&obs, env.world(), &set, &RewardConfig::crowdnav(), Some(COSTMAP_HORIZON_S));
    let straight_fast =
        (0..set.len()).find(|&i| set.spec(i).angle == 0.0 && (set.spec(i).speed_fraction - 1.0).abs() < 1e-12).unwrap();
    // 0.5 s at 1 m/s ends 0.5 m ahead, 0.25 m from the wall's face: inside the inflation.
    assert!(la.blocked()[straight_fast], "full speed at the wall is dropped");
    assert!(!la.blocked()[0], "standing still is not");
    assert!(!la.all_blocked());
    // Even a value network that loves the wall-facing action cannot pick it.
    let mut values = vec![0.0f32; set.len()];
    values[straight_fast] = 1e6;
    let best = la.best(&values, 1.0, 0.9);
    assert_ne!(best, straight_fast);
    assert!(!la.blocked()[best]);
    // The policy's own choice, greedy or random, avoids every dropped action.
    let mut policy = sarl_policy(3);
    assert_eq!(policy.costmap_horizon(), Some(COSTMAP_HORIZON_S));
    for epsilon in [0.0, 1.0] {
        policy.epsilon = epsilon;
        for _ in 0..50 {
            let (i, _) = policy.select(&obs, env.world());
            assert!(!la.blocked()[i], "ε = {epsilon}: picked dropped action {i}");
        }
    }
}

#[test]
fn costmap_rotates_in_place_when_every_action_is_dropped() {
    // A box whose inner half-width (0.28 m) is less than the robot's radius: every pose within
    // 0.5 s lies in an inflated cell, standing still included.
    let walls: String = [
        ([-0.33, -0.33], [0.33, -0.33]),
        ([0.33, -0.33], [0.33, 0.33]),
        ([0.33, 0.33], [-0.33, 0.33]),
        ([-0.33, 0.33], [-0.33, -0.33]),
    ]
    .iter()
    .map(|(a, b)| segment(*a, *b))
    .collect();
    for (kinematics, expected) in
        [("unicycle", Action::Rot { v: 0.0, rotation: FRAC_PI_4 }), ("holonomic", Action::Xy { vx: 0.0, vy: 0.0 })]
    {
        let env = room(&walls, kinematics);
        let mut obs = env.observation().clone();
        obs.pos = Vec2::zeros();
        obs.heading = 0.0;
        obs.local_goal = Vec2::new(0.0, 2.0);
        let k = env.world().kinematics;
        let set = ActionSet::new(k, &ActionConfig::default());
        let mut la = Lookahead::with_layout(7, FeatureLayout::SarlStar);
        la.expand_with(&obs, env.world(), &set, &RewardConfig::crowdnav(), Some(COSTMAP_HORIZON_S));
        assert!(la.all_blocked(), "{kinematics}: every action is dropped");
        let mut policy = sarl_policy(4);
        for epsilon in [0.0, 1.0] {
            policy.epsilon = epsilon;
            let (_, action) = policy.select(&obs, env.world());
            assert_eq!(action, expected, "{kinematics}, ε = {epsilon}");
        }
    }
    // sarl_star turns by 0.78 rad; the nearest in-place turn of the set is π/4, and a set
    // without in-place turns gets the exact one.
    let bare =
        ActionSet::new(Kinematics::Unicycle, &ActionConfig { turns_in_place: vec![], ..ActionConfig::default() });
    assert_eq!(sarl_star::escape(&bare, 1.0, 0.0).1, Action::Rot { v: 0.0, rotation: sarl_star::ESCAPE_TURN });
}

#[test]
fn social_astar_policies_have_no_costmap() {
    let net = Network::new(&NetworkConfig::default(), &Device::Cpu, 1).unwrap();
    let p = ValuePolicy::from_network("social-astar", &net, ActionConfig::default(), 7, 1.0).unwrap();
    assert_eq!(p.costmap_horizon(), None);
    assert_eq!(p.layout(), FeatureLayout::SocialAStar);
}

fn record(config: serde_json::Value) -> CheckpointRecord {
    common::record("sarl-star", sarl_config(), config)
}

fn load_err(name: &str, path: &std::path::Path, env: &EnvConfig) -> PolicyError {
    match registry::load_learned(name, path, env, registry::PolicyOptions { reward_scale: 1.0, search_width: 0 }) {
        Ok(_) => panic!("{name} from {} loaded", path.display()),
        Err(e) => e,
    }
}

fn trained_config() -> serde_json::Value {
    let env = EnvConfig { reward: RewardConfig::crowdnav(), ..EnvConfig::default() };
    serde_json::json!({ "agent": { "dqn": { "reward_scale": 1.0 } }, "env": env })
}

#[test]
fn sarl_star_checkpoint_round_trip() {
    let net = Network::new(&sarl_config(), &Device::Cpu, 7).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sarl.safetensors");
    let rec = record(trained_config());
    checkpoint::save(&path, &net, &rec).unwrap();
    let (loaded, back) = checkpoint::load(&path, &Device::Cpu).unwrap();
    // (Not the whole record: serde_json's float parsing may move π/3 by an ulp.)
    assert_eq!((&back.policy, &back.network, &back.actions), (&rec.policy, &rec.network, &rec.actions));
    assert_eq!(back.network.layout, FeatureLayout::SarlStar);
    let mut js = JointState::default();
    FeatureLayout::SarlStar.observe(&observation(), Kinematics::Unicycle, 7, &mut js);
    let mut batch = StateBatch::with_layout(7, FeatureLayout::SarlStar);
    batch.push(&js);
    batch.push(&JointState { robot: js.robot, humans: vec![] });
    let v = |n: &Network| n.net.values(&batch, &Device::Cpu).unwrap().to_vec1::<f32>().unwrap();
    assert_eq!(v(&net), v(&loaded));
    // FastNet reads the 13-wide input and agrees with candle.
    let fast = FastNet::from_network(&loaded).unwrap();
    let layout = fast.layout();
    assert_eq!((layout, layout.robot_dim(), layout.human_dim()), (FeatureLayout::SarlStar, 6, 7));
    let mut out = Vec::new();
    fast.forward(&batch, &mut Workspace::new(), &mut out).unwrap();
    assert!(close(&out, &v(&net)), "{out:?}");
    // A Social A* batch is refused rather than misread.
    let mut social = StateBatch::new(7);
    social.push(&js);
    assert!(fast.forward(&social, &mut Workspace::new(), &mut out).is_err());
    assert!(loaded.net.values(&social, &Device::Cpu).is_err());
    // The registry loads it as sarl-star with its training reward and the costmap check.
    let env = EnvConfig::default();
    let policy = registry::load_learned(
        "sarl-star",
        &path,
        &env,
        registry::PolicyOptions { reward_scale: 0.001, search_width: 0 },
    )
    .unwrap();
    assert_eq!(policy.layout(), FeatureLayout::SarlStar);
    assert_eq!(policy.costmap_horizon(), Some(COSTMAP_HORIZON_S));
    // … but not as social-astar, and SARL* weights do not fit a Social A* network.
    let err = load_err("social-astar", &path, &env);
    assert!(matches!(err, PolicyError::WrongPolicy { .. }), "{err}");
    let mut social_net = Network::new(&NetworkConfig::default(), &Device::Cpu, 1).unwrap();
    let err = checkpoint::load_bytes(&mut social_net, &checkpoint::to_bytes(&net).unwrap()).unwrap_err();
    assert!(err.to_string().contains("mlp1.0.weight"), "{err}");
    // A record without the training reward is refused with the key named.
    let bare = dir.path().join("bare.safetensors");
    checkpoint::save(&bare, &net, &record(serde_json::Value::Null)).unwrap();
    let err = load_err("sarl-star", &bare, &env).to_string();
    assert!(err.contains("config.env"), "{err}");
    // A record that claims sarl-star over Social A*'s layout is refused too.
    let wrong = dir.path().join("wrong.safetensors");
    let social = Network::new(&NetworkConfig::default(), &Device::Cpu, 1).unwrap();
    let mut rec = record(trained_config());
    rec.network = NetworkConfig::default();
    checkpoint::save(&wrong, &social, &rec).unwrap();
    let err = load_err("sarl-star", &wrong, &env);
    assert!(matches!(err, PolicyError::WrongLayout { .. }), "{err}");
}

/// ORCA demonstrations on circle_crossing with CrowdNav's reward, as Monte-Carlo targets.
fn demonstrations(episodes: u64) -> Vec<Transition> {
    let env_cfg = EnvConfig { reward: RewardConfig::crowdnav(), gamma: 0.9, ..EnvConfig::default() };
    let mut env = Env::new(Scenario::load("circle_crossing").unwrap(), env_cfg).unwrap();
    let mut orca = baseline("orca", env_cfg.orca, env_cfg.sfm).unwrap();
    let mut out = Vec::new();
    for seed in 0..episodes {
        env.reset(seed).unwrap();
        orca.reset(seed, env.world());
        let (mut states, mut rewards) = (Vec::new(), Vec::new());
        loop {
            let mut js = JointState::default();
            FeatureLayout::SarlStar.observe(env.observation(), env.world().kinematics, 7, &mut js);
            let step = env.step(orca.act(env.observation(), env.world()));
            states.push(js);
            rewards.push(step.reward);
            if step.terminated || step.truncated {
                break;
            }
        }
        let returns = sarl_star::monte_carlo_returns(&rewards, env.world().step_discount());
        for (state, g) in states.into_iter().zip(returns) {
            out.push(Transition {
                next_state: state.clone(),
                state,
                action: 0,
                reward: g as f32,
                terminated: true,
                truncated: false,
                dt: 0.25,
            });
        }
    }
    out
}

#[test]
fn monte_carlo_returns_by_hand() {
    let g = sarl_star::monte_carlo_returns(&[0.0, -0.1, 1.0], 0.5);
    assert_eq!(g, vec![-0.05 + 0.25, -0.1 + 0.5, 1.0]);
}

#[test]
fn imitation_lowers_the_monte_carlo_regression_loss() {
    let started = Instant::now();
    let demos = demonstrations(24);
    assert!(demos.len() > 300, "{} demonstration steps", demos.len());
    assert!(demos.iter().any(|t| t.reward > 0.5), "ORCA reaches the goal in some episodes");
    let mut all = TransitionBatch::with_layout(7, FeatureLayout::SarlStar);
    for t in &demos {
        all.push(t, 0.9, true);
    }
    let net = Network::new(&sarl_config(), &Device::Cpu, 5).unwrap();
    let cfg = DqnConfig { learning_rate: 1e-3, ..DqnConfig::default() };
    let mut trainer = FastTrainer::new(FastNet::from_network(&net).unwrap(), TrainerConfig::from(&cfg));
    let before = trainer.compute_gradients(&all).unwrap();
    // CrowdNav regresses its IL memory in batches of 100; 300 of them here.
    let mut batch = TransitionBatch::with_layout(7, FeatureLayout::SarlStar);
    for u in 0..300usize {
        batch.clear();
        for k in 0..100 {
            batch.push(&demos[(u * 100 + k * 37) % demos.len()], 0.9, true);
        }
        assert!(trainer.update(&batch).unwrap().is_finite());
    }
    let after = trainer.compute_gradients(&all).unwrap();
    assert!(after < 0.3 * before, "MC regression loss {before} → {after}");
    assert!(started.elapsed().as_secs() < 120, "took {:?}", started.elapsed());
}

#[test]
fn lookahead_next_state_matches_the_environment_in_sarl_layout() {
    // A standing pedestrian is propagated exactly, so J' of the taken action equals the
    // environment's next observation in CrowdNav's layout (with the same local goal).
    for kinematics in ["unicycle", "holonomic"] {
        let mut env = room("[[crowd.humans]]\nstart = [1.5, 0.5]\nbehavior = \"static\"\n", kinematics);
        let obs = env.reset(0).unwrap().clone();
        let k = env.world().kinematics;
        let set = ActionSet::new(k, &ActionConfig::default());
        let mut la = Lookahead::with_layout(7, FeatureLayout::SarlStar);
        la.expand_with(&obs, env.world(), &set, &RewardConfig::crowdnav(), Some(COSTMAP_HORIZON_S));
        let i = 7;
        let (_, axis) = socialstar_sim::env::Frame::toward(obs.pos, obs.local_goal, obs.heading);
        env.step(set.action(i, obs.v_pref, axis));
        let mut next = env.observation().clone();
        next.local_goal = obs.local_goal;
        let mut js = JointState::default();
        FeatureLayout::SarlStar.observe(&next, k, 7, &mut js);
        let mut expected = StateBatch::with_layout(7, FeatureLayout::SarlStar);
        expected.push(&js);
        assert!(close(&la.batch.robot[i * 6..(i + 1) * 6], &expected.robot), "{kinematics} robot");
        assert!(close(&la.batch.humans[i * 49..(i + 1) * 49], &expected.humans), "{kinematics} humans");
    }
}
