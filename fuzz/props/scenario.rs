//! Scenario files: `Scenario::from_toml` (the schema and its validation), and a few steps of
//! an environment built from whatever it accepts (what the evaluator runs for a query's
//! `scenario_toml`).

use super::alloc::peak_during;
use socialstar_sim::env::{Env, EnvConfig, EnvError};
use socialstar_sim::robot::Action;
use socialstar_sim::scenario::{Kinematics, Scenario, ScenarioError, ScenarioLimits};

/// The name the properties give the text; every error must start with it.
pub const SOURCE: &str = "fuzz.toml";

/// The most parsing `len` bytes of TOML may allocate at once (the parser's tables, keys and
/// arrays cost a few dozen bytes per input byte at worst).
pub fn memory_bound(len: usize) -> usize {
    128 * len + (1 << 20)
}

/// Grids above this many cells are not stepped by [`check_runs`] (building them is the cost
/// the evaluator's limits bound; the properties here are about logic, not size).
pub const RUN_MAX_CELLS: f64 = 250_000.0;

/// The text parsed as a scenario: never a panic, memory within [`memory_bound`]; a refusal
/// names the source, and a bad value its key; an accepted scenario round-trips through its
/// TOML (so it holds no NaN either). Returns what was accepted.
pub fn check_text(text: &str) -> Option<Scenario> {
    let (result, peak) = peak_during(|| Scenario::from_toml(text, SOURCE, ScenarioLimits::default()));
    let bound = memory_bound(text.len());
    assert!(peak <= bound, "parsing {} bytes allocated {peak} bytes, over {bound}", text.len());
    let scenario = match result {
        Ok(s) => s,
        Err(e) => {
            check_error(&e);
            return None;
        }
    };
    let again =
        toml::to_string(&scenario.spec).unwrap_or_else(|e| panic!("{:?} does not serialise: {e}", scenario.spec));
    let back = Scenario::from_toml(&again, SOURCE, ScenarioLimits::default())
        .unwrap_or_else(|e| panic!("an accepted scenario's own TOML is refused: {e}\n{again}"));
    assert_eq!(back.spec, scenario.spec, "changed on a round trip through\n{again}");
    Some(scenario)
}

fn check_error(e: &ScenarioError) {
    let text = e.to_string();
    assert!(text.starts_with(SOURCE), "the error does not name its source: {text}");
    match e {
        ScenarioError::Invalid { key, problem, .. } => {
            assert!(!key.is_empty() && !problem.is_empty(), "{text}");
            assert!(text.contains(&format!("`{key}`")), "{text}");
        }
        ScenarioError::Parse { message, .. } => {
            assert!(message.contains("line "), "a parse error that says not where: {text}");
        }
        ScenarioError::Crowded { .. } | ScenarioError::Io { .. } => {}
    }
}

/// An accepted scenario (of at most [`RUN_MAX_CELLS`] cells) builds an environment, and two
/// episodes of up to `steps` decisions run without a panic, with finite observations and
/// rewards; the only refusals are the documented ones, naming the source. Returns whether it
/// ran.
pub fn check_runs(scenario: Scenario, steps: usize) -> bool {
    let m = &scenario.spec.map;
    let [lo, hi] = m.bounds;
    let cells = ((hi[0] - lo[0]) / m.resolution).ceil() * ((hi[1] - lo[1]) / m.resolution).ceil();
    if cells > RUN_MAX_CELLS {
        return false;
    }
    let robot = &scenario.spec.robot;
    let action = match robot.kinematics {
        Kinematics::Unicycle => Action::Rot { v: robot.v_pref, rotation: 0.3 },
        Kinematics::Holonomic => Action::Xy { vx: robot.v_pref, vy: 0.2 },
    };
    let mut env = match Env::new(scenario, EnvConfig::default()) {
        Ok(env) => env,
        Err(e) => {
            assert!(matches!(e, EnvError::NoFreeCell(_)), "{e}");
            assert!(e.to_string().starts_with(SOURCE), "{e}");
            return false;
        }
    };
    for seed in [0, 1] {
        match env.reset(seed) {
            Ok(obs) => assert!(finite_observation(obs), "seed {seed}: the first observation is not finite: {obs:?}"),
            Err(EnvError::Scenario(e @ ScenarioError::Crowded { .. })) => {
                assert!(e.to_string().starts_with(SOURCE), "{e}");
                return false;
            }
            Err(e) => panic!("seed {seed}: reset refused an accepted scenario: {e}"),
        }
        for k in 0..steps {
            let r = env.step(action);
            assert!(r.reward.is_finite(), "seed {seed}, step {k}: reward {}", r.reward);
            assert!(finite_observation(env.observation()), "seed {seed}, step {k}: {:?}", env.observation());
            if r.terminated || r.truncated {
                break;
            }
        }
    }
    true
}

fn finite_observation(o: &socialstar_sim::env::Observation) -> bool {
    let v = |p: socialstar_sim::geometry::Vec2| p.x.is_finite() && p.y.is_finite();
    v(o.pos)
        && v(o.vel)
        && o.heading.is_finite()
        && v(o.goal)
        && v(o.local_goal)
        && o.d_g.is_finite()
        && o.theta_gl.is_finite()
        && o.humans.iter().all(|h| v(h.pos) && v(h.vel) && h.radius.is_finite())
}
