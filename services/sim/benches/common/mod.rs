//! The state both benchmarks start from, so that `crowd_ir`'s instruction counts are of the
//! crowds `sim` times.

use socialstar_sim::env::{Env, EnvConfig};
use socialstar_sim::policy::{AStarFollow, Policy};
use socialstar_sim::scenario::{Scenario, ScenarioLimits};

/// A circle-crossing scenario with `count` pedestrians of `model`, optionally with paper_s4's
/// wall. The robot drives along the bottom, out of the crowd's way, so no episode ends early:
/// every step pays for the whole crowd, its observation and the replan.
fn scenario(model: &str, count: usize, wall: bool) -> Scenario {
    let wall = if wall {
        "[[obstacles]]\nkind = \"segment\"\nfrom = [-1.5, 2.5]\nto = [1.5, 2.5]\nthickness = 0.2\n"
    } else {
        ""
    };
    let text = format!(
        "name = \"bench\"\ntime_limit = 1000.0\n[robot]\nstart = [-6.0, -6.5]\ngoal = [6.0, -6.5]\nv_pref = 0.5\n\
         [crowd]\nmodel = \"{model}\"\nobservation_noise = 0.05\n[crowd.generator]\nkind = \"circle_crossing\"\n\
         count = {count}\nradius = 4.0\n{wall}[map]\nresolution = 0.1\nbounds = [[-7.0, -7.0], [7.0, 7.0]]\n"
    );
    Scenario::from_toml(&text, "bench", ScenarioLimits::default()).expect("bench scenario")
}

/// An environment of [`scenario`] with `cfg`, 2 s into episode 1, when the crowd is converging on
/// the centre.
pub fn warmed_env_with(model: &str, count: usize, wall: bool, cfg: EnvConfig) -> Env {
    let mut env = Env::new(scenario(model, count, wall), cfg).expect("env");
    env.reset(1).expect("reset");
    let mut policy = AStarFollow;
    for _ in 0..8 {
        let a = policy.act(env.observation(), env.world());
        env.step(a);
    }
    env
}
