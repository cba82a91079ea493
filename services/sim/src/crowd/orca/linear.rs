//! RVO2's linear programs (`linearProgram1/2/3`): the velocity nearest the preferred one inside
//! every ORCA half-plane and the max-speed disc, or, when the half-planes leave nothing, the one
//! that violates the agent constraints least while keeping the obstacle ones hard. They know
//! only lines and a disc, not agents, so they sit apart from the constraint building.

use super::{perp, EPS};
use crate::geometry::{cross, Vec2};

/// A directed line; the permitted half-plane is on its left.
#[derive(Debug, Clone, Copy)]
pub(super) struct Line {
    pub(super) point: Vec2,
    pub(super) dir: Vec2,
}

/// Keeps only finite constraints: a NaN line would silently corrupt every later comparison.
#[inline]
pub(super) fn push_line(lines: &mut Vec<Line>, line: Line) {
    if line.point.iter().all(|x| x.is_finite()) && line.dir.iter().all(|x| x.is_finite()) {
        lines.push(line);
    }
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
pub(super) fn lp2(lines: &[Line], radius: f64, opt: Vec2, dir_opt: bool, result: &mut Vec2) -> usize {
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
pub(super) fn lp3(lines: &[Line], num_obst: usize, begin: usize, radius: f64, result: &mut Vec2, proj: &mut Vec<Line>) {
    let mut distance = 0.0;
    for i in begin..lines.len() {
        let li = lines[i];
        if cross(li.dir, li.point - *result) > distance {
            proj.clear();
            proj.extend_from_slice(&lines[..num_obst]);
            // The agent lines before i; none when the failure is on an obstacle line (RVO2's
            // loop from numObstLines to i is then empty; a slice from 2 to 1 would panic, as a
            // 20-minute soak found).
            for lj in lines.get(num_obst..i).unwrap_or(&[]) {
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

    #[test]
    fn an_infeasible_obstacle_line_leaves_no_agent_line_to_project_and_does_not_panic() {
        // Two obstacle lines that exclude each other (a pedestrian pressed between two walls):
        // lp2 fails on the second, an obstacle line, so lp3 starts below the agent lines.
        let lines = [
            Line { point: Vec2::new(0.0, 1.0), dir: Vec2::new(1.0, 0.0) }, // y ≥ 1
            Line { point: Vec2::new(0.0, -1.0), dir: Vec2::new(-1.0, 0.0) }, // y ≤ −1
            Line { point: Vec2::new(0.5, 0.0), dir: Vec2::new(0.0, 1.0) }, // an agent line
        ];
        let mut result = Vec2::zeros();
        let fail = lp2(&lines, 2.0, Vec2::new(0.3, 0.0), false, &mut result);
        assert!(fail < 2, "the program fails on an obstacle line ({fail})");
        let mut proj = Vec::new();
        lp3(&lines, 2, fail, 2.0, &mut result, &mut proj);
        assert!(result.x.is_finite() && result.y.is_finite() && result.norm() <= 2.0 + 1e-9, "{result:?}");
    }
}
