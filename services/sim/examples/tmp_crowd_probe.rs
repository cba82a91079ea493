// Throwaway probe (deleted afterwards).
use socialstar_sim::crowd::Agent;
use socialstar_sim::env::{Env, EnvConfig};
use socialstar_sim::policy::{AStarFollow, Policy};
use socialstar_sim::scenario::{Scenario, ScenarioLimits};
use std::hint::black_box;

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

fn warmed_env(model: &str, count: usize, wall: bool) -> Env {
    let mut env = Env::new(scenario(model, count, wall), EnvConfig::default()).expect("env");
    env.reset(1).expect("reset");
    let mut policy = AStarFollow;
    for _ in 0..8 {
        let a = policy.act(env.observation(), env.world());
        env.step(a);
    }
    env
}

fn main() {
    let mode = std::env::args().nth(1).unwrap_or_default();
    if mode == "traj" {
        // 100 crowd steps of 7 agents with the wall; print positions.
        let env = warmed_env("sfm", 7, true);
        let mut crowd = env.crowd().clone();
        let obstacles = env.world().obstacles.clone();
        let r = env.robot();
        let robot = Agent { pos: r.pos, vel: r.vel, radius: r.radius, v_pref: r.v_pref };
        for _ in 0..100 {
            crowd.step(0.25, &robot, &obstacles);
            for h in crowd.humans() {
                println!("{:e} {:e}", h.agent.pos.x, h.agent.pos.y);
            }
        }
        return;
    }
    let wall = mode == "wall";
    let count = if mode == "20" { 20 } else { 7 };
    let env = warmed_env("sfm", count, wall);
    let crowd = env.crowd().clone();
    let obstacles = env.world().obstacles.clone();
    let r = env.robot();
    let robot = Agent { pos: r.pos, vel: r.vel, radius: r.radius, v_pref: r.v_pref };
    let iters: usize = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let mut crowds: Vec<_> = (0..iters).map(|_| crowd.clone()).collect();
    let t = std::time::Instant::now();
    for c in crowds.iter_mut() {
        c.step(0.25, &robot, &obstacles);
        black_box(&c);
    }
    let el = t.elapsed();
    eprintln!("{mode}: {:.3} us/step", el.as_secs_f64() * 1e6 / iters as f64);
}
