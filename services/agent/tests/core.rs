//! The learning core's contracts: invariances of the network, the lookahead's choice, TD
//! targets, the target network, checkpoints.

mod common;

use candle_core::Device;
use socialstar_agent::actions::{ActionConfig, ActionSet};
use socialstar_agent::checkpoint;
use socialstar_agent::dqn::{DqnConfig, Learner, Network};
use socialstar_agent::features::StateBatch;
use socialstar_agent::lookahead::Lookahead;
use socialstar_agent::model::NetworkConfig;
use socialstar_agent::replay::{Transition, TransitionBatch};
use socialstar_sim::env::{Env, EnvConfig, HumanObs, JointState, Outcome};
use socialstar_sim::scenario::{Kinematics, Scenario, ScenarioLimits};
use socialstar_sim::Vec2;

fn net() -> Network {
    Network::new(&NetworkConfig::default(), &Device::Cpu, 7).unwrap()
}

fn values(n: &Network, batch: &StateBatch) -> Vec<f32> {
    n.net.values(batch, &Device::Cpu).unwrap().to_vec1::<f32>().unwrap()
}

fn state(humans: &[[f32; 5]]) -> JointState {
    JointState { robot: [6.0, 0.2, 0.5, 0.1, 0.3, 1.0], humans: humans.to_vec() }
}

const PEOPLE: [[f32; 5]; 4] =
    [[1.0, 0.5, -0.5, 0.0, 0.6], [2.5, -1.0, 0.0, 0.8, 0.6], [-1.5, 2.0, 0.3, -0.3, 0.55], [0.4, -0.6, 1.0, 1.0, 0.65]];

#[test]
fn value_is_independent_of_pedestrian_order_and_padding() {
    let n = net();
    let mut a = StateBatch::new(7);
    a.push(&state(&PEOPLE));
    let mut reversed = PEOPLE;
    reversed.reverse();
    a.push(&state(&reversed));
    let va = values(&n, &a);
    assert!((va[0] - va[1]).abs() < 1e-5, "order: {va:?}");
    // More padding slots change nothing.
    let mut b = StateBatch::new(12);
    b.push(&state(&PEOPLE));
    let vb = values(&n, &b);
    assert!((va[0] - vb[0]).abs() < 1e-5, "padding: {} vs {}", va[0], vb[0]);
    // Garbage in a padded slot is masked out.
    let mut c = StateBatch::new(7);
    c.push(&state(&PEOPLE));
    for x in &mut c.humans[4 * 5..] {
        *x = 1e3;
    }
    let vc = values(&n, &c);
    assert!((va[0] - vc[0]).abs() < 1e-5, "masked garbage: {} vs {}", va[0], vc[0]);
}

#[test]
fn no_pedestrian_gives_a_finite_value() {
    let n = net();
    let mut b = StateBatch::new(7);
    b.push(&state(&[]));
    let v = values(&n, &b);
    assert!(v[0].is_finite());
    let mut zero_slots = StateBatch::new(0);
    zero_slots.push(&state(&PEOPLE));
    let v0 = values(&n, &zero_slots);
    assert!((v0[0] - v[0]).abs() < 1e-5, "no slots = nobody visible");
}

fn empty_room(kinematics: &str) -> Env {
    let text = format!(
        "name = \"room\"\ntime_limit = 30.0\n[robot]\nstart = [0.0, 0.0]\ngoal = [6.0, 0.0]\nheading = 0.0\nkinematics = \"{kinematics}\"\n\
         [[crowd.humans]]\nstart = [0.75, 0.0]\nbehavior = \"static\"\n[map]\nbounds = [[-3.0, -4.0], [9.0, 4.0]]\n"
    );
    let s = Scenario::from_toml(&text, "room", ScenarioLimits::default()).unwrap();
    Env::new(s, EnvConfig::default()).unwrap()
}

#[test]
fn lookahead_picks_the_best_scoring_action() {
    let mut env = empty_room("unicycle");
    env.reset(0).unwrap();
    let set = ActionSet::new(Kinematics::Unicycle, &ActionConfig::default());
    let mut la = Lookahead::new(7);
    la.expand(env.observation(), env.world(), &set);
    assert_eq!(la.batch.len(), set.len());
    // A person stands 0.75 m ahead (0.15 m gap): full speed straight on collides within the step.
    let straight_fast =
        (0..set.len()).find(|&i| set.spec(i).angle == 0.0 && (set.spec(i).speed_fraction - 1.0).abs() < 1e-12).unwrap();
    assert_eq!(la.outcomes()[straight_fast], Outcome::Collision);
    assert_eq!(la.rewards()[straight_fast], -400.0);
    // With V ≡ 0 the choice is the best reward; a large V on one safe action wins instead.
    let zeros = vec![0.0; set.len()];
    let best = la.best(&zeros, 1.0, 0.9);
    let max_r = la.rewards().iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(la.rewards()[best], max_r);
    let safe = (0..set.len()).find(|&i| la.outcomes()[i] == Outcome::Running && i != best).unwrap();
    let mut v = zeros.clone();
    v[safe] = 1e4;
    assert_eq!(la.best(&v, 1.0, 0.9), safe);
    // V of a terminal action is ignored: a huge value behind the collision does not pick it.
    let mut v = zeros;
    v[straight_fast] = 1e9;
    assert_ne!(la.best(&v, 1.0, 0.9), straight_fast);
}

