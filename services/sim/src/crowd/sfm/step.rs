//! The social force's stepper: one semi-implicit Euler sub-step of the whole crowd through the
//! lane kernels, and (for the tests) the scalar reference it must reproduce bit for bit. Apart
//! from the force terms so that the reference definitions of the forces read on their own.

use super::{finite_or_zero, lanes, nonneg, radius, SocialForce};
use crate::crowd::Agent;
use crate::geometry::Vec2;
use crate::obstacles::ObstacleSet;

/// Whether a sub-step of `dt` moves anything; one test for the fast path and its reference, so
/// they cannot disagree on which steps they skip.
#[inline]
fn moves(dt: f64) -> bool {
    dt.is_finite() && dt > 0.0
}

/// The inputs of [`SocialForce::step`] besides the agents and `dt`, bundled so that the scalar
/// reference takes exactly what `step` takes without restating its signature.
#[cfg(test)]
pub(super) struct Surroundings<'a> {
    pub(super) preferred: &'a [Vec2],
    pub(super) groups: &'a [Option<u32>],
    pub(super) others: &'a [Agent],
    pub(super) obstacles: &'a ObstacleSet,
}

impl SocialForce {
    /// Advances `agents` by one sub-step `dt` (semi-implicit Euler: v += F dt, clamp |v| to
    /// max_speed_factor * v_pref, p += v dt).
    /// preferred[i]: agent i's desired velocity (desired direction * desired speed; zero = wants
    /// to stand). groups[i]: agents with the same Some(id) form a group (group force). others:
    /// agents that repel but are not moved (the robot when visible).
    pub fn step(
        &mut self,
        agents: &mut [Agent],
        preferred: &[Vec2],
        groups: &[Option<u32>],
        others: &[Agent],
        obstacles: &ObstacleSet,
        dt: f64,
    ) {
        if !moves(dt) {
            return;
        }
        let k = &self.consts.1;
        let n = agents.len();
        self.agent_lanes.resize(n);
        // Structure of arrays, and the goal term.
        {
            let lanes::AgentLanes { px, py, vx, vy, r, vmax, fx, fy, .. } = &mut *self.agent_lanes;
            let (px, py, vx, vy) = (&mut px[..n], &mut py[..n], &mut vx[..n], &mut vy[..n]);
            let (r, vmax, fx, fy) = (&mut r[..n], &mut vmax[..n], &mut fx[..n], &mut fy[..n]);
            for (i, a) in agents.iter_mut().enumerate() {
                a.vel = finite_or_zero(a.vel);
                (px[i], py[i]) = (a.pos.x, a.pos.y);
                (vx[i], vy[i]) = (a.vel.x, a.vel.y);
                r[i] = radius(a);
                vmax[i] = k.max_speed_factor * nonneg(a.v_pref, 0.0);
                let pref = preferred.get(i).copied().unwrap_or_else(Vec2::zeros);
                let f = Self::goal_force(k, a.vel, pref);
                (fx[i], fy[i]) = (f.x, f.y);
            }
        }
        // Obstacles.
        if k.obs_a > 0.0 && !obstacles.is_empty() {
            self.obstacle_terms(agents, preferred, obstacles);
        }
        let k = &self.consts.1;
        let l = &mut self.agent_lanes;
        // The robot and other unmoved agents.
        if !others.is_empty() {
            for (i, a) in agents.iter().enumerate() {
                let mut f = Vec2::new(l.fx[i], l.fy[i]);
                for o in others {
                    f += Self::pair(k, a.pos, a.vel, o.pos, finite_or_zero(o.vel), l.r[i] + radius(o));
                }
                (l.fx[i], l.fy[i]) = (f.x, f.y);
            }
        }
        // Pairwise terms, once per unordered pair.
        self.pair_forces(n);
        let has_groups = groups.iter().take(n).any(Option::is_some);
        if has_groups {
            self.scatter_pairs::<true>(agents, groups);
            self.group_forces(agents, preferred, groups);
        } else {
            self.scatter_pairs::<false>(agents, groups);
        }
        // Semi-implicit Euler with the speed clamp.
        let l = &mut self.agent_lanes;
        lanes::integrate(self.isa, l, dt);
        let (px, py, vx, vy) = (&l.px[..n], &l.py[..n], &l.vx[..n], &l.vy[..n]);
        for (i, a) in agents.iter_mut().enumerate() {
            a.pos = Vec2::new(px[i], py[i]);
            a.vel = Vec2::new(vx[i], vy[i]);
        }
    }

