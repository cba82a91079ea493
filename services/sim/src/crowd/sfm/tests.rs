//! The social force's tests: the lane kernels against the scalar reference bit for bit, and the
//! model's behaviour (relaxation, walls, passing, groups, clamps, degenerate inputs).

use super::step::Surroundings;
use super::*;
use crate::crowd::fixtures::{agent, chevron};
use crate::obstacles::Polygon;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DT: f64 = 0.05;

/// Preferred velocity toward `goal`, slowing within 0.5 m as `Human::preferred_velocity`.
fn toward(a: &Agent, goal: Vec2) -> Vec2 {
    let to = goal - a.pos;
    let d = to.norm();
    if d < 1e-3 {
        Vec2::zeros()
    } else {
        to / d * a.v_pref.min(d / 0.5)
    }
}

/// What one simulated run measured.
#[derive(Debug, Default)]
struct Run {
    /// Smallest centre distance minus sum of radii over all pairs and sub-steps (m).
    min_gap: f64,
    /// Largest |v| / v_pref seen.
    max_speed_ratio: f64,
    /// Largest distance of any agent to its goal at the end (m).
    max_goal_dist: f64,
    /// Mean pairwise centre distance over the run (m).
    mean_pair_dist: f64,
}

/// Runs `agents` toward `goals` for `duration` seconds in sub-steps of `DT`.
fn simulate(
    model: &mut SocialForce,
    agents: &mut [Agent],
    goals: &[Vec2],
    groups: &[Option<u32>],
    obstacles: &ObstacleSet,
    duration: f64,
) -> Run {
    let mut run = Run { min_gap: f64::INFINITY, ..Run::default() };
    let mut preferred = vec![Vec2::zeros(); agents.len()];
    let steps = (duration / DT).round() as usize;
    let (mut pair_sum, mut pair_count) = (0.0, 0usize);
    for _ in 0..steps {
        for (p, (a, g)) in preferred.iter_mut().zip(agents.iter().zip(goals)) {
            *p = toward(a, *g);
        }
        model.step(agents, &preferred, groups, &[], obstacles, DT);
        for (i, a) in agents.iter().enumerate() {
            run.max_speed_ratio = run.max_speed_ratio.max(a.vel.norm() / a.v_pref);
            for b in &agents[i + 1..] {
                let d = (a.pos - b.pos).norm();
                run.min_gap = run.min_gap.min(d - a.radius - b.radius);
                pair_sum += d;
                pair_count += 1;
            }
        }
    }
    run.mean_pair_dist = pair_sum / pair_count.max(1) as f64;
    run.max_goal_dist = agents.iter().zip(goals).map(|(a, g)| (a.pos - g).norm()).fold(0.0, f64::max);
    run
}

/// CrowdNav-style circle crossing: `n` agents on a circle of radius 4 m walking to the
/// antipode, with small seeded noise on the start angle and radius.
fn circle_crossing(n: usize, seed: u64) -> (Vec<Agent>, Vec<Vec2>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut agents = Vec::with_capacity(n);
    let mut goals = Vec::with_capacity(n);
    for k in 0..n {
        let angle = std::f64::consts::TAU * k as f64 / n as f64 + rng.random_range(-0.05..0.05);
        let r = 4.0 + rng.random_range(-0.1..0.1);
        let p = Vec2::new(angle.cos(), angle.sin()) * r;
        agents.push(agent(p.x, p.y));
        goals.push(-p);
    }
    (agents, goals)
}

fn no_groups(n: usize) -> Vec<Option<u32>> {
    vec![None; n]
}

/// Every instruction set the lane kernels can run with on this CPU.
fn isas() -> Vec<lanes::Isa> {
    let all = lanes::Isa::available();
    println!("instruction sets tested: {all:?}");
    all
}

/// Puts `agents` into the model's agent lanes, as `step` does.
fn load_lanes(m: &mut SocialForce, agents: &[Agent]) {
    let l = &mut m.agent_lanes;
    l.resize(agents.len());
    for (i, a) in agents.iter().enumerate() {
        (l.px[i], l.py[i], l.vx[i], l.vy[i], l.r[i]) = (a.pos.x, a.pos.y, a.vel.x, a.vel.y, radius(a));
    }
}

