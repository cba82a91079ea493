//! Whole-world properties of the simulator: determinism and crowds that keep apart.

use socialstar_sim::env::{Env, EnvConfig, Outcome};
use socialstar_sim::eval::run_episode;
use socialstar_sim::policy::{AStarFollow, Policy};
use socialstar_sim::robot::Action;
use socialstar_sim::scenario::{Scenario, ScenarioLimits};

fn crowd_of(model: &str, count: usize) -> Scenario {
    let text = format!(
        r#"
name = "crowd_{model}_{count}"
time_limit = 30.0
[robot]
start = [0.0, -6.5]
goal = [6.5, -6.5]
[crowd]
model = "{model}"
[crowd.generator]
kind = "circle_crossing"
count = {count}
radius = 4.0
[map]
bounds = [[-8.0, -8.0], [8.0, 8.0]]
"#
    );
    Scenario::from_toml(&text, "crowd.toml", ScenarioLimits::default()).unwrap()
}

/// Runs the crowd (the robot parked out of the way) and returns the smallest gap between two
/// pedestrians' discs over the whole episode, sampled at every decision.
fn min_gap(env: &mut Env, seed: u64, steps: usize) -> f64 {
    env.reset(seed).unwrap();
    let mut gap = f64::INFINITY;
    for _ in 0..steps {
        env.step(Action::STOP);
        let h = env.humans();
        for i in 0..h.len() {
            for j in i + 1..h.len() {
                let d = (h[i].agent.pos - h[j].agent.pos).norm() - h[i].agent.radius - h[j].agent.radius;
                gap = gap.min(d);
            }
        }
    }
    gap
}

fn reach_rate(env: &Env) -> f64 {
    let h = env.humans();
    h.iter().filter(|h| (h.agent.pos - h.route[h.route.len() - 1]).norm() < 0.5).count() as f64 / h.len() as f64
}

#[test]
fn orca_crowd_of_20_keeps_apart_and_arrives() {
    let mut env = Env::new(crowd_of("orca", 20), EnvConfig::default()).unwrap();
    for seed in 0..20 {
        let gap = min_gap(&mut env, seed, 110);
        assert!(gap > -1e-3, "seed {seed}: ORCA discs overlap by {:.3} m", -gap);
        let rate = reach_rate(&env);
        assert!(rate >= 0.9, "seed {seed}: only {rate} of the pedestrians reach their goals");
    }
}

#[test]
fn sfm_crowd_of_20_keeps_apart_and_arrives() {
    let mut env = Env::new(crowd_of("sfm", 20), EnvConfig::default()).unwrap();
    for seed in 0..20 {
        let gap = min_gap(&mut env, seed, 110);
        assert!(gap > -0.05, "seed {seed}: social-force discs overlap by {:.3} m", -gap);
        let rate = reach_rate(&env);
        assert!(rate >= 0.9, "seed {seed}: only {rate} of the pedestrians reach their goals");
    }
}

#[test]
fn same_seed_same_trajectory_and_other_seeds_differ() {
    for name in ["circle_crossing", "crowdnav_circle", "square_crossing"] {
        let scenario = Scenario::load(name).unwrap();
        let mut env = Env::new(scenario, EnvConfig::default()).unwrap();
        let mut policy = AStarFollow;
        let a = run_episode(&mut env, &mut policy, 3, true).unwrap();
        let b = run_episode(&mut env, &mut policy, 3, true).unwrap();
        let c = run_episode(&mut env, &mut policy, 4, true).unwrap();
        assert_eq!(a, b, "{name}: same seed, same episode");
        assert_ne!(a.trajectory, c.trajectory, "{name}: another seed, another crowd");
    }
}

#[test]
fn the_invisible_robot_does_not_change_the_crowd() {
    // Two policies on the same seed meet the same crowd (docs/model.md).
    let scenario = Scenario::load("circle_crossing").unwrap();
    let mut env = Env::new(scenario, EnvConfig::default()).unwrap();
    let mut follow = AStarFollow;
    let a = run_episode(&mut env, &mut follow, 11, true).unwrap();
    let mut stop = Stop;
    let b = run_episode(&mut env, &mut stop, 11, true).unwrap();
    let (ta, tb) = (a.trajectory.unwrap(), b.trajectory.unwrap());
    let n = ta.frames.len().min(tb.frames.len());
    assert!(n > 5);
    for k in 0..n {
        assert_eq!(ta.frames[k].humans, tb.frames[k].humans, "frame {k}");
    }
}

