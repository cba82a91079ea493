//! Static obstacles. Every obstacle is kept as a closed, counter-clockwise polygon: a wall
//! segment with a thickness becomes the rectangle it covers, so one exact distance routine serves
//! collision tests, the social-force obstacle term, ORCA's obstacle lines and the grid.

use crate::geometry::{cross, point_segment_distance, segment_segment_distance, Vec2};

/// A closed polygon, vertices counter-clockwise, with its bounding box for quick rejection.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    points: Vec<Vec2>,
    min: Vec2,
    max: Vec2,
}

impl Polygon {
    /// Builds a polygon from at least three vertices in either orientation (stored CCW).
    /// Returns `None` for fewer than three points or zero area.
    pub fn new(mut points: Vec<Vec2>) -> Option<Self> {
        if points.len() < 3 {
            return None;
        }
        let area2: f64 = (0..points.len()).map(|i| cross(points[i], points[(i + 1) % points.len()])).sum();
        if area2.abs() <= 1e-12 {
            return None;
        }
        if area2 < 0.0 {
            points.reverse();
        }
        let mut min = points[0];
        let mut max = points[0];
        for p in &points {
            min = min.inf(p);
            max = max.sup(p);
        }
        Some(Self { points, min, max })
    }

    /// The rectangle covered by a wall from `a` to `b` of total width `thickness`.
    pub fn from_segment(a: Vec2, b: Vec2, thickness: f64) -> Option<Self> {
        let d = b - a;
        let len = d.norm();
        if len <= 1e-12 || thickness <= 0.0 {
            return None;
        }
        let n = Vec2::new(-d.y, d.x) / len * (thickness / 2.0);
        Self::new(vec![a - n, b - n, b + n, a + n])
    }

    /// Vertices, counter-clockwise.
    pub fn points(&self) -> &[Vec2] {
        &self.points
    }

