//! ORCA's static obstacles: turning the polygons into RVO2's linked vertices (each edge from a
//! vertex to the next, each vertex marked convex or not), once per layout, and the ORCA lines an
//! agent's nearby edges impose, every plan (the obstacle part of RVO2's `computeNewVelocity`).

use super::linear::{push_line, Line};
use super::{left_of, legs, perp, Orca, PolyRange, Vertex, EPS};
use crate::geometry::{cross, Vec2};
use crate::obstacles::ObstacleSet;

/// The vertices and polygon ranges of `obstacles`' polygons (counter-clockwise), leaving out
/// non-finite and repeated points.
pub(super) fn vertices(obstacles: &ObstacleSet) -> (Vec<Vertex>, Vec<PolyRange>) {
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
    (vertices, polys)
}

impl Orca {
    /// RVO2's obstacle ORCA lines for the obstacle neighbours in `self.obst_nb`.
    pub(super) fn obstacle_lines(&mut self, pos: Vec2, vel: Vec2, radius: f64) {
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
