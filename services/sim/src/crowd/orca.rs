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

use crate::crowd::Agent;
use crate::geometry::{cross, Vec2};
use crate::obstacles::ObstacleSet;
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

/// A directed line; the permitted half-plane is on its left.
#[derive(Debug, Clone, Copy)]
struct Line {
    point: Vec2,
    dir: Vec2,
}

/// An agent's candidate neighbours (indices `0..total` but `skip`) in their order by distance
/// at its last plan.
#[derive(Debug, Clone, Default)]
struct KeptOrder {
    total: usize,
    skip: Option<usize>,
    order: Vec<u32>,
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
    /// The other agents as [`neighbour_key`]s, sorted: the neighbours are its head.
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
fn dist_sq_point_segment(a: Vec2, b: Vec2, c: Vec2) -> f64 {
    let ab = b - a;
    let r = (c - a).dot(&ab) / ab.norm_squared();
    if r < 0.0 {
        (c - a).norm_squared()
    } else if r > 1.0 {
        (c - b).norm_squared()
    } else {
        (c - (a + ab * r)).norm_squared()
    }
}

#[inline]
fn perp(v: Vec2) -> Vec2 {
    Vec2::new(-v.y, v.x)
}

/// Keeps only finite constraints: a NaN line would silently corrupt every later comparison.
#[inline]
fn push_line(lines: &mut Vec<Line>, line: Line) {
    if line.point.iter().all(|x| x.is_finite()) && line.dir.iter().all(|x| x.is_finite()) {
        lines.push(line);
    }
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
        let mut vertices: Vec<Vertex> = Vec::new();
        let mut polys = Vec::new();
        let mut pts: Vec<Vec2> = Vec::new();
        for poly in obstacles.polygons() {
            // Repeated vertices would make zero-length edges with no direction.
            pts.clear();
            for &p in poly.points() {
                if !(p.x.is_finite() && p.y.is_finite()) {
                    continue;
                }
                if pts.last().is_some_and(|q| (p - q).norm_squared() <= 1e-20) {
                    continue;
                }
                pts.push(p);
            }
            while pts.len() >= 2 && (pts[0] - pts[pts.len() - 1]).norm_squared() <= 1e-20 {
                pts.pop();
            }
            let n = pts.len();
            if n < 2 {
                continue;
            }
            let first = vertices.len();
            let (mut min, mut max) = (pts[0], pts[0]);
            for i in 0..n {
                let (prev, next) = ((i + n - 1) % n, (i + 1) % n);
                min = min.inf(&pts[i]);
                max = max.sup(&pts[i]);
                vertices.push(Vertex {
                    point: pts[i],
                    unit_dir: (pts[next] - pts[i]).normalize(),
                    next: first + next,
                    prev: first + prev,
                    // Polygons are counter-clockwise, so a convex vertex turns left.
                    convex: n == 2 || left_of(pts[prev], pts[i], pts[next]) >= 0.0,
                });
            }
            polys.push(PolyRange { first, end: first + n, min, max });
        }
        let k = params.max_neighbors.min(64);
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
    #[allow(clippy::too_many_arguments)]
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
        self.obst_nb.clear();
        let range = p.time_horizon_obst * max_speed + radius;
        let range_sq = range * range;
        for poly in &self.polys {
            let dx = (poly.min.x - pos.x).max(0.0).max(pos.x - poly.max.x);
            let dy = (poly.min.y - pos.y).max(0.0).max(pos.y - poly.max.y);
            if dx * dx + dy * dy >= range_sq {
                continue;
            }
            for (k, v1) in self.vertices[poly.first..poly.end].iter().enumerate() {
                let v2 = &self.vertices[v1.next];
                if left_of(v1.point, v2.point, pos) >= 0.0 {
                    continue;
                }
                let d = dist_sq_point_segment(v1.point, v2.point, pos);
                if d < range_sq {
                    insert_sorted(&mut self.obst_nb, (d, poly.first + k), usize::MAX);
                }
            }
        }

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

    /// RVO2's `computeNeighbors` among `self.positions` (with index `skip` left out): the
    /// `max_neighbors` nearest within `neighbor_dist` of `pos`, nearest first and ties in index
    /// order, put at the head of `self.cand`; returns how many. That is the list RVO2's insertion
    /// builds (once full, only a strictly nearer agent enters), i.e. the head of the stable sort
    /// by distance. Distances change little from one plan to the next, so the candidates are
    /// sorted starting from the agent's order of its last plan (kept in `slot`): an insertion
    /// sort of a nearly sorted list makes about one comparison per candidate, where inserting
    /// them in index order shifts half the list for most (BENCHMARKS.md). The order only makes
    /// the sort faster; the result is the same without it.
    fn nearest(&mut self, pos: Vec2, skip: Option<usize>, slot: Option<usize>) -> usize {
        let total = self.positions.len();
        let kept = slot.and_then(|k| self.orders.get_mut(k)).map(std::mem::take).unwrap_or_default();
        let mut order = kept.order;
        // Every candidate index but `skip`, in the last plan's order if it had the same ones.
        if (kept.total, kept.skip) != (total, skip) {
            order.clear();
            order.extend((0..total).filter(|&j| skip != Some(j)).map(|j| j as u32));
        }
        let cand = &mut self.cand;
        cand.clear();
        cand.extend(order.iter().map(|&j| neighbour_key((self.positions[j as usize] - pos).norm_squared(), j)));
        insertion_sort(cand);
        order.clear();
        order.extend(cand.iter().map(|&key| key as u32));
        if let Some(kept) = slot.and_then(|k| self.orders.get_mut(k)) {
            *kept = KeptOrder { total, skip, order };
        }
        let range_sq = self.params.neighbor_dist * self.params.neighbor_dist;
        // `<` is also false for NaN.
        cand.iter().take(self.params.max_neighbors).take_while(|&&key| key_distance_sq(key) < range_sq).count()
    }

    /// RVO2's obstacle ORCA lines for the obstacle neighbours in `self.obst_nb`.
    fn obstacle_lines(&mut self, pos: Vec2, vel: Vec2, radius: f64) {
        let inv_th = 1.0 / self.params.time_horizon_obst;
        let radius_sq = radius * radius;
        let verts = &self.vertices;
        let lines = &mut self.lines;
        'edges: for &(_, i1) in &self.obst_nb {
            let mut j1 = i1;
            let mut j2 = verts[i1].next;
            let (o1, o2) = (&verts[j1], &verts[j2]);
            let rel1 = o1.point - pos;
            let rel2 = o2.point - pos;

            // An edge whose velocity obstacle lies behind lines already built adds nothing.
            for l in lines.iter() {
                if cross(rel1 * inv_th - l.point, l.dir) - inv_th * radius >= -EPS
                    && cross(rel2 * inv_th - l.point, l.dir) - inv_th * radius >= -EPS
                {
                    continue 'edges;
                }
            }

            let dist_sq1 = rel1.norm_squared();
            let dist_sq2 = rel2.norm_squared();
            let edge = o2.point - o1.point;
            let s = (-rel1).dot(&edge) / edge.norm_squared();
            let dist_sq_line = (-rel1 - edge * s).norm_squared();
            let zero = Vec2::zeros();

            if s < 0.0 && dist_sq1 <= radius_sq {
                // Touching the left vertex; a non-convex one is covered by its edges.
                if o1.convex {
                    push_line(lines, Line { point: zero, dir: perp(rel1).normalize() });
                }
                continue;
            } else if s > 1.0 && dist_sq2 <= radius_sq {
                // Touching the right vertex; the next edge handles it unless it faces us.
                if o2.convex && cross(rel2, o2.unit_dir) >= 0.0 {
                    push_line(lines, Line { point: zero, dir: perp(rel2).normalize() });
                }
                continue;
            } else if (0.0..1.0).contains(&s) && dist_sq_line <= radius_sq {
                // Touching the edge itself.
                push_line(lines, Line { point: zero, dir: -o1.unit_dir });
                continue;
            }

            // Not touching: the velocity obstacle is bounded by two legs and a cut-off. Seen
            // obliquely, both legs come from one vertex.
            let (mut left_leg, mut right_leg);
            if s < 0.0 && dist_sq_line <= radius_sq {
                if !o1.convex {
                    continue;
                }
                j2 = j1;
                (left_leg, right_leg) = legs(rel1, dist_sq1, radius);
            } else if s > 1.0 && dist_sq_line <= radius_sq {
                if !o2.convex {
                    continue;
                }
                j1 = j2;
                (left_leg, right_leg) = legs(rel2, dist_sq2, radius);
            } else {
                // At a non-convex vertex the leg continues the neighbouring edge's cut-off.
                left_leg = if o1.convex { legs(rel1, dist_sq1, radius).0 } else { -o1.unit_dir };
                right_leg = if o2.convex { legs(rel2, dist_sq2, radius).1 } else { o1.unit_dir };
            }
            let same = j1 == j2;
            let (o1, o2) = (&verts[j1], &verts[j2]);

            // A leg that would point into the neighbouring edge is replaced by that edge; if the
            // velocity projects onto such a "foreign" leg, the neighbour edge's lines suffice.
            let left_neighbour = &verts[o1.prev];
            let mut left_foreign = false;
            let mut right_foreign = false;
            if o1.convex && cross(left_leg, -left_neighbour.unit_dir) >= 0.0 {
                left_leg = -left_neighbour.unit_dir;
                left_foreign = true;
            }
            if o2.convex && cross(right_leg, o2.unit_dir) <= 0.0 {
                right_leg = o2.unit_dir;
                right_foreign = true;
            }

            let left_cut = (o1.point - pos) * inv_th;
            let right_cut = (o2.point - pos) * inv_th;
            let cut_vec = right_cut - left_cut;
            let t = if same { 0.5 } else { (vel - left_cut).dot(&cut_vec) / cut_vec.norm_squared() };
            let t_left = (vel - left_cut).dot(&left_leg);
            let t_right = (vel - right_cut).dot(&right_leg);
            let r_th = radius * inv_th;

            if (t < 0.0 && t_left < 0.0) || (same && t_left < 0.0 && t_right < 0.0) {
                // Nearest boundary point is on the left cut-off disc.
                let unit_w = (vel - left_cut).normalize();
                let dir = Vec2::new(unit_w.y, -unit_w.x);
                push_line(lines, Line { point: left_cut + unit_w * r_th, dir });
                continue;
            } else if t > 1.0 && t_right < 0.0 {
                let unit_w = (vel - right_cut).normalize();
                let dir = Vec2::new(unit_w.y, -unit_w.x);
                push_line(lines, Line { point: right_cut + unit_w * r_th, dir });
                continue;
            }

            // Otherwise the nearest of the cut-off segment and the two legs.
            let inf = f64::INFINITY;
            let d_cut =
                if same || !(0.0..=1.0).contains(&t) { inf } else { (vel - (left_cut + cut_vec * t)).norm_squared() };
            let d_left = if t_left < 0.0 { inf } else { (vel - (left_cut + left_leg * t_left)).norm_squared() };
            let d_right = if t_right < 0.0 { inf } else { (vel - (right_cut + right_leg * t_right)).norm_squared() };

            if d_cut <= d_left && d_cut <= d_right {
                let dir = -o1.unit_dir;
                push_line(lines, Line { point: left_cut + perp(dir) * r_th, dir });
            } else if d_left <= d_right {
                if !left_foreign {
                    let dir = left_leg;
                    push_line(lines, Line { point: left_cut + perp(dir) * r_th, dir });
                }
            } else if !right_foreign {
                let dir = -right_leg;
                push_line(lines, Line { point: right_cut + perp(dir) * r_th, dir });
            }
        }
    }
}

