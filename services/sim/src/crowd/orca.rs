//! ORCA, Optimal Reciprocal Collision Avoidance: the velocity-obstacle crowd model of RVO2
//! (J. van den Berg, S. J. Guy, M. Lin, D. Manocha, "Reciprocal n-body collision avoidance",
//! Robotics Research, Springer STAR 70, 2011), re-implemented here from the paper and the
//! algorithm of the RVO2 library (`Agent::computeNewVelocity`, `linearProgram1/2/3`).
//!
//! Every agent takes half the responsibility for avoiding each neighbour: each neighbour and
//! each nearby obstacle edge becomes a half-plane of permitted velocities, and the velocity
//! closest to the preferred one inside all half-planes and the max-speed disc is chosen by a
//! 2-D incremental linear program. When the half-planes leave nothing, a 3-D program finds the
//! velocity that violates the agent constraints least while keeping the obstacle ones hard.
//!
//! Differences from RVO2 that do not change its behaviour: neighbours are found by brute force
//! instead of kd-trees (we have at most a few hundred agents), so obstacle edges are never split
//! at kd-tree planes; computations are in `f64`; degenerate constraints (NaN, coincident agents
//! at rest) are dropped instead of poisoning the result.
//!
//! Default parameters are CrowdNav's ORCA policy (`neighbor_dist` 10 m, `max_neighbors` 10,
//! `time_horizon` 5 s, `time_horizon_obst` 5 s); CrowdNav builds its RVO2 simulator with a time
//! step of 0.25 s and agents of radius 0.3 m and preferred speed 1 m/s, which is what the tests
//! use. The crowd plans once per decision step, as RVO2's `doStep`, except where ORCA's
//! guarantee fails (see [`OrcaReplan`]). Others that are avoided but do not move here (the
//! robot) are still treated as RVO2 treats every neighbour, i.e. as if they took their half of
//! the avoidance.
//!
//! The linear programs are in `linear`, the neighbour search in `neighbours` and the obstacle
//! edges and their lines in `obstacles`; the agents' lines and the planning stay here.

mod linear;
mod neighbours;
mod obstacles;

use crate::crowd::Agent;
use crate::geometry::{cross, Vec2};
use crate::obstacles::ObstacleSet;
use linear::{lp2, lp3, push_line, Line};
use neighbours::KeptOrder;
use serde::{Deserialize, Serialize};

/// RVO2's tolerance for parallel lines and already-covered obstacle edges.
const EPS: f64 = 1e-5;

/// ORCA parameters (CrowdNav's values by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrcaParams {
    /// Only agents closer than this are considered (m).
    pub neighbor_dist: f64,
    /// At most this many nearest agents are considered.
    pub max_neighbors: usize,
    /// How far ahead collisions with other agents are avoided (s).
    pub time_horizon: f64,
    /// How far ahead collisions with obstacles are avoided (s).
    pub time_horizon_obst: f64,
    /// Added to every agent's radius when planning (m): CrowdNav builds its RVO2 agents with
    /// `radius + 0.01 + safety_space` (safety_space 0), which keeps dense crowds from touching.
    pub radius_margin: f64,
    /// How often the crowd replans within a decision step. Default `when_infeasible`.
    pub replan: OrcaReplan,
}

impl OrcaParams {
    /// Checks what a configuration file may set: finite values, `neighbor_dist` and
    /// `radius_margin` ≥ 0, both horizons > 0, `max_neighbors` ≤ 64 (the most the planner
    /// keeps). The message names the key.
    pub fn validate(&self) -> Result<(), String> {
        for (key, v, positive) in [
            ("neighbor_dist", self.neighbor_dist, false),
            ("time_horizon", self.time_horizon, true),
            ("time_horizon_obst", self.time_horizon_obst, true),
            ("radius_margin", self.radius_margin, false),
        ] {
            let ok = v.is_finite() && if positive { v > 0.0 } else { v >= 0.0 };
            if !ok {
                let bound = if positive { "> 0" } else { "≥ 0" };
                return Err(format!("`{key}` must be a finite number {bound}, got {v}"));
            }
        }
        if self.max_neighbors > MAX_NEIGHBORS {
            return Err(format!("`max_neighbors` must be at most {MAX_NEIGHBORS}, got {}", self.max_neighbors));
        }
        Ok(())
    }
}

