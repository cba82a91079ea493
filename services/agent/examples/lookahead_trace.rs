//! Prints, step by step, what a learned Social A\* policy weighed: the robot's pose, d_g, θ to
//! the local goal, the chosen action and the best four lookahead scores R·scale + γ_s·V(J')
//! beside standing still, and where the people within 3 m are. The way to see why a robot dithers or freezes (it shows which value
//! differences decided); the environment constants come from the checkpoint's own record
//! ([`registry::load_as_trained`]).
//!
//! ```sh
//! cargo run --release -p socialstar-agent --example lookahead_trace -- \
//!     configs/models/social-astar.safetensors circle_crossing 23 [FIRST_STEP]
//! ```

mod common;

use socialstar_agent::registry;
use socialstar_sim::env::Env;
use socialstar_sim::families::{Family, Split, Spread};
use socialstar_sim::scenario::Scenario;

fn main() {
    // Display, not Debug: the message names the file and what is wrong with it.
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [path, scenario, seed, rest @ ..] = args.as_slice() else {
        return Err("usage: lookahead_trace CHECKPOINT SCENARIO|FAMILY#LAYOUT SEED [FIRST_STEP]".into());
    };
    let seed: u64 = seed.parse().map_err(|e| format!("SEED `{seed}`: {e}"))?;
    let first: usize = rest.first().map_or(Ok(0), |s| s.parse()).map_err(|e| format!("FIRST_STEP: {e}"))?;
    let (mut policy, env_cfg) = registry::load_as_trained(path.as_ref())?;
    // `door#24`: test layout 24 of a suite family; anything else a scenario name or file.
    let scenario = match scenario.split_once('#') {
        Some((family, index)) => {
            let family = Family::by_name(family).ok_or_else(|| format!("unknown family `{family}`"))?;
            let index: u64 = index.parse().map_err(|e| format!("layout `{index}`: {e}"))?;
            family.scenario(Split::Test, index, Spread::Test)?
        }
        None => Scenario::load(scenario)?,
    };
    let mut env = Env::new(scenario, env_cfg)?;
    common::episode(&mut env, &mut policy, seed, |policy, d| {
        let (obs, chosen, action) = (d.obs, d.chosen, d.action);
        if d.env.steps() >= first {
            let batch = policy.last_lookahead().batch.clone();
            let values = policy.values(&batch);
            let (la, scale) = (policy.last_lookahead(), policy.reward_scale());
            let score = |i: usize| la.score_of(i, &values, scale, d.discount);
            let mut order: Vec<usize> = (0..values.len()).collect();
            order.sort_by(|&a, &b| score(b).total_cmp(&score(a)));
            let top: Vec<String> = order.iter().take(4).map(|&i| format!("{i}:{:.3}", score(i))).collect();
            let nearest = obs.humans.iter().map(|h| (h.pos - obs.pos).norm()).fold(f64::INFINITY, f64::min);
            let within: Vec<String> = obs
                .humans
                .iter()
                .filter(|h| (h.pos - obs.pos).norm() < 3.0)
                .map(|h| format!("({:.1},{:.1})", h.pos.x, h.pos.y))
                .collect();
            println!(
                "t {:5.2} pos ({:5.2},{:5.2}) heading {:5.2} d_g {:5.2} θ {:5.2} | chose {chosen} {action:?} | \
                 best {} | stop {:.3} | nearest person {nearest:.2} m, within 3 m {}",
                obs.time,
                obs.pos.x,
                obs.pos.y,
                obs.heading,
                obs.d_g,
                obs.theta_gl,
                top.join(" "),
                score(0),
                within.join(" ")
            );
        }
        Ok(())
    })?;
    println!("{:?} after {} steps", env.outcome(), env.steps());
    Ok(())
}