/// A candidate neighbour `j` at squared distance `d` as one integer that orders by distance, then
/// index. A distance is a number ≥ 0 or NaN: the bits of the numbers order as their values, and
/// NaN bits sort after them all.
#[inline]
fn neighbour_key(d: f64, j: u32) -> u128 {
    (u128::from(d.to_bits()) << 32) | u128::from(j)
}

/// The squared distance in a [`neighbour_key`].
#[inline]
fn key_distance_sq(key: u128) -> f64 {
    f64::from_bits((key >> 32) as u64)
}

/// Sorts ascending; cheapest when `v` is nearly sorted already.
fn insertion_sort<T: Ord + Copy>(v: &mut [T]) {
    for k in 1..v.len() {
        let x = v[k];
        let mut m = k;
        while m > 0 && x < v[m - 1] {
            v[m] = v[m - 1];
            m -= 1;
        }
        v[m] = x;
    }
}

/// Inserts `item` into `list`, kept sorted by distance and at most `cap` long (RVO2's insertion
/// sort: into a full list, an item nearer than the last one pushes the last one out).
#[inline]
fn insert_sorted(list: &mut Vec<(f64, usize)>, item: (f64, usize), cap: usize) {
    if list.len() < cap {
        list.push(item);
    } else if list.last().is_none_or(|last| item.0 >= last.0) {
        return;
    }
    let mut i = list.len() - 1;
    while i != 0 && item.0 < list[i - 1].0 {
        list[i] = list[i - 1];
        i -= 1;
    }
    list[i] = item;
}