/// The most neighbours the planner considers, whatever `max_neighbors` says.
pub const MAX_NEIGHBORS: usize = 64;

impl Default for OrcaParams {
    fn default() -> Self {
        Self {
            neighbor_dist: 10.0,
            max_neighbors: 10,
            time_horizon: 5.0,
            time_horizon_obst: 5.0,
            radius_margin: 0.01,
            replan: OrcaReplan::default(),
        }
    }
}

/// How often an ORCA crowd replans within one decision step Δt.
///
/// RVO2 and CrowdNav plan once per step: every agent holds its velocity for Δt, and when every
/// agent's half-planes admit a velocity, ORCA guarantees no two reciprocating agents collide for
/// `time_horizon` (5 s) ≥ Δt — so the step is collision-free, and replanning inside it adds
/// nothing the model promises. When some agent's 2-D program is infeasible (a dense crowd), its
/// 3-D fallback trades overlap for progress and the guarantee is void: in the circle crossing of
/// 20 a single 0.25 s plan lets discs sink up to 8–10 cm into each other, in RVO2's C++ exactly as
/// here (checked on the same starts, seeds 0–19), while replanning every 0.05 s keeps them apart.
/// (The guarantee covers agents that all run ORCA: a visible robot and standing pedestrians do
/// not take their half, here as in RVO2, whatever the replanning.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OrcaReplan {
    /// One plan for the whole step, exactly RVO2's `doStep` at Δt, unless some agent's program
    /// is infeasible at the start of the step: then the step is taken in sub-steps of at most
    /// [`MAX_SUBSTEP`](crate::crowd::MAX_SUBSTEP), replanning at each.
    #[default]
    WhenInfeasible,
    /// Always one plan per step (RVO2 / CrowdNav exactly; dense crowds overlap).
    EveryStep,
    /// A plan every sub-step of at most [`MAX_SUBSTEP`](crate::crowd::MAX_SUBSTEP), feasible or
    /// not (five per 0.25 s step).
    EverySubstep,
}

/// What one planning pass over the crowd found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlanInfo {
    /// Some agent's 2-D linear program was infeasible (its velocity came from the 3-D fallback).
    pub infeasible: bool,
    /// Some agent already overlapped a neighbour, so its plan depends on the step length (the
    /// overlap is resolved within one step); otherwise the plan is the same for any step.
    pub uses_dt: bool,
}

/// An obstacle vertex as RVO2 keeps it: the edge from it to `next` is one obstacle segment.
#[derive(Debug, Clone, Copy)]
struct Vertex {
    point: Vec2,
    /// Unit direction of the edge to `next`.
    unit_dir: Vec2,
    next: usize,
    prev: usize,
    convex: bool,
}

/// The vertices of one polygon with its bounding box, to skip far polygons wholesale.
#[derive(Debug, Clone, Copy)]
struct PolyRange {
    first: usize,
    end: usize,
    min: Vec2,
    max: Vec2,
}

/// ORCA with its obstacle data and scratch buffers.
#[derive(Debug, Clone)]
pub struct Orca {
    params: OrcaParams,
    vertices: Vec<Vertex>,
    polys: Vec<PolyRange>,
    // Scratch, cleared and reused so that planning allocates nothing once warm.
    lines: Vec<Line>,
    proj_lines: Vec<Line>,
    /// The other agents as [`neighbours::neighbour_key`]s, sorted: the neighbours are its head.
    cand: Vec<u128>,
    /// Per planned agent, its candidates' order by distance at its last plan.
    orders: Vec<KeptOrder>,
    /// The positions of the agents being planned among, `a` then `b` of [`Orca::plan_one`].
    positions: Vec<Vec2>,
    obst_nb: Vec<(f64, usize)>,
    new_vel: Vec<Vec2>,
    /// What the last [`Orca::plan`] found.
    info: PlanInfo,
}