fn same_bits(a: Vec2, b: Vec2) -> bool {
    a.x.to_bits() == b.x.to_bits() && a.y.to_bits() == b.y.to_bits()
}

/// overlapping or far away, with random velocities.
fn awkward_agents(rng: &mut ChaCha8Rng, n: usize) -> Vec<Agent> {
    (0..n)
        .map(|i| {
            let mut a = agent(rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0));
            a.vel = Vec2::new(rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5));
            a.radius = rng.random_range(0.2..0.4);
            match i % 9 {
                0 => a.pos = Vec2::new(-3.0, 1.9), // a wall's corner
                1 => a.pos = Vec2::new(0.5, 2.1),  // on the wall's top face
                2 => a.pos = Vec2::new(0.2, 2.0),  // inside the wall
                3 => a.pos = Vec2::new(20.0, -30.0),
                _ => {}
            }
            a
        })
        .collect()
}

fn awkward_obstacles() -> ObstacleSet {
    ObstacleSet::new(vec![
        Polygon::from_segment(Vec2::new(-3.0, 2.0), Vec2::new(3.0, 2.0), 0.2).unwrap(),
        chevron(),
        Polygon::new(vec![Vec2::new(2.5, -1.0), Vec2::new(3.5, 0.5), Vec2::new(2.0, 0.2)]).unwrap(),
        // Twelve vertices: more than the kernels unroll.
        Polygon::new(
            (0..12)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / 12.0;
                    Vec2::new(-3.0 + 0.8 * a.cos(), -2.5 + 0.5 * a.sin())
                })
                .collect(),
        )
        .unwrap(),
    ])
}

#[test]
fn obstacle_lanes_match_the_scalar_force_bit_for_bit() {
    let obstacles = awkward_obstacles();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for isa in isas() {
        let mut m = SocialForce::new(SfmParams::default());
        m.isa = isa;
        for round in 0..200 {
            let mut agents = awkward_agents(&mut rng, 1 + round % 23);
            if round == 7 {
                agents[0].pos = Vec2::new(f64::NAN, 0.0);
                agents[1].vel = Vec2::zeros(); // exactly on the boundary and at rest
            }
            load_lanes(&mut m, &agents);
            m.obstacle_terms(&agents, &[], &obstacles);
            for (i, a) in agents.iter().enumerate() {
                let want = SocialForce::obstacle_force(&m.consts.1, a.pos, a.vel, radius(a), &obstacles);
                let got = Vec2::new(m.agent_lanes.ox[i], m.agent_lanes.oy[i]);
                assert!(same_bits(got, want), "{isa:?} agent {a:?}: {got:?} vs {want:?}");
            }
        }
    }
}

#[test]
fn pair_lanes_match_the_scalar_pair_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for isa in isas() {
        for params in [SfmParams::default(), SfmParams { body_factor: 0.0, social_factor: 0.0, ..SfmParams::default() }]
        {
            let mut m = SocialForce::new(params);
            m.isa = isa;
            for round in 0..200 {
                let mut agents = awkward_agents(&mut rng, 1 + round % 23);
                if agents.len() > 5 {
                    agents[5].pos = agents[4].pos; // coincident
                    if round % 2 == 0 {
                        agents[5].vel = agents[4].vel; // ... and at rest relative to each other
                    }
                }
                load_lanes(&mut m, &agents);
                m.pair_forces(agents.len());
                let mut p = 0;
                for i in 0..agents.len() {
                    for j in i + 1..agents.len() {
                        let (a, b) = (&agents[i], &agents[j]);
                        let want = SocialForce::pair(&m.consts.1, a.pos, a.vel, b.pos, b.vel, radius(a) + radius(b));
                        let got = Vec2::new(m.pair_lanes.fx[p], m.pair_lanes.fy[p]);
                        assert!(same_bits(got, want), "{isa:?} pair {a:?} {b:?}: {got:?} vs {want:?}");
                        p += 1;
                    }
                }
            }
        }
    }
}