/// Optimises along line `line_no` subject to lines `0..line_no` and the disc of `radius`
/// (RVO2's `linearProgram1`). False when the line has no feasible point.
fn lp1(lines: &[Line], line_no: usize, radius: f64, opt: Vec2, dir_opt: bool, result: &mut Vec2) -> bool {
    let l = lines[line_no];
    let dot = l.point.dot(&l.dir);
    let disc = dot * dot + radius * radius - l.point.norm_squared();
    if disc.is_nan() || disc < 0.0 {
        // The max-speed disc lies entirely outside this half-plane.
        return false;
    }
    let sqrt_disc = disc.sqrt();
    let mut t_left = -dot - sqrt_disc;
    let mut t_right = -dot + sqrt_disc;
    for li in &lines[..line_no] {
        let denom = cross(l.dir, li.dir);
        let numer = cross(li.dir, l.point - li.point);
        if denom.abs() <= EPS {
            // Parallel: either line i excludes all of this line or none of it.
            if numer < 0.0 {
                return false;
            }
            continue;
        }
        let t = numer / denom;
        if denom >= 0.0 {
            t_right = t_right.min(t);
        } else {
            t_left = t_left.max(t);
        }
        if t_left > t_right {
            return false;
        }
    }
    let t = if dir_opt {
        if opt.dot(&l.dir) > 0.0 {
            t_right
        } else {
            t_left
        }
    } else {
        l.dir.dot(&(opt - l.point)).clamp(t_left, t_right)
    };
    *result = l.point + l.dir * t;
    true
}