/// Positive when `c` is left of the line through `a` and `b` (RVO2's `leftOf`).
#[inline]
fn left_of(a: Vec2, b: Vec2, c: Vec2) -> f64 {
    cross(a - c, b - a)
}

#[inline]
fn perp(v: Vec2) -> Vec2 {
    Vec2::new(-v.y, v.x)
}

/// Directions of the two tangents from the agent to a disc of radius `r` at `rel`
/// (`dist_sq` = |rel|², `leg` = √(dist_sq − r²)): (left, right).
#[inline]
fn legs(rel: Vec2, dist_sq: f64, r: f64) -> (Vec2, Vec2) {
    let leg = (dist_sq - r * r).max(0.0).sqrt();
    let left = Vec2::new(rel.x * leg - rel.y * r, rel.x * r + rel.y * leg) / dist_sq;
    let right = Vec2::new(rel.x * leg + rel.y * r, -rel.x * r + rel.y * leg) / dist_sq;
    (left, right)
}

impl Orca {
    /// ORCA among the polygons of `obstacles`, whose vertices become RVO2 obstacle vertices.
    pub fn new(params: OrcaParams, obstacles: &ObstacleSet) -> Self {
        let (vertices, polys) = obstacles::vertices(obstacles);
        let k = params.max_neighbors.min(MAX_NEIGHBORS);
        Self {
            params,
            vertices,
            polys,
            lines: Vec::with_capacity(k + 16),
            proj_lines: Vec::with_capacity(k + 16),
            cand: Vec::with_capacity(k),
            orders: Vec::new(),
            positions: Vec::new(),
            obst_nb: Vec::with_capacity(16),
            new_vel: Vec::new(),
            info: PlanInfo::default(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &OrcaParams {
        &self.params
    }

    /// Plans a new velocity for every agent with ORCA (reciprocal among `agents`; `others` are
    /// avoided like any RVO2 neighbour but are not moved) and moves each agent:
    /// `pos += new_vel * dt`, `vel = new_vel`. All velocities are planned from the state at the
    /// start of the step before any is applied, as RVO2's `doStep`. A missing preferred velocity
    /// counts as zero.
    pub fn step(&mut self, agents: &mut [Agent], preferred: &[Vec2], others: &[Agent], dt: f64) {
        self.plan(agents, preferred, others, dt);
        self.apply(agents, dt);
    }

    /// The planning half of [`Orca::step`]: a new velocity for every agent, kept until
    /// [`Orca::apply`].
    pub fn plan(&mut self, agents: &[Agent], preferred: &[Vec2], others: &[Agent], dt: f64) -> PlanInfo {
        let mut new_vel = std::mem::take(&mut self.new_vel);
        new_vel.clear();
        self.info = PlanInfo::default();
        self.orders.resize_with(agents.len(), KeptOrder::default);
        self.positions.clear();
        self.positions.extend(agents.iter().chain(others).map(|a| a.pos));
        for (i, me) in agents.iter().enumerate() {
            let pref = preferred.get(i).copied().unwrap_or_else(Vec2::zeros);
            new_vel.push(self.plan_one(me, pref, agents, Some(i), others, dt, Some(i)));
        }
        self.new_vel = new_vel;
        self.info
    }

    /// The moving half of [`Orca::step`]: the velocities of the last [`Orca::plan`] (of these
    /// agents), held for `dt`: `vel = new_vel`, `pos += new_vel * dt`.
    pub fn apply(&self, agents: &mut [Agent], dt: f64) {
        for (a, v) in agents.iter_mut().zip(&self.new_vel) {
            a.vel = *v;
            a.pos += *v * dt;
        }
    }

    /// The ORCA velocity of `me` among `neighbours` and the obstacles, with max speed
    /// `me.v_pref`. A neighbour that is `me` itself (the same reference or an equal value) is
    /// skipped, so `me` may be passed inside `neighbours`.
    pub fn velocity(&mut self, me: &Agent, preferred: Vec2, neighbours: &[Agent], dt: f64) -> Vec2 {
        let skip = neighbours.iter().position(|n| std::ptr::eq(n, me) || n == me);
        self.positions.clear();
        self.positions.extend(neighbours.iter().map(|a| a.pos));
        self.plan_one(me, preferred, neighbours, skip, &[], dt, None)
    }

    /// RVO2's `computeNeighbors` + `computeNewVelocity` for one agent. Neighbours are `a` then
    /// `b`, with `a[skip]` left out, and `self.positions` holds their positions; `slot` is where
    /// the agent keeps its neighbour order between plans (with `skip` the same).
    #[allow(
        clippy::too_many_arguments,
        reason = "the crowd comes as two slices around the planning agent, so that no step copies it"
    )]
    fn plan_one(
        &mut self,
        me: &Agent,
        preferred: Vec2,
        a: &[Agent],
        skip: Option<usize>,
        b: &[Agent],
        dt: f64,
        slot: Option<usize>,
    ) -> Vec2 {
        let max_speed = if me.v_pref.is_finite() && me.v_pref > 0.0 { me.v_pref } else { 0.0 };
        if max_speed == 0.0 {
            return Vec2::zeros();
        }
        let preferred = if preferred.x.is_finite() && preferred.y.is_finite() { preferred } else { Vec2::zeros() };
        let pos = me.pos;
        let vel = me.vel;
        let p = self.params;
        let margin = if p.radius_margin.is_finite() { p.radius_margin.max(0.0) } else { 0.0 };
        let radius = me.radius + margin;

        // Obstacle edges in range whose outer side faces the agent, nearest first.
        self.obstacle_neighbours(pos, p.time_horizon_obst * max_speed + radius);

        let neighbours = self.nearest(pos, skip, slot);

        self.lines.clear();
        self.obstacle_lines(pos, vel, radius);
        let num_obst_lines = self.lines.len();

        let inv_th = 1.0 / p.time_horizon;
        let inv_dt = 1.0 / dt;
        for &key in &self.cand[..neighbours] {
            let j = key as u32 as usize;
            let other = if j < a.len() { &a[j] } else { &b[j - a.len()] };
            let rel_pos = other.pos - pos;
            let rel_vel = vel - other.vel;
            let dist_sq = rel_pos.norm_squared();
            let comb_r = radius + other.radius + margin;
            let comb_r_sq = comb_r * comb_r;
            let (dir, u);
            if dist_sq > comb_r_sq {
                // Not colliding: the velocity obstacle is a cone truncated by a disc at τ.
                let w = rel_vel - rel_pos * inv_th;
                let w_len_sq = w.norm_squared();
                let dot1 = w.dot(&rel_pos);
                if dot1 < 0.0 && dot1 * dot1 > comb_r_sq * w_len_sq {
                    // Nearest boundary point is on the cut-off disc.
                    let w_len = w_len_sq.sqrt();
                    let unit_w = w / w_len;
                    dir = Vec2::new(unit_w.y, -unit_w.x);
                    u = unit_w * (comb_r * inv_th - w_len);
                } else {
                    // Nearest boundary point is on a leg; the sign picks which.
                    let (left, right) = legs(rel_pos, dist_sq, comb_r);
                    dir = if cross(rel_pos, w) > 0.0 { left } else { -right };
                    u = dir * rel_vel.dot(&dir) - rel_vel;
                }
            } else {
                // Already overlapping: resolve it within one time step.
                self.info.uses_dt = true;
                let w = rel_vel - rel_pos * inv_dt;
                let w_len = w.norm();
                let unit_w = w / w_len;
                dir = Vec2::new(unit_w.y, -unit_w.x);
                u = unit_w * (comb_r * inv_dt - w_len);
            }
            push_line(&mut self.lines, Line { point: vel + u * 0.5, dir });
        }

        let mut result = Vec2::zeros();
        let fail = lp2(&self.lines, max_speed, preferred, false, &mut result);
        if fail < self.lines.len() {
            self.info.infeasible = true;
            lp3(&self.lines, num_obst_lines, fail, max_speed, &mut result, &mut self.proj_lines);
        }
        if !(result.x.is_finite() && result.y.is_finite()) {
            // Standing still is the one velocity that cannot cause a collision of our making.
            return Vec2::zeros();
        }
        // The programs stay inside the disc up to rounding; make the speed limit exact.
        let speed_sq = result.norm_squared();
        if speed_sq > max_speed * max_speed {
            result *= max_speed / speed_sq.sqrt();
        }
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crowd::fixtures::{agent, chevron};
    use crate::obstacles::Polygon;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const DT: f64 = 0.25;
    const R: f64 = 0.3;

    /// CrowdNav's ORCA preferred velocity (full speed toward the goal, slower within 1 m), with
    /// the tiny random perturbation RVO2's examples add, because ORCA deadlocks in perfectly
    /// symmetric configurations.
    fn pref_to(a: &Agent, goal: Vec2, rng: &mut ChaCha8Rng) -> Vec2 {
        let d = goal - a.pos;
        let v = if d.norm() > 1.0 { d.normalize() * a.v_pref } else { d };
        let angle = rng.random_range(0.0..std::f64::consts::TAU);
        v + Vec2::new(angle.cos(), angle.sin()) * rng.random_range(0.0..1e-4)
    }

    fn min_gap(agents: &[Agent]) -> f64 {
        let mut gap = f64::INFINITY;
        for i in 0..agents.len() {
            for j in i + 1..agents.len() {
                let d = (agents[i].pos - agents[j].pos).norm() - agents[i].radius - agents[j].radius;
                gap = gap.min(d);
            }
        }
        gap
    }

    #[test]
    fn head_on_pair_swaps_without_overlap() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut orca = Orca::new(OrcaParams::default(), &ObstacleSet::default());
        let goals = [Vec2::new(4.0, 0.0), Vec2::new(-4.0, 0.0)];
        let mut agents = vec![agent(-4.0, 0.0), agent(4.0, 0.0)];
        let mut pref = vec![Vec2::zeros(); 2];
        for _ in 0..200 {
            for i in 0..2 {
                pref[i] = pref_to(&agents[i], goals[i], &mut rng);
            }
            orca.step(&mut agents, &pref, &[], DT);
            assert!(min_gap(&agents) >= -1e-6, "overlap: {agents:?}");
        }
        for i in 0..2 {
            assert!((agents[i].pos - goals[i]).norm() < 0.05, "agent {i} at {:?}", agents[i].pos);
        }
    }

    /// Agents on a circle of radius `r` walking to the antipodes of their starts, each start
    /// jittered by up to ±0.5 m as CrowdNav's circle crossing does (a perfectly symmetric circle
    /// jams in a ring of touching discs, in RVO2 as here). Returns (steps until all are within
    /// 5 cm of their goals or `None`, smallest gap between two discs over the run).
    fn circle_crossing(n: usize, r: f64, seed: u64) -> (Option<usize>, f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut orca = Orca::new(OrcaParams::default(), &ObstacleSet::default());
        let mut agents = Vec::new();
        let mut goals = Vec::new();
        for k in 0..n {
            let th = k as f64 * std::f64::consts::TAU / n as f64;
            let noise = Vec2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
            let p = Vec2::new(th.cos(), th.sin()) * r + noise;
            agents.push(agent(p.x, p.y));
            goals.push(-p);
        }
        let mut pref = vec![Vec2::zeros(); n];
        let mut gap = min_gap(&agents);
        for step in 1..=400 {
            for i in 0..n {
                pref[i] = pref_to(&agents[i], goals[i], &mut rng);
            }
            orca.step(&mut agents, &pref, &[], DT);
            gap = gap.min(min_gap(&agents));
            if agents.iter().zip(&goals).all(|(a, g)| (a.pos - g).norm() < 0.05) {
                return (Some(step), gap);
            }
        }
        (None, gap)
    }

    #[test]
    fn crowdnav_circle_of_six_crosses_without_overlap() {
        // CrowdNav's circle crossing: 5 humans and the robot on a circle of radius 4.
        for seed in 0..10 {
            let (arrived, gap) = circle_crossing(6, 4.0, seed);
            assert!(arrived.is_some(), "seed {seed}: not all arrived");
            assert!(gap >= -1e-6, "seed {seed}: overlap {gap}");
        }
    }

    #[test]
    fn circle_of_twenty_all_arrive_and_barely_overlap() {
        // Twenty discs of 0.3 m meeting in the middle leave ORCA's 2-D programs infeasible, and
        // its 3-D fallback then trades some overlap for progress: RVO2 itself overlaps here by
        // the same amounts (checked against its C++ to float precision). So this checks they
        // all arrive and the discs never sink far into each other.
        let (arrived, gap) = circle_crossing(20, 5.0, 1);
        assert!(arrived.is_some_and(|s| s < 150), "not all arrived: {arrived:?}");
        assert!(gap > -0.2, "overlap {gap}");
    }

    /// A wall 0.2 m thick along y = 2 from x = -3 to `x_end`; its lower face is at y = 1.9.
    fn wall_to(x_end: f64) -> ObstacleSet {
        let w = Polygon::from_segment(Vec2::new(-3.0, 2.0), Vec2::new(x_end, 2.0), 0.2).unwrap();
        ObstacleSet::new(vec![w])
    }

    fn wall() -> ObstacleSet {
        wall_to(3.0)
    }

    #[test]
    fn agent_stops_at_a_wall_without_entering_it() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let obstacles = wall();
        let mut orca = Orca::new(OrcaParams::default(), &obstacles);
        let mut agents = vec![agent(0.0, 0.0)];
        let goal = Vec2::new(0.0, 5.0);
        for _ in 0..80 {
            let pref = [pref_to(&agents[0], goal, &mut rng)];
            let p0 = agents[0].pos;
            orca.step(&mut agents, &pref, &[], DT);
            assert!(!obstacles.swept_disc_hits(p0, agents[0].pos, R - 1e-6), "{:?}", agents[0]);
        }
        // It came up to the wall (its face is at y = 1.9) and stopped there.
        let a = agents[0];
        assert!(a.pos.y > 1.9 - R - 0.1 && a.pos.y <= 1.9 - R + 1e-6, "{a:?}");
        assert!(a.vel.norm() < 0.05, "{a:?}");
    }