#[test]
fn step_is_the_scalar_reference_bit_for_bit() {
    // Walls, groups, a visible robot, crowds of every size up to 24, over whole episodes.
    let obstacles = awkward_obstacles();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for isa in isas() {
        for n in [1, 2, 3, 5, 7, 8, 9, 16, 24] {
            let mut fast = SocialForce::new(SfmParams::default());
            fast.isa = isa;
            let mut reference = SocialForce::new(SfmParams::default());
            let mut agents = awkward_agents(&mut rng, n);
            let goals: Vec<Vec2> = agents.iter().map(|a| -a.pos).collect();
            let groups: Vec<Option<u32>> = (0..n).map(|i| (i % 3 == 0).then_some((i % 2) as u32)).collect();
            let robot = [Agent { vel: Vec2::new(0.5, 0.0), ..agent(-2.0, 0.0) }];
            let mut expected = agents.clone();
            for step in 0..300 {
                let preferred: Vec<Vec2> = agents.iter().zip(&goals).map(|(a, g)| toward(a, *g)).collect();
                let groups = if step % 2 == 0 { &groups[..] } else { &[] };
                fast.step(&mut agents, &preferred, groups, &robot, &obstacles, DT);
                let surroundings =
                    Surroundings { preferred: &preferred, groups, others: &robot, obstacles: &obstacles };
                reference.step_scalar(&mut expected, &surroundings, DT);
                for (a, b) in agents.iter().zip(&expected) {
                    assert!(same_bits(a.pos, b.pos) && same_bits(a.vel, b.vel), "{isa:?} n {n} step {step}");
                }
            }
        }
    }
}

#[test]
fn lone_agent_relaxes_to_preferred_velocity_with_tau() {
    let params = SfmParams::default();
    let tau = params.relaxation_time;
    let mut m = SocialForce::new(params);
    let mut agents = [agent(0.0, 0.0)];
    let pref = [Vec2::new(1.0, 0.0)];
    let mut t = 0.0;
    for k in 1..=60 {
        m.step(&mut agents, &pref, &[None], &[], &ObstacleSet::default(), DT);
        t += DT;
        // Semi-implicit Euler of dv/dt = (v0 − v)/τ: v_k = 1 − (1 − dt/τ)^k exactly.
        let exact = 1.0 - (1.0 - DT / tau).powi(k);
        assert!((agents[0].vel.x - exact).abs() < 1e-12);
        assert!(agents[0].vel.y.abs() < 1e-15);
        // ... which follows the continuous 1 − e^{−t/τ} closely.
        assert!((agents[0].vel.x - (1.0 - (-t / tau).exp())).abs() < 0.04);
    }
    // After one τ it has covered 1 − 1/e of the way; after 6 τ it walks at v_pref.
    assert!((agents[0].vel.x - 1.0).abs() < 1e-2);
    // Wanting to stand brings it to rest with the same time constant.
    for _ in 0..10 {
        m.step(&mut agents, &[Vec2::zeros()], &[None], &[], &ObstacleSet::default(), DT);
    }
    assert!((agents[0].vel.x - (1.0 - DT / tau).powi(10)).abs() < 1e-2);
}