    /// The obstacle term of every agent (positions, velocities and radii already in the lanes) into
    /// `self.agent_lanes.ox`, `oy`, as [`Self::obstacle_force`] computes it, added to the forces
    /// (which hold the goal term).
    pub(super) fn obstacle_terms(&mut self, agents: &[Agent], preferred: &[Vec2], obstacles: &ObstacleSet) {
        let k = &self.consts.1;
        let l = &mut self.agent_lanes;
        if lanes::obstacles(self.isa, k, obstacles.polygons(), l) > 0 {
            // Someone exactly on a boundary: the scalar reference backs off along the velocity.
            for (i, a) in agents.iter().enumerate() {
                let o = Self::obstacle_force(k, a.pos, a.vel, l.r[i], obstacles);
                let pref = preferred.get(i).copied().unwrap_or_else(Vec2::zeros);
                let f = Self::goal_force(k, a.vel, pref) + o;
                (l.ox[i], l.oy[i], l.fx[i], l.fy[i]) = (o.x, o.y, f.x, f.y);
            }
        }
    }

    /// The pedestrian and body terms of every unordered pair (i < j, row by row) of the first
    /// `n` agent lanes into `self.pair_lanes.fx`, `fy`, by the lane kernel.
    pub(super) fn pair_forces(&mut self, n: usize) {
        let k = &self.consts.1;
        let l = &mut self.pair_lanes;
        let a = &self.agent_lanes;
        l.resize(n);
        if lanes::pairs(self.isa, k, a, l, n) > 0 {
            // Coincident agents: the scalar reference picks a direction from the velocities.
            for p in 0..l.count() {
                let f = lanes::pair_scalar(k, a, l.i[p] as usize, l.j[p] as usize);
                (l.fx[p], l.fy[p]) = (f.x, f.y);
            }
        }
    }

    /// Adds the pair forces of `self.pair_lanes` (and, with `GROUPS`, the group repulsion) to the
    /// agents' forces, in the order of the scalar pair loop.
    #[inline(always)]
    fn scatter_pairs<const GROUPS: bool>(&mut self, agents: &[Agent], groups: &[Option<u32>]) {
        let k = &self.consts.1;
        let n = agents.len();
        let l = &mut self.pair_lanes;
        if GROUPS {
            // The group repulsion joins each pair's force before it is accumulated.
            let group_of = |i: usize| groups.get(i).copied().flatten();
            let mut p = 0;
            for i in 0..n {
                let gi = group_of(i);
                for j in i + 1..n {
                    if gi.is_some() && gi == group_of(j) {
                        let r = agents[i].pos - agents[j].pos;
                        if r.norm_squared() <= k.grep_thr2 {
                            let g = finite_or_zero(r * k.grep);
                            l.fx[p] += g.x;
                            l.fy[p] += g.y;
                        }
                    }
                    p += 1;
                }
            }
        }
        lanes::scatter_pairs(l, &mut self.agent_lanes, n);
    }