    #[test]
    fn agent_slides_along_a_wall_it_walks_into() {
        let obstacles = wall_to(20.0);
        let mut orca = Orca::new(OrcaParams::default(), &obstacles);
        let mut agents = vec![agent(-2.0, 0.5)];
        let dir = Vec2::new(0.6, 0.8);
        for _ in 0..40 {
            let p0 = agents[0].pos;
            orca.step(&mut agents, &[dir], &[], DT);
            assert!(!obstacles.swept_disc_hits(p0, agents[0].pos, R - 1e-6), "{:?}", agents[0]);
        }
        let a = agents[0];
        // Still below the wall, having moved along it.
        assert!(a.pos.y < 1.9 - R + 1e-6, "{a:?}");
        assert!(a.pos.x > -0.5, "{a:?}");
    }

    #[test]
    fn preferred_velocity_is_kept_when_nobody_is_near() {
        let mut orca = Orca::new(OrcaParams::default(), &wall());
        let me = Agent { pos: Vec2::new(0.0, -20.0), vel: Vec2::new(0.3, 0.1), ..agent(0.0, 0.0) };
        let far = [agent(30.0, -20.0), agent(0.0, -40.0)];
        let pref = Vec2::new(0.6, -0.7);
        assert_eq!(orca.velocity(&me, pref, &far, DT), pref);
        assert_eq!(orca.velocity(&me, pref, &[], DT), pref);
        // `me` among the neighbours is not its own obstacle.
        assert_eq!(orca.velocity(&me, pref, &[me], DT), pref);
        // A too fast preference is clamped to the max speed, keeping its direction.
        let v = orca.velocity(&me, Vec2::new(3.0, 4.0), &far, DT);
        assert!((v - Vec2::new(0.6, 0.8)).norm() < 1e-12);
    }