#[test]
fn agent_walking_at_a_wall_is_repelled_and_never_enters_it() {
    // A wall across the path: its face is at y = 1.9; the agent walks +y at full speed.
    let wall = Polygon::from_segment(Vec2::new(-3.0, 2.0), Vec2::new(3.0, 2.0), 0.2).unwrap();
    let obstacles = ObstacleSet::new(vec![wall]);
    for v_pref in [0.5, 1.0, 1.5] {
        let mut m = SocialForce::new(SfmParams::default());
        let mut a = agent(0.0, -1.0);
        a.v_pref = v_pref;
        a.vel = Vec2::new(0.0, v_pref);
        let mut agents = [a];
        let goal = Vec2::new(0.0, 5.0);
        let mut closest = f64::INFINITY;
        for _ in 0..400 {
            let start = agents[0].pos;
            let pref = [toward(&agents[0], goal)];
            m.step(&mut agents, &pref, &[None], &[], &obstacles, DT);
            let end = agents[0].pos;
            assert!(!obstacles.swept_disc_hits(start, end, 0.3), "entered at v_pref {v_pref}");
            closest = closest.min(obstacles.distance(end) - 0.3);
        }
        // It is held off the wall, well clear of it, and has come to rest there.
        assert!(closest > 0.05, "v_pref {v_pref}: closest {closest}");
        assert!(agents[0].vel.norm() < 1e-3);
        assert!(agents[0].pos.y < 1.6);
    }
}

#[test]
fn agent_inside_an_obstacle_is_pushed_out() {
    let block = Polygon::from_segment(Vec2::new(-1.0, 0.0), Vec2::new(1.0, 0.0), 1.0).unwrap();
    let obstacles = ObstacleSet::new(vec![block]);
    let mut m = SocialForce::new(SfmParams::default());
    let mut agents = [agent(0.3, 0.2)];
    for _ in 0..100 {
        m.step(&mut agents, &[Vec2::zeros()], &[None], &[], &obstacles, DT);
        assert!(agents[0].pos.x.is_finite() && agents[0].pos.y.is_finite());
    }
    assert!(obstacles.distance(agents[0].pos) > 0.3, "{:?}", agents[0].pos);
}

#[test]
fn pedestrian_force_brakes_and_turns_away() {
    let m = SocialForce::new(SfmParams::default());
    let mut me = agent(0.0, 0.0);
    me.vel = Vec2::new(1.0, 0.0);
    // Someone standing ahead, slightly to the left: slow down and sidestep to the right.
    let other = agent(2.0, 0.2);
    let f = m.force(&me, me.vel, &[other], &ObstacleSet::default());
    assert!(f.x < 0.0 && f.y < 0.0, "{f:?}");
    // Mirror image: to the right, sidestep left.
    let f = m.force(&me, me.vel, &[agent(2.0, -0.2)], &ObstacleSet::default());
    assert!(f.x < 0.0 && f.y > 0.0, "{f:?}");
    // Exactly head-on: pass on the right.
    let f = m.force(&me, me.vel, &[agent(2.0, 0.0)], &ObstacleSet::default());
    assert!(f.x < 0.0 && f.y < 0.0, "{f:?}");
    // Far behind and walking the same way: nothing.
    let mut behind = agent(-20.0, 0.0);
    behind.vel = me.vel;
    assert_eq!(m.force(&me, me.vel, &[behind], &ObstacleSet::default()), Vec2::zeros());
}

#[test]
fn pair_forces_obey_newtons_third_law() {
    let k = Derived::new(&SfmParams::default());
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..1000 {
        let mut v = || Vec2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
        let (pi, vi, pj, vj) = (v(), v(), v(), v());
        let fij = SocialForce::pair(&k, pi, vi, pj, vj, 0.6);
        let fji = SocialForce::pair(&k, pj, vj, pi, vi, 0.6);
        assert!((fij + fji).norm() <= 1e-9 * (1.0 + fij.norm()), "{fij:?} {fji:?}");
    }
}

#[test]
fn step_applies_the_force_of_force() {
    // `force` (the robot's policy) and `step` agree on the same situation.
    let wall = Polygon::from_segment(Vec2::new(-3.0, 1.0), Vec2::new(3.0, 1.0), 0.2).unwrap();
    let obstacles = ObstacleSet::new(vec![wall]);
    let m0 = SocialForce::new(SfmParams::default());
    let mut a = agent(0.0, 0.0);
    a.vel = Vec2::new(0.3, 0.2);
    let mut b = agent(1.2, 0.4);
    b.vel = Vec2::new(-0.5, 0.0);
    let pref = Vec2::new(0.5, 0.0);
    let f = m0.force(&a, pref, &[b], &obstacles);
    let mut m = SocialForce::new(SfmParams::default());
    let mut agents = [a];
    m.step(&mut agents, &[pref], &[None], &[b], &obstacles, DT);
    let expected = a.vel + f * DT;
    assert!(expected.norm() < 1.3);
    assert!((agents[0].vel - expected).norm() < 1e-12);
    assert!((agents[0].pos - (a.pos + expected * DT)).norm() < 1e-12);
}