    /// Edges as (start, end) pairs, counter-clockwise.
    pub fn edges(&self) -> impl Iterator<Item = (Vec2, Vec2)> + '_ {
        let n = self.points.len();
        (0..n).map(move |i| (self.points[i], self.points[(i + 1) % n]))
    }

    /// Axis-aligned bounding box (min, max).
    pub fn bounds(&self) -> (Vec2, Vec2) {
        (self.min, self.max)
    }

    /// Whether `p` lies inside (or on the boundary of) the polygon.
    pub fn contains(&self, p: Vec2) -> bool {
        if p.x < self.min.x || p.y < self.min.y || p.x > self.max.x || p.y > self.max.y {
            return false;
        }
        let mut inside = false;
        for (a, b) in self.edges() {
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
                if p.x < x {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// Lower bound on the distance from `p` to the polygon, from the bounding box alone.
    #[inline]
    fn box_distance(&self, p: Vec2) -> f64 {
        let dx = (self.min.x - p.x).max(0.0).max(p.x - self.max.x);
        let dy = (self.min.y - p.y).max(0.0).max(p.y - self.max.y);
        (dx * dx + dy * dy).sqrt()
    }

    /// The boundary point nearest to `p`.
    pub fn closest_boundary_point(&self, p: Vec2) -> Vec2 {
        let mut best = self.points[0];
        let mut best_d = f64::INFINITY;
        for (a, b) in self.edges() {
            let q = crate::geometry::closest_point_on_segment(p, a, b);
            let d = (q - p).norm_squared();
            if d < best_d {
                best_d = d;
                best = q;
            }
        }
        best
    }

    /// In one pass over the edges: the boundary point nearest to `p` (as
    /// [`Polygon::closest_boundary_point`]) and whether `p` lies inside or on the boundary (as
    /// [`Polygon::contains`]).
    #[inline]
    pub fn closest_boundary_point_and_contains(&self, p: Vec2) -> (Vec2, bool) {
        let pts = &self.points[..];
        let in_box = !(p.x < self.min.x || p.y < self.min.y || p.x > self.max.x || p.y > self.max.y);
        let mut best = pts[0];
        let mut best_d = f64::INFINITY;
        let mut inside = false;
        // Edges in the order of `edges()` (the closing edge last), so ties break the same way;
        // the crossing parity does not depend on the order.
        let mut visit = |a: Vec2, b: Vec2| {
            let q = crate::geometry::closest_point_on_segment(p, a, b);
            let d = (q - p).norm_squared();
            if d < best_d {
                best_d = d;
                best = q;
            }
            if in_box && (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
                if p.x < x {
                    inside = !inside;
                }
            }
        };
        for w in pts.windows(2) {
            visit(w[0], w[1]);
        }
        visit(pts[pts.len() - 1], pts[0]);
        (best, inside)
    }

    /// Distance from `p` to the polygon (0 inside).
    pub fn distance(&self, p: Vec2) -> f64 {
        if self.contains(p) {
            return 0.0;
        }
        self.edges().map(|(a, b)| point_segment_distance(p, a, b)).fold(f64::INFINITY, f64::min)
    }

    /// Distance from the segment `p0`–`p1` to the polygon (0 when it enters or touches it).
    pub fn segment_distance(&self, p0: Vec2, p1: Vec2) -> f64 {
        if self.contains(p0) || self.contains(p1) {
            return 0.0;
        }
        self.edges().map(|(a, b)| segment_segment_distance(p0, p1, a, b)).fold(f64::INFINITY, f64::min)
    }
}

/// All static obstacles of a scenario.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObstacleSet {
    polygons: Vec<Polygon>,
}

impl ObstacleSet {
    /// An obstacle set from polygons.
    pub fn new(polygons: Vec<Polygon>) -> Self {
        Self { polygons }
    }

    /// The polygons, each counter-clockwise.
    pub fn polygons(&self) -> &[Polygon] {
        &self.polygons
    }

    /// Whether there is no obstacle at all.
    pub fn is_empty(&self) -> bool {
        self.polygons.is_empty()
    }

    /// Distance from `p` to the nearest obstacle (∞ with none).
    pub fn distance(&self, p: Vec2) -> f64 {
        let mut best = f64::INFINITY;
        for poly in &self.polygons {
            if poly.box_distance(p) < best {
                best = best.min(poly.distance(p));
            }
        }
        best
    }

    /// Whether a disc of radius `r` moving in a straight line from `p0` to `p1` touches any
    /// obstacle anywhere along the way (the exact swept test, not only at the end point).
    pub fn swept_disc_hits(&self, p0: Vec2, p1: Vec2, r: f64) -> bool {
        let lo = p0.inf(&p1);
        let hi = p0.sup(&p1);
        self.polygons.iter().any(|poly| {
            let (min, max) = poly.bounds();
            if lo.x - r > max.x || lo.y - r > max.y || hi.x + r < min.x || hi.y + r < min.y {
                return false;
            }
            poly.segment_distance(p0, p1) < r
        })
    }

    /// Whether the straight segment `p0`–`p1` keeps at least `clearance` from every obstacle.
    pub fn segment_clear(&self, p0: Vec2, p1: Vec2, clearance: f64) -> bool {
        !self.swept_disc_hits(p0, p1, clearance)
    }

    /// For each obstacle within `range` of `p`: the nearest boundary point and the distance to it
    /// (0 inside). Used by the social-force obstacle term.
    pub fn nearby_points(&self, p: Vec2, range: f64, mut f: impl FnMut(Vec2, f64)) {
        for poly in &self.polygons {
            if poly.box_distance(p) > range {
                continue;
            }
            let (q, inside) = poly.closest_boundary_point_and_contains(p);
            let d = if inside { 0.0 } else { (q - p).norm() };
            if d <= range {
                f(q, d);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall() -> Polygon {
        Polygon::from_segment(Vec2::new(-1.5, 2.5), Vec2::new(1.5, 2.5), 0.2).unwrap()
    }

    #[test]
    fn segment_becomes_its_rectangle() {
        let w = wall();
        assert!(w.contains(Vec2::new(0.0, 2.55)));
        assert!(!w.contains(Vec2::new(0.0, 2.65)));
        assert!((w.distance(Vec2::new(0.0, 3.0)) - 0.4).abs() < 1e-12);
        assert!((w.distance(Vec2::new(2.5, 2.5)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn clockwise_input_is_reoriented() {
        let p = Polygon::new(vec![Vec2::new(0.0, 0.0), Vec2::new(0.0, 1.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, 0.0)])
            .unwrap();
        let area2: f64 = p.edges().map(|(a, b)| cross(a, b)).sum();
        assert!(area2 > 0.0);
        assert!(Polygon::new(vec![Vec2::zeros(), Vec2::new(1.0, 0.0)]).is_none());
    }

    #[test]
    fn swept_disc_catches_a_pass_through_a_thin_wall() {
        let set = ObstacleSet::new(vec![wall()]);
        // Both end points are far from the wall; the motion between them crosses it.
        assert!(set.swept_disc_hits(Vec2::new(0.0, 1.5), Vec2::new(0.0, 3.5), 0.3));
        assert!(!set.swept_disc_hits(Vec2::new(2.0, 1.5), Vec2::new(2.0, 3.5), 0.3));
        // Grazing: 0.25 m from the wall's end with radius 0.3 touches it.
        assert!(set.swept_disc_hits(Vec2::new(1.75, 1.5), Vec2::new(1.75, 3.5), 0.3));
    }
}