    /// The scalar reference of [`Self::step`]: every term by [`Self::pair`] and
    /// [`Self::obstacle_force`], the pair loop row by row. The lane kernels must reproduce it bit
    /// for bit.
    #[cfg(test)]
    pub(super) fn step_scalar(&mut self, agents: &mut [Agent], s: &Surroundings, dt: f64) {
        let Surroundings { preferred, groups, others, obstacles } = *s;
        if !moves(dt) {
            return;
        }
        let k = self.consts.1;
        let n = agents.len();
        for a in agents.iter_mut() {
            a.vel = finite_or_zero(a.vel);
        }
        let radii: Vec<f64> = agents.iter().map(radius).collect();
        let mut forces: Vec<Vec2> = agents
            .iter()
            .zip(&radii)
            .enumerate()
            .map(|(i, (a, &r))| {
                let pref = preferred.get(i).copied().unwrap_or_else(Vec2::zeros);
                let mut f = Self::goal_force(&k, a.vel, pref);
                f += Self::obstacle_force(&k, a.pos, a.vel, r, obstacles);
                for o in others {
                    f += Self::pair(&k, a.pos, a.vel, o.pos, finite_or_zero(o.vel), r + radius(o));
                }
                f
            })
            .collect();
        let group_of = |i: usize| groups.get(i).copied().flatten();
        for i in 0..n {
            let ai = agents[i];
            let gi = group_of(i);
            let mut fi = Vec2::zeros();
            for j in i + 1..n {
                let aj = &agents[j];
                let mut f = Self::pair(&k, ai.pos, ai.vel, aj.pos, aj.vel, radii[i] + radii[j]);
                if gi.is_some() && gi == group_of(j) {
                    let r = ai.pos - aj.pos;
                    if r.norm_squared() <= k.grep_thr2 {
                        f += finite_or_zero(r * k.grep);
                    }
                }
                fi += f;
                forces[j] -= f;
            }
            forces[i] += fi;
        }
        // The group terms (shared with the fast path) act on the lanes' forces.
        let l = &mut self.agent_lanes;
        l.resize(n);
        for (i, f) in forces.iter().enumerate() {
            (l.fx[i], l.fy[i]) = (f.x, f.y);
        }
        if groups.iter().take(n).any(Option::is_some) {
            self.group_forces(agents, preferred, groups);
        }
        let l = &self.agent_lanes;
        for (i, a) in agents.iter_mut().enumerate() {
            let mut v = a.vel + finite_or_zero(Vec2::new(l.fx[i], l.fy[i])) * dt;
            let vmax = k.max_speed_factor * nonneg(a.v_pref, 0.0);
            let s2 = v.norm_squared();
            if s2 > vmax * vmax {
                let s = s2.sqrt();
                v = if s.is_finite() && s > 0.0 { v * (vmax / s) } else { Vec2::zeros() };
            }
            a.vel = finite_or_zero(v);
            a.pos += a.vel * dt;
        }
    }

    /// Coherence and gaze terms, added to the agents' forces (group repulsion is in the pair loop).
    fn group_forces(&mut self, agents: &[Agent], preferred: &[Vec2], groups: &[Option<u32>]) {
        let k = self.consts.1;
        let n = agents.len();
        let group_of = |i: usize| groups.get(i).copied().flatten();
        self.group_sum.clear();
        self.group_sum.resize(n, (Vec2::zeros(), 0));
        for i in 0..n {
            let Some(g) = group_of(i) else { continue };
            if self.group_sum[i].1 > 0 {
                continue; // Already filled as a member of an earlier agent's group.
            }
            let mut sum = Vec2::zeros();
            let mut count = 0u32;
            for (j, a) in agents.iter().enumerate().skip(i) {
                if group_of(j) == Some(g) {
                    sum += a.pos;
                    count += 1;
                }
            }
            for j in i..n {
                if group_of(j) == Some(g) {
                    self.group_sum[j] = (sum, count);
                }
            }
        }
        for (i, a) in agents.iter().enumerate() {
            let (sum, count) = self.group_sum[i];
            if count < 2 {
                continue;
            }
            let mut f = Vec2::zeros();
            let c = sum / f64::from(count);
            // Coherence: pedsim_ros' softened attraction, active beyond (N − 1)/2 m.
            let to_c = c - a.pos;
            let dist = to_c.norm();
            let threshold = f64::from(count - 1) / 2.0;
            f += to_c * (k.coh * 0.5 * ((dist - threshold).tanh() + 1.0));
            // Gaze: keep the other members' centre within the vision field.
            let pref = finite_or_zero(preferred.get(i).copied().unwrap_or_else(Vec2::zeros));
            let ps = pref.norm();
            if k.gaze > 0.0 && ps > 1e-12 {
                let dir = pref / ps;
                let others = (sum - a.pos) / f64::from(count - 1) - a.pos;
                let ol = others.norm();
                if ol > 1e-12 {
                    let cos = dir.dot(&others) / ol;
                    if cos < k.cos_gaze_fov {
                        let alpha = cos.clamp(-1.0, 1.0).acos() - k.gaze_fov;
                        if alpha > 0.0 {
                            f -= dir * (k.gaze * alpha);
                        }
                    }
                }
            }
            let f = finite_or_zero(f);
            self.agent_lanes.fx[i] += f.x;
            self.agent_lanes.fy[i] += f.y;
        }
    }
}