/// The point of the disc of `radius` inside all half-planes nearest `opt` (or, with `dir_opt`,
/// furthest in the unit direction `opt`), by incremental 2-D linear programming (RVO2's
/// `linearProgram2`). Returns the index of the first line it could not satisfy, or
/// `lines.len()` on success; `result` then holds the best point before that line.
fn lp2(lines: &[Line], radius: f64, opt: Vec2, dir_opt: bool, result: &mut Vec2) -> usize {
    *result = if dir_opt {
        opt * radius
    } else if opt.norm_squared() > radius * radius {
        opt.normalize() * radius
    } else {
        opt
    };
    for (i, l) in lines.iter().enumerate() {
        if cross(l.dir, l.point - *result) > 0.0 {
            let before = *result;
            if !lp1(lines, i, radius, opt, dir_opt, result) {
                *result = before;
                return i;
            }
        }
    }
    lines.len()
}

/// When the half-planes leave no feasible velocity: the velocity minimising the largest
/// violation of the agent lines from `begin` on, obstacle lines (`..num_obst`) kept hard
/// (RVO2's `linearProgram3`, a 3-D program solved as 2-D ones on projected lines).
fn lp3(lines: &[Line], num_obst: usize, begin: usize, radius: f64, result: &mut Vec2, proj: &mut Vec<Line>) {
    let mut distance = 0.0;
    for i in begin..lines.len() {
        let li = lines[i];
        if cross(li.dir, li.point - *result) > distance {
            proj.clear();
            proj.extend_from_slice(&lines[..num_obst]);
            for lj in &lines[num_obst..i] {
                let det = cross(li.dir, lj.dir);
                let point = if det.abs() <= EPS {
                    if li.dir.dot(&lj.dir) > 0.0 {
                        // Same direction: line j is never the binding one here.
                        continue;
                    }
                    (li.point + lj.point) * 0.5
                } else {
                    li.point + li.dir * (cross(lj.dir, li.point - lj.point) / det)
                };
                push_line(proj, Line { point, dir: (lj.dir - li.dir).normalize() });
            }
            let before = *result;
            if lp2(proj, radius, perp(li.dir), true, result) < proj.len() {
                // The current result is feasible by construction, so a failure here is
                // rounding: keep what we had.
                *result = before;
            }
            distance = cross(li.dir, li.point - *result);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacles::Polygon;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const DT: f64 = 0.25;
    const R: f64 = 0.3;

    fn agent(x: f64, y: f64) -> Agent {
        Agent { pos: Vec2::new(x, y), vel: Vec2::zeros(), radius: R, v_pref: 1.0 }
    }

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

    /// RVO2's `insertAgentNeighbor`, candidates in index order: the list `nearest` must build.
    fn rvo2_neighbours(positions: &[Vec2], pos: Vec2, skip: Option<usize>, p: &OrcaParams) -> Vec<usize> {
        let mut list: Vec<(f64, usize)> = Vec::new();
        let mut range_sq = p.neighbor_dist * p.neighbor_dist;
        for (j, q) in positions.iter().enumerate() {
            let d = (q - pos).norm_squared();
            let nearer = d < range_sq;
            if Some(j) == skip || p.max_neighbors == 0 || !nearer {
                continue;
            }
            if list.len() < p.max_neighbors {
                list.push((d, j));
            }
            let mut i = list.len() - 1;
            while i != 0 && d < list[i - 1].0 {
                list[i] = list[i - 1];
                i -= 1;
            }
            list[i] = (d, j);
            if list.len() == p.max_neighbors {
                range_sq = list[list.len() - 1].0;
            }
        }
        list.into_iter().map(|(_, j)| j).collect()
    }

    #[test]
    fn nearest_neighbours_are_rvo2s_whatever_order_is_kept() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for case in 0..400 {
            let params = OrcaParams {
                max_neighbors: rng.random_range(0..12),
                neighbor_dist: [10.0, 2.0, 0.5][case % 3],
                ..OrcaParams::default()
            };
            let mut orca = Orca::new(params, &ObstacleSet::default());
            orca.orders.resize_with(3, KeptOrder::default);
            let n = rng.random_range(1..30);
            // Coarse positions make ties in distance; a NaN is never a neighbour.
            let mut positions: Vec<Vec2> = (0..n)
                .map(|_| Vec2::new(rng.random_range(-6..6) as f64 * 0.5, rng.random_range(-6..6) as f64 * 0.5))
                .collect();
            if case % 7 == 0 {
                positions[n / 2].x = f64::NAN;
            }
            // Several plans of one agent, everybody moving between them: its kept order is
            // stale (or, from another agent's slot, of other candidates).
            let me = rng.random_range(0..n);
            for _ in 0..4 {
                for q in positions.iter_mut() {
                    // On the grid, so ties in distance stay.
                    *q += Vec2::new(rng.random_range(-1..=1) as f64 * 0.5, rng.random_range(-1..=1) as f64 * 0.5);
                }
                let pos = positions[me];
                orca.positions.clone_from(&positions);
                let count = orca.nearest(pos, Some(me), Some(me % 3));
                let got: Vec<usize> = orca.cand[..count].iter().map(|&k| k as u32 as usize).collect();
                assert_eq!(got, rvo2_neighbours(&positions, pos, Some(me), &params), "case {case}");
            }
        }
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
            Polygon::new(vec![
                // A chevron: its vertex at (0, -2.2) is not convex.
                Vec2::new(-1.0, -3.0),
                Vec2::new(1.0, -3.0),
                Vec2::new(1.0, -1.5),
                Vec2::new(0.0, -2.2),
                Vec2::new(-1.0, -1.5),
            ])
            .unwrap(),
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
