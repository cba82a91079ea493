//! Simulator benchmarks: one decision step of the environment, the crowd step alone, and A*.
//! Run with `cargo bench -p socialstar-sim --bench sim`; figures go to BENCHMARKS.md.

mod common;

use common::warmed_env_with;
use criterion::{criterion_group, criterion_main, BatchSize, Bencher, BenchmarkId, Criterion};
use socialstar_sim::crowd::orca::{OrcaParams, OrcaReplan};
use socialstar_sim::crowd::sfm::SfmParams;
use socialstar_sim::crowd::{Agent, Crowd, CrowdModelKind, Human};
use socialstar_sim::env::{Env, EnvConfig};
use socialstar_sim::grid::{astar, DistanceField, OccupancyGrid};
use socialstar_sim::obstacles::ObstacleSet;
use socialstar_sim::policy::{AStarFollow, Policy};
use socialstar_sim::scenario::{Scenario, ScenarioLimits};
use socialstar_sim::Vec2;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// An environment 2 s into an episode, when the crowd is converging on the centre.
fn warmed_env(model: &str, count: usize, wall: bool) -> Env {
    warmed_env_with(model, count, wall, EnvConfig::default())
}

/// Times `step` on a few copies of `template`, each reset to it before every timed batch, so a
/// timed step starts from the template's state with its copy in cache, as a crowd or an
/// environment is during an episode. (Criterion's `iter_batched_ref` steps batches of fresh
/// copies large enough to fall out of the cache, which made the times swing by up to 1.7×.)
fn bench_copies<T: Clone>(b: &mut Bencher, template: &T, mut step: impl FnMut(&mut T)) {
    const COPIES: usize = 16;
    let mut copies = vec![template.clone(); COPIES];
    b.iter_custom(|iters| {
        let mut total = Duration::ZERO;
        let mut left = iters;
        while left > 0 {
            let k = left.min(COPIES as u64) as usize;
            for copy in &mut copies[..k] {
                copy.clone_from(template);
            }
            let t = Instant::now();
            for copy in &mut copies[..k] {
                step(copy);
            }
            total += t.elapsed();
            left -= k as u64;
        }
        total
    })
}

fn env_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_step");
    for model in ["sfm", "orca"] {
        for count in [5, 7, 20] {
            for wall in [false, true] {
                let env = warmed_env(model, count, wall);
                let mut policy = AStarFollow;
                let action = policy.act(env.observation(), env.world());
                let id = format!("{model}/{count}/{}", if wall { "wall" } else { "open" });
                group.bench_function(BenchmarkId::from_parameter(id), |b| {
                    bench_copies(b, &env, |e| {
                        black_box(e.step(action));
                    })
                });
            }
        }
    }
    group.finish();
}

fn crowd_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("crowd_step");
    let cases = [
        ("orca", 5, false),
        ("orca", 10, false),
        ("orca", 20, false),
        ("orca_every_step", 5, false),
        ("orca_every_step", 10, false),
        ("orca_every_step", 20, false),
        ("sfm", 7, true),
        ("sfm", 7, false),
        ("sfm", 20, false),
    ];
    for (model, count, wall) in cases {
        let mut cfg = EnvConfig::default();
        if model == "orca_every_step" {
            cfg.orca.replan = OrcaReplan::EveryStep;
        }
        let env = warmed_env_with(if model == "sfm" { "sfm" } else { "orca" }, count, wall, cfg);
        let crowd = env.crowd().clone();
        let obstacles = env.world().obstacles.clone();
        let r = env.robot();
        let robot = Agent { pos: r.pos, vel: r.vel, radius: r.radius, v_pref: r.v_pref };
        let id = format!("{model}/{count}/{}", if wall { "wall" } else { "open" });
        group.bench_function(BenchmarkId::from_parameter(id), |b| {
            bench_copies(b, &crowd, |cr| cr.step(0.25, &robot, &obstacles))
        });
    }
    group.finish();
}