#[test]
fn an_action_that_reaches_the_goal_beats_any_bootstrapped_value() {
    let text = "name = \"near\"\ntime_limit = 30.0\n[robot]\nstart = [0.0, 0.0]\ngoal = [0.7, 0.0]\nheading = 0.0\n\
                [map]\nbounds = [[-3.0, -3.0], [3.0, 3.0]]\n";
    let mut env =
        Env::new(Scenario::from_toml(text, "near", ScenarioLimits::default()).unwrap(), EnvConfig::default()).unwrap();
    env.reset(0).unwrap();
    let set = ActionSet::new(Kinematics::Unicycle, &ActionConfig::default());
    let mut la = Lookahead::new(7);
    la.expand(env.observation(), env.world(), &set);
    let goal_actions: Vec<usize> = (0..set.len()).filter(|&i| la.outcomes()[i] == Outcome::Success).collect();
    assert!(!goal_actions.is_empty());
    // An overestimated value for standing still does not keep the robot beside its goal.
    let mut v = vec![0.0; set.len()];
    v[0] = 1e6;
    assert!(goal_actions.contains(&la.best(&v, 0.001, 0.97)));
}

#[test]
fn lookahead_next_state_matches_the_environment_for_a_static_crowd() {
    // Pedestrians standing still are propagated exactly, so J' for the taken action equals the
    // environment's next observation (same local goal when it does not move).
    let mut env = empty_room("holonomic");
    let obs = env.reset(0).unwrap().clone();
    let set = ActionSet::new(Kinematics::Holonomic, &ActionConfig::default());
    let mut la = Lookahead::new(7);
    la.expand(&obs, env.world(), &set);
    let i = 3;
    let (_, axis) = socialstar_sim::env::Frame::toward(obs.pos, obs.local_goal, obs.heading);
    env.step(set.action(i, obs.v_pref, axis));
    let mut js = JointState::default();
    let mut next = env.observation().clone();
    next.local_goal = obs.local_goal;
    next.theta_gl = socialstar_sim::env::theta_to(next.pos, next.heading, obs.local_goal);
    next.joint_state(7, &mut js);
    let mut expected = StateBatch::new(7);
    expected.push(&js);
    let k = 6;
    for f in 0..6 {
        assert!((la.batch.robot[i * 6 + f] - expected.robot[f]).abs() < 1e-4, "robot feature {f}");
    }
    for f in 0..5 * 7 {
        assert!((la.batch.humans[i * 35 + f] - expected.humans[f]).abs() < 1e-4, "human feature {f}");
    }
    let _ = k;
    let _ = HumanObs { pos: Vec2::zeros(), vel: Vec2::zeros(), radius: 0.3 };
}

fn transition(reward: f32, terminated: bool) -> Transition {
    Transition {
        state: state(&PEOPLE[..2]),
        action: 0,
        reward,
        next_state: state(&PEOPLE[1..]),
        terminated,
        truncated: false,
        dt: 0.25,
    }
}

#[test]
fn td_targets_by_hand() {
    let cfg = DqnConfig { reward_scale: 0.01, ..DqnConfig::default() };
    let learner = Learner::new(&NetworkConfig::default(), cfg, &Device::Cpu, 3).unwrap();
    let mut batch = TransitionBatch::new(7);
    batch.push(&transition(1500.0, true), 0.99, cfg.timeout_terminal);
    batch.push(&transition(-20.0, false), 0.99, cfg.timeout_terminal);
    let y = learner.targets(&batch).unwrap().to_vec1::<f32>().unwrap();
    // Terminal: y = r · scale = 15.
    assert!((y[0] - 15.0).abs() < 1e-5, "{}", y[0]);
    // Non-terminal: y = r · scale + γ^Δt V̂(J') with V̂ the target network's value.
    let v_next = values(&learner.target, &batch.next_states)[1];
    let expected = -0.2 + 0.99f32.powf(0.25) * v_next;
    assert!((y[1] - expected).abs() < 1e-5, "{} vs {expected}", y[1]);
}

#[test]
fn target_network_changes_only_at_its_reset() {
    let cfg = DqnConfig { target_update: 3, learning_rate: 1e-2, ..DqnConfig::default() };
    let mut learner = Learner::new(&NetworkConfig::default(), cfg, &Device::Cpu, 5).unwrap();
    let mut batch = TransitionBatch::new(7);
    for k in 0..16 {
        batch.push(&transition(k as f32, k % 2 == 0), 0.99, true);
    }
    let probe = batch.states.clone();
    let t0 = values(&learner.target, &probe);
    let o0 = values(&learner.online, &probe);
    assert_eq!(t0, o0, "the target starts as the online network");
    learner.update(&batch).unwrap();
    learner.update(&batch).unwrap();
    assert_eq!(values(&learner.target, &probe), t0, "no change before C updates");
    assert_ne!(values(&learner.online, &probe), o0, "the online network learns");
    learner.update(&batch).unwrap();
    assert_eq!(values(&learner.target, &probe), values(&learner.online, &probe), "reset at C");
}