    #[test]
    fn speed_never_exceeds_v_pref() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let obstacles = ObstacleSet::new(vec![
            Polygon::from_segment(Vec2::new(-4.0, 1.0), Vec2::new(4.0, 1.5), 0.2).unwrap(),
            chevron(),
        ]);
        let mut orca = Orca::new(OrcaParams::default(), &obstacles);
        for _ in 0..300 {
            let n = rng.random_range(1..15);
            let mut agents: Vec<Agent> = (0..n)
                .map(|_| Agent {
                    pos: Vec2::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)),
                    vel: Vec2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)),
                    radius: rng.random_range(0.1..0.5),
                    v_pref: rng.random_range(0.2..2.0),
                })
                .collect();
            let pref: Vec<Vec2> =
                (0..n).map(|_| Vec2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0))).collect();
            let robot = [agent(rng.random_range(-5.0..5.0), 0.0)];
            let before = agents.clone();
            orca.step(&mut agents, &pref, &robot, DT);
            for (a, b) in agents.iter().zip(&before) {
                assert!(a.vel.x.is_finite() && a.vel.y.is_finite());
                assert!(a.vel.norm() <= b.v_pref * (1.0 + 1e-12), "{a:?}");
            }
            let v = orca.velocity(&robot[0], pref[0], &before, DT);
            assert!(v.norm() <= robot[0].v_pref * (1.0 + 1e-12));
        }
    }

    #[test]
    fn degenerate_input_does_not_panic() {
        let mut orca = Orca::new(OrcaParams::default(), &wall());
        let nan = Vec2::new(f64::NAN, 0.0);
        // Coincident and at rest; nowhere; no speed; infinitely large; inside the wall.
        let mut agents = vec![
            agent(0.0, 0.0),
            agent(0.0, 0.0),
            Agent { pos: nan, ..agent(0.0, 0.0) },
            Agent { v_pref: f64::NAN, ..agent(1.0, 0.0) },
            Agent { radius: f64::INFINITY, ..agent(2.0, 0.0) },
            Agent { pos: Vec2::new(0.0, 2.0), ..agent(0.0, 0.0) },
        ];
        let pref = [Vec2::new(1.0, 0.0), nan, Vec2::zeros()];
        for dt in [DT, 0.0, -1.0, f64::NAN] {
            let mut a = agents.clone();
            orca.step(&mut a, &pref, &agents, dt);
            assert!(a[0].vel.x.is_finite() && a[0].vel.y.is_finite());
            assert!(a[0].vel.norm() <= 1.0);
        }
        orca.step(&mut agents, &[], &[], DT);
        let zero = OrcaParams { max_neighbors: 0, time_horizon: 0.0, time_horizon_obst: 0.0, ..Default::default() };
        let mut orca = Orca::new(zero, &wall());
        let v = orca.velocity(&agent(0.0, 1.5), Vec2::new(0.0, 1.0), &agents, DT);
        assert!(v.norm() <= 1.0 + 1e-12);
    }
}