#[test]
fn head_on_agents_deflect_and_pass_without_overlap() {
    for offset in [0.0, 0.05, -0.2] {
        let mut m = SocialForce::new(SfmParams::default());
        let mut agents = [agent(-4.0, 0.0), agent(4.0, offset)];
        let goals = [Vec2::new(4.0, 0.0), Vec2::new(-4.0, offset)];
        let mut max_lateral: f64 = 0.0;
        let mut min_gap = f64::INFINITY;
        let mut preferred = [Vec2::zeros(); 2];
        for _ in 0..400 {
            for (p, (a, g)) in preferred.iter_mut().zip(agents.iter().zip(&goals)) {
                *p = toward(a, *g);
            }
            m.step(&mut agents, &preferred, &no_groups(2), &[], &ObstacleSet::default(), DT);
            min_gap = min_gap.min((agents[0].pos - agents[1].pos).norm() - 0.6);
            max_lateral = max_lateral.max(agents[0].pos.y.abs());
        }
        assert!(min_gap > 0.0, "offset {offset}: overlap {min_gap}");
        assert!(max_lateral > 0.1, "offset {offset}: no deflection");
        for (a, g) in agents.iter().zip(&goals) {
            assert!((a.pos - g).norm() < 0.05, "offset {offset}: {:?} not at {g:?}", a.pos);
        }
    }
}

#[test]
fn circle_crossing_of_20_keeps_discs_apart() {
    let mut worst = f64::INFINITY;
    let mut worst_speed: f64 = 0.0;
    let mut worst_goal: f64 = 0.0;
    for seed in 0..20 {
        let (mut agents, goals) = circle_crossing(20, seed);
        let mut m = SocialForce::new(SfmParams::default());
        let run = simulate(&mut m, &mut agents, &goals, &no_groups(20), &ObstacleSet::default(), 40.0);
        worst = worst.min(run.min_gap);
        worst_speed = worst_speed.max(run.max_speed_ratio);
        worst_goal = worst_goal.max(run.max_goal_dist);
    }
    // Measured over 100 seeds: the smallest gap between two discs is 0.09 m.
    assert!(worst > 0.05, "min gap {worst}");
    assert!(worst_speed <= 1.3 + 1e-12, "speed ratio {worst_speed}");
    // Everybody arrives (near) their goal.
    assert!(worst_goal < 0.3, "goal distance {worst_goal}");
}

#[test]
fn speed_never_exceeds_the_clamp() {
    // Pushy start: agents packed tightly, some overlapping, in a corridor.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let walls = ObstacleSet::new(vec![
        Polygon::from_segment(Vec2::new(-5.0, 1.0), Vec2::new(5.0, 1.0), 0.2).unwrap(),
        Polygon::from_segment(Vec2::new(-5.0, -1.0), Vec2::new(5.0, -1.0), 0.2).unwrap(),
    ]);
    let mut agents: Vec<Agent> = (0..12)
        .map(|i| {
            let mut a = agent(-2.0 + 0.35 * i as f64, rng.random_range(-0.5..0.5));
            a.v_pref = rng.random_range(0.5..1.5);
            a
        })
        .collect();
    let goals: Vec<Vec2> = (0..12).map(|i| Vec2::new(if i % 2 == 0 { 6.0 } else { -6.0 }, 0.0)).collect();
    let mut m = SocialForce::new(SfmParams::default());
    let run = simulate(&mut m, &mut agents, &goals, &no_groups(12), &walls, 20.0);
    assert!(run.max_speed_ratio <= 1.3 + 1e-12, "{}", run.max_speed_ratio);
    assert!(run.max_speed_ratio > 1.0, "the clamp was never needed: {}", run.max_speed_ratio);
}

