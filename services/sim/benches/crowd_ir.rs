//! Instruction counts of one crowd step for BENCHMARKS.md: the crowd states of the `sim`
//! benchmark, stepped inside `measured` so callgrind counts nothing else (the counts do not depend
//! on other load on the machine, unlike times):
//!
//! ```sh
//! cargo bench -p socialstar-sim --bench crowd_ir --no-run   # prints the binary's path
//! valgrind --tool=callgrind --toggle-collect='crowd_ir::measured' <binary> sfm/7/wall 1000
//! ```
//!
//! Instructions per crowd step = the `Collected` total ÷ 1000; for `crossing/N` cases ÷ (1000 · 40),
//! per decision. Cases: `sfm/7/wall`, `sfm/7/open`, `sfm/20/open`, `orca/5/open`, `orca/10/open`,
//! `orca/20/open` (the `crowd_step` states), `crossing/6`, `crossing/11`, `crossing/21` (RVO2's
//! 40-step circle crossing of `crowd_crossing`); append `/every_step` or `/every_substep` to an
//! ORCA case for that `OrcaParams::replan`. Valgrind hides AVX-512 from the program, so the counts
//! are those of the AVX2 kernels. Without valgrind (`cargo bench --bench crowd_ir`) it prints the
//! fastest batch of every case, a timing that other load disturbs less than a mean.

mod common;

use socialstar_sim::crowd::orca::{OrcaParams, OrcaReplan};
use socialstar_sim::crowd::sfm::SfmParams;
use socialstar_sim::crowd::{Agent, Crowd, CrowdModelKind, Human};
use socialstar_sim::env::EnvConfig;
use socialstar_sim::obstacles::ObstacleSet;
use socialstar_sim::Vec2;
use std::hint::black_box;
use std::time::Instant;

const CASES: [&str; 12] = [
    "sfm/7/wall",
    "sfm/7/open",
    "sfm/20/open",
    "orca/5/open",
    "orca/10/open",
    "orca/20/open",
    "crossing/6",
    "crossing/11",
    "crossing/21",
    "crossing/6/every_step",
    "crossing/11/every_step",
    "crossing/21/every_step",
];

/// The crowd, the robot it may see, the obstacles, and the decisions one run takes.
struct Case {
    crowd: Crowd,
    robot: Agent,
    obstacles: ObstacleSet,
    decisions: usize,
}

fn replan(name: &str) -> OrcaReplan {
    if name.ends_with("/every_step") {
        OrcaReplan::EveryStep
    } else if name.ends_with("/every_substep") {
        OrcaReplan::EverySubstep
    } else {
        OrcaReplan::WhenInfeasible
    }
}

/// `sim`'s `crowd_step` state: the bench scenario 2 s into episode 1.
fn warmed(model: &str, count: usize, wall: bool, replan: OrcaReplan) -> Case {
    let mut cfg = EnvConfig::default();
    cfg.orca.replan = replan;
    let env = common::warmed_env_with(model, count, wall, cfg);
    let r = env.robot();
    let robot = Agent { pos: r.pos, vel: r.vel, radius: r.radius, v_pref: r.v_pref };
    Case { crowd: env.crowd().clone(), robot, obstacles: env.world().obstacles.clone(), decisions: 1 }
}

/// `sim`'s `crowd_crossing` state: RVO2's circle crossing from rest, 40 decisions.
fn crossing(n: usize, replan: OrcaReplan) -> Case {
    let humans = Human::antipodal_circle(n, 4.0);
    let params = OrcaParams { replan, ..OrcaParams::default() };
    let crowd = Crowd::new(humans, CrowdModelKind::Orca, SfmParams::default(), params, &ObstacleSet::default(), false);
    let robot = Agent { pos: Vec2::new(100.0, 100.0), vel: Vec2::zeros(), radius: 0.3, v_pref: 1.0 };
    Case { crowd, robot, obstacles: ObstacleSet::default(), decisions: 40 }
}

fn case(name: &str) -> Option<Case> {
    let parts: Vec<&str> = name.split('/').collect();
    let count = parts.get(1)?.parse().ok()?;
    match parts[0] {
        "crossing" => Some(crossing(count, replan(name))),
        model @ ("sfm" | "orca") => Some(warmed(model, count, parts.get(2) == Some(&"wall"), replan(name))),
        _ => None,
    }
}

/// One run of the case from its start: what callgrind counts.
#[inline(never)]
fn measured(crowd: &mut Crowd, case: &Case) {
    for _ in 0..case.decisions {
        crowd.step(0.25, &case.robot, &case.obstacles);
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    if let Some(name) = args.first() {
        let Some(case) = case(name) else {
            eprintln!("unknown case {name}; cases: {}", CASES.join(", "));
            std::process::exit(2);
        };
        let runs: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1000);
        let mut crowd = case.crowd.clone();
        for _ in 0..runs {
            crowd.clone_from(&case.crowd);
            measured(&mut crowd, &case);
        }
        black_box(&crowd);
        return;
    }
    // `cargo bench`: the fastest of 300 batches of 32 runs, per decision.
    for name in CASES {
        let case = case(name).expect("known case");
        let mut crowds: Vec<Crowd> = vec![case.crowd.clone(); 32];
        let mut best = f64::INFINITY;
        for _ in 0..300 {
            for c in crowds.iter_mut() {
                c.clone_from(&case.crowd);
            }
            let t = Instant::now();
            for c in crowds.iter_mut() {
                measured(c, &case);
            }
            best = best.min(t.elapsed().as_secs_f64() / (32 * case.decisions) as f64);
            black_box(&crowds);
        }
        println!("{name:24} {:9.3} µs per decision (fastest batch)", best * 1e6);
    }
}