/// RVO2's own benchmark protocol (benches/rvo2/circle.cc, timed by rvo2_reference.sh): `n`
/// agents on a circle of 4 m (angle i·2π/n + 0.01 i) walking to the antipodes from rest, 40
/// decisions of 0.25 s. All `n` are pedestrians here (RVO2's n includes the robot as an agent).
fn rvo2_crossing(n: usize, replan: OrcaReplan) -> Crowd {
    let humans = Human::antipodal_circle(n, 4.0);
    let params = OrcaParams { replan, ..OrcaParams::default() };
    Crowd::new(humans, CrowdModelKind::Orca, SfmParams::default(), params, &ObstacleSet::default(), false)
}

/// The mean time of one decision step over RVO2's 40-step crossing (the figure `circle.cc`
/// reports for `doStep`).
fn crowd_crossing(c: &mut Criterion) {
    let mut group = c.benchmark_group("crowd_crossing");
    let robot = Agent { pos: Vec2::new(100.0, 100.0), vel: Vec2::zeros(), radius: 0.3, v_pref: 1.0 };
    let obstacles = ObstacleSet::default();
    for (name, replan) in [("orca", OrcaReplan::WhenInfeasible), ("orca_every_step", OrcaReplan::EveryStep)] {
        for n in [6, 11, 21] {
            let start = rvo2_crossing(n, replan);
            group.bench_function(BenchmarkId::new(name, n), |b| {
                b.iter_custom(|episodes| {
                    let mut total = Duration::ZERO;
                    for _ in 0..episodes {
                        let mut crowd = start.clone();
                        let t = Instant::now();
                        for _ in 0..40 {
                            crowd.step(0.25, &robot, &obstacles);
                        }
                        total += t.elapsed();
                        black_box(&crowd);
                    }
                    total / 40
                })
            });
        }
    }
    group.finish();
}

fn planning(c: &mut Criterion) {
    // A 20 m × 20 m map at 0.1 m (40 000 cells) with a long wall and an L-block in the way.
    let text = "name = \"plan\"\ntime_limit = 10.0\n[robot]\nstart = [-9.0, -9.0]\ngoal = [9.0, 9.0]\n\
        [[obstacles]]\nkind = \"segment\"\nfrom = [-8.0, 2.0]\nto = [6.0, 2.0]\nthickness = 0.2\n\
        [[obstacles]]\nkind = \"polygon\"\npoints = [[2.0, -6.0], [8.0, -6.0], [8.0, -5.0], [3.0, -5.0], [3.0, 0.0], [2.0, 0.0]]\n\
        [map]\nresolution = 0.1\nbounds = [[-10.0, -10.0], [10.0, 10.0]]\n";
    let s = Scenario::from_toml(text, "plan", ScenarioLimits::default()).expect("plan scenario");
    let grid = OccupancyGrid::new(Vec2::new(-10.0, -10.0), Vec2::new(10.0, 10.0), 0.1, &s.obstacles, 0.3);
    let start = grid.cell_of(Vec2::new(-9.0, -9.0)).expect("start");
    let goal = grid.cell_of(Vec2::new(9.0, 9.0)).expect("goal");
    let mut group = c.benchmark_group("plan_20m_0.1");
    group.bench_function("astar", |b| b.iter(|| black_box(astar(&grid, start, goal))));
    group.bench_function("distance_field", |b| {
        b.iter_batched(
            || grid.clone(),
            |g| black_box(DistanceField::new(g, Vec2::new(9.0, 9.0))),
            BatchSize::SmallInput,
        )
    });
    let field = DistanceField::new(grid.clone(), Vec2::new(9.0, 9.0)).expect("field");
    let mut scratch = Vec::new();
    group.bench_function("replan_from_field", |b| {
        b.iter(|| {
            let p = Vec2::new(-1.0, 0.5);
            black_box((field.distance(p), field.local_goal(p, 2.5, &mut scratch)))
        })
    });
    group.bench_function("rasterise_grid", |b| {
        b.iter(|| black_box(OccupancyGrid::new(Vec2::new(-10.0, -10.0), Vec2::new(10.0, 10.0), 0.1, &s.obstacles, 0.3)))
    });
    group.finish();
}

criterion_group!(benches, env_step, crowd_step, crowd_crossing, planning);
criterion_main!(benches);