#[test]
fn checkpoint_round_trip_gives_identical_outputs() {
    let n = net();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let record = common::record("social-astar", NetworkConfig::default(), serde_json::Value::Null);
    checkpoint::save(&path, &n, &record).unwrap();
    let (loaded, rec) = checkpoint::load(&path, &Device::Cpu).unwrap();
    assert!(rec.weights_crc32.is_some(), "the record names its weights");
    assert_eq!(checkpoint::CheckpointRecord { weights_crc32: None, ..rec }, record);
    let mut b = StateBatch::new(7);
    b.push(&state(&PEOPLE));
    b.push(&state(&[]));
    assert_eq!(values(&n, &b), values(&loaded, &b));
    // Bytes in memory round-trip too, and bad bytes change nothing.
    let bytes = checkpoint::to_bytes(&n).unwrap();
    let mut other = Network::new(&NetworkConfig::default(), &Device::Cpu, 11).unwrap();
    let before = values(&other, &b);
    assert!(checkpoint::load_bytes(&mut other, &bytes[..bytes.len() / 2]).is_err());
    assert_eq!(values(&other, &b), before, "a truncated payload leaves the model as it was");
    checkpoint::load_bytes(&mut other, &bytes).unwrap();
    assert_eq!(values(&other, &b), values(&n, &b));
    // Another architecture is refused with the tensor named.
    let small = Network::new(&NetworkConfig { head: vec![10], ..NetworkConfig::default() }, &Device::Cpu, 1).unwrap();
    let err = checkpoint::load_bytes(&mut other, &checkpoint::to_bytes(&small).unwrap()).unwrap_err().to_string();
    assert!(err.contains("head"), "{err}");
}

#[test]
fn a_torn_checkpoint_pair_is_refused_with_the_file_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("latest.safetensors");
    let record = common::record("social-astar", NetworkConfig::default(), serde_json::Value::Null);
    checkpoint::save(&path, &net(), &record).unwrap();
    // A crash between the two renames: the next weights are in place, the record is the old one.
    let next = Network::new(&NetworkConfig::default(), &Device::Cpu, 12).unwrap();
    checkpoint::write_durable(&path, &checkpoint::to_bytes(&next).unwrap()).unwrap();
    let err = checkpoint::load(&path, &Device::Cpu).err().expect("a torn pair loaded").to_string();
    assert!(err.contains("latest.safetensors") && err.contains("torn"), "{err}");
    // Records written before the CRC existed still load.
    let old = std::fs::read_to_string(checkpoint::record_path(&path)).unwrap();
    let mut json: serde_json::Value = serde_json::from_str(&old).unwrap();
    json.as_object_mut().unwrap().remove("weights_crc32");
    std::fs::write(checkpoint::record_path(&path), json.to_string()).unwrap();
    assert!(checkpoint::load(&path, &Device::Cpu).is_ok());
}

#[test]
fn gradients_stay_finite_with_empty_crowds() {
    // An all-padded state once made the softmax's gradient 0/0.
    let cfg = DqnConfig::default();
    let mut learner = Learner::new(&NetworkConfig::default(), cfg, &Device::Cpu, 9).unwrap();
    let mut batch = TransitionBatch::new(7);
    let empty = Transition { state: state(&[]), next_state: state(&[]), ..transition(1.0, false) };
    let end = transition(-1.0, true);
    for k in 0..8 {
        batch.push(if k % 2 == 0 { &empty } else { &end }, 0.99, true);
    }
    for _ in 0..5 {
        assert!(learner.update(&batch).unwrap().is_finite());
    }
    let mut probe = StateBatch::new(7);
    probe.push(&state(&[]));
    probe.push(&state(&PEOPLE));
    assert!(values(&learner.online, &probe).iter().all(|v| v.is_finite()));
}

/// The error chain as anyhow's `{:#}` (what the CLI prints) walks it.
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut next = e.source();
    while let Some(cause) = next {
        text += &format!(": {cause}");
        next = cause.source();
    }
    text
}

#[test]
fn a_missing_checkpoint_is_said_once_in_an_error_chain() {
    let missing = std::path::Path::new("/no/such/dir/model.safetensors");
    let e = checkpoint::load(missing, &Device::Cpu).err().expect("no such file");
    let text = chain(&e);
    assert_eq!(text.matches("/no/such/dir/model.json").count(), 1, "{text}");
    let e = socialstar_agent::registry::load_as_trained(missing).err().expect("no such file");
    let text = chain(&e);
    assert_eq!(text.matches("No such file").count(), 1, "{text}");
    assert!(text.starts_with("checkpoint /no/such/dir/model.safetensors: cannot read"), "{text}");
}