/// Three walkers with different preferred speeds, side by side, walking 12 m.
fn trio(groups: &[Option<u32>]) -> Run {
    let mut agents = [agent(0.0, -0.8), agent(0.0, 0.0), agent(0.0, 0.8)];
    for (a, v) in agents.iter_mut().zip([0.8, 1.0, 1.2]) {
        a.v_pref = v;
    }
    let goals = [Vec2::new(12.0, -0.8), Vec2::new(12.0, 0.0), Vec2::new(12.0, 0.8)];
    let mut m = SocialForce::new(SfmParams::default());
    simulate(&mut m, &mut agents, &goals, groups, &ObstacleSet::default(), 12.0)
}

#[test]
fn a_group_stays_closer_together_than_strangers() {
    let strangers = trio(&[None, None, None]);
    let group = trio(&[Some(4), Some(4), Some(4)]);
    assert!(
        group.mean_pair_dist < 0.8 * strangers.mean_pair_dist,
        "group {} vs strangers {}",
        group.mean_pair_dist,
        strangers.mean_pair_dist
    );
    assert!(group.min_gap > 0.0, "group members overlap: {}", group.min_gap);
    // Lone members of distinct groups feel no group force at all.
    let singles = trio(&[Some(1), Some(2), None]);
    assert_eq!(singles.mean_pair_dist, strangers.mean_pair_dist);
    assert_eq!(singles.min_gap, strangers.min_gap);
}

#[test]
fn degenerate_inputs_neither_panic_nor_poison() {
    let block = Polygon::from_segment(Vec2::new(-1.0, 0.0), Vec2::new(1.0, 0.0), 1.0).unwrap();
    let obstacles = ObstacleSet::new(vec![block]);
    let mut m = SocialForce::new(SfmParams::default());
    // Coincident agents at rest, one exactly on the obstacle's boundary.
    let mut agents = [agent(2.0, 2.0), agent(2.0, 2.0), agent(1.0, 0.0), agent(0.0, 0.0)];
    for _ in 0..200 {
        m.step(&mut agents, &[Vec2::zeros(); 4], &[Some(1); 4], &[], &obstacles, DT);
    }
    for a in &agents {
        assert!(a.pos.x.is_finite() && a.pos.y.is_finite() && a.vel.norm() <= 1.3);
    }
    assert!((agents[0].pos - agents[1].pos).norm() > 0.5);
    // NaN and infinite inputs, mismatched slice lengths, odd parameters and time steps.
    let mut bad = agent(0.5, 0.5);
    bad.vel = Vec2::new(f64::NAN, 1.0);
    let mut lost = agent(f64::NAN, 0.0);
    lost.radius = f64::INFINITY;
    let mut far = agent(f64::INFINITY, 3.0);
    far.v_pref = f64::NAN;
    let mut agents = [bad, lost, far, agent(5.0, 5.0), agent(5.0, 5.0)];
    let weird = SfmParams { relaxation_time: 0.0, gamma: f64::NAN, obstacle_sigma: -1.0, ..SfmParams::default() };
    let mut m = SocialForce::new(weird);
    let others = [agent(5.0, 5.0), lost];
    for dt in [DT, 0.0, -1.0, f64::NAN, 1e-9, 10.0] {
        m.step(&mut agents, &[Vec2::new(f64::NAN, 0.0)], &[], &others, &obstacles, dt);
    }
    for a in [&agents[0], &agents[3], &agents[4]] {
        assert!(a.pos.x.is_finite() && a.pos.y.is_finite(), "{a:?}");
        assert!(a.vel.x.is_finite() && a.vel.y.is_finite(), "{a:?}");
    }
    let f = m.force(&lost, Vec2::new(f64::INFINITY, 0.0), &agents, &obstacles);
    assert!(f.x.is_finite() && f.y.is_finite());
    m.step(&mut [], &[], &[], &[], &obstacles, DT);
}