struct Stop;
impl Policy for Stop {
    fn name(&self) -> &str {
        "stop"
    }
    fn act(&mut self, _: &socialstar_sim::env::Observation, _: &socialstar_sim::env::World) -> Action {
        Action::STOP
    }
}

#[test]
fn astar_follow_walks_around_the_wall_to_the_goal() {
    let scenario = Scenario::load("paper_s4").unwrap();
    let mut env = Env::new(scenario, EnvConfig::default()).unwrap();
    // With the pedestrians left out, following the path must reach the goal past the wall.
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/scenarios/paper_s4.toml")).unwrap();
    let empty: String =
        text.split("[[crowd.humans]]").next().unwrap().to_string() + &text[text.find("[[obstacles]]").unwrap()..];
    let scenario = Scenario::from_toml(&empty, "paper_s4_empty", ScenarioLimits::default()).unwrap();
    let mut empty_env = Env::new(scenario, EnvConfig::default()).unwrap();
    let rec = run_episode(&mut empty_env, &mut AStarFollow, 0, false).unwrap();
    assert_eq!(rec.outcome, Outcome::Success);
    assert!(rec.path_length_m > 8.0 && rec.path_length_m < 10.5, "{}", rec.path_length_m);
    // With the crowd it still runs to an end without panicking.
    let rec = run_episode(&mut env, &mut AStarFollow, 0, false).unwrap();
    assert!(rec.steps > 0);
}

/// A social-force walker whose route bends at a 1.2 m door must get through it. Turning toward
/// the next waypoint while the jamb still blocks the way pinned walkers to the wall for good.
#[test]
fn sfm_walkers_pass_a_narrow_door_on_diagonal_routes() {
    for (start, goal) in [([-3.0, 3.0], [3.0, -3.0]), ([3.0, -3.5], [-3.0, 3.5]), ([-4.0, -2.5], [4.0, 2.0])] {
        let text = format!(
            r#"
name = "door"
time_limit = 40.0
[robot]
start = [-5.0, -5.0]
goal = [-5.0, -4.0]
[crowd]
model = "sfm"
[[crowd.humans]]
start = [{}, {}]
goal = [{}, {}]
v_pref = 1.0
[[obstacles]]
kind = "segment"
from = [0.0, -6.0]
to = [0.0, -0.6]
[[obstacles]]
kind = "segment"
from = [0.0, 0.6]
to = [0.0, 6.0]
[map]
bounds = [[-6.0, -6.0], [6.0, 6.0]]
"#,
            start[0], start[1], goal[0], goal[1]
        );
        let scenario = Scenario::from_toml(&text, "door.toml", ScenarioLimits::default()).unwrap();
        let mut env = Env::new(scenario, EnvConfig::default()).unwrap();
        env.reset(0).unwrap();
        for _ in 0..80 {
            env.step(Action::STOP);
        }
        let h = &env.humans()[0];
        let left = (h.agent.pos - nalgebra::Vector2::new(goal[0], goal[1])).norm();
        assert!(left < 0.5, "walker {start:?}→{goal:?} stands {left:.2} m from its goal at {:?}", h.agent.pos);
    }
}

/// A baseline kept from one layout to the next (as the suite's threads keep theirs) acts on
/// each as a fresh one would: the ORCA robot once kept a freed map's walls when the next
/// layout's field came back at the same address.
#[test]
fn a_policy_reused_across_layouts_acts_as_a_fresh_one() {
    use socialstar_sim::crowd::orca::OrcaParams;
    use socialstar_sim::families::{Family, Split, Spread};
    let cfg = EnvConfig::default();
    let mut kept = socialstar_sim::policy::OrcaPolicy::new(OrcaParams::default());
    for index in 0..12 {
        let layout = || Family::Corridor.scenario(Split::Test, index, Spread::Test).unwrap();
        let mut env = Env::new(layout(), cfg).unwrap();
        let reused = run_episode(&mut env, &mut kept, index, false).unwrap();
        drop(env);
        let mut env = Env::new(layout(), cfg).unwrap();
        let mut fresh = socialstar_sim::policy::OrcaPolicy::new(OrcaParams::default());
        let alone = run_episode(&mut env, &mut fresh, index, false).unwrap();
        assert_eq!((reused.outcome, reused.steps), (alone.outcome, alone.steps), "layout {index}");
        assert_eq!(reused.path_length_m, alone.path_length_m, "layout {index}");
    }
}
