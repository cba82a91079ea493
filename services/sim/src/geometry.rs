//! Plane geometry on `f64` vectors: distances between points and segments, swept-disc tests
//! and angle wrapping. Everything the collision checks rely on lives here so it is tested once.

/// A point or vector in the world plane (metres, metres per second).
pub type Vec2 = nalgebra::Vector2<f64>;

/// The z component of the 3-D cross product of two plane vectors.
#[inline]
pub fn cross(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    let mut w = a % (2.0 * PI);
    if w <= -PI {
        w += 2.0 * PI;
    } else if w > PI {
        w -= 2.0 * PI;
    }
    w
}

/// The point of segment `a`–`b` closest to `p`.
#[inline]
pub fn closest_point_on_segment(p: Vec2, a: Vec2, b: Vec2) -> Vec2 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 <= f64::EPSILON {
        return a;
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    a + ab * t
}

/// Distance from `p` to the segment `a`–`b`.
#[inline]
pub fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    (p - closest_point_on_segment(p, a, b)).norm()
}

/// Whether the closed segments `a0`–`a1` and `b0`–`b1` share a point.
pub fn segments_intersect(a0: Vec2, a1: Vec2, b0: Vec2, b1: Vec2) -> bool {
    let d1 = cross(a1 - a0, b0 - a0);
    let d2 = cross(a1 - a0, b1 - a0);
    let d3 = cross(b1 - b0, a0 - b0);
    let d4 = cross(b1 - b0, a1 - b0);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return true;
    }
    // Collinear or touching cases: fall back on distances.
    let eps = 1e-12;
    point_segment_distance(b0, a0, a1) <= eps
        || point_segment_distance(b1, a0, a1) <= eps
        || point_segment_distance(a0, b0, b1) <= eps
        || point_segment_distance(a1, b0, b1) <= eps
}

/// Distance between the segments `a0`–`a1` and `b0`–`b1` (0 when they cross).
pub fn segment_segment_distance(a0: Vec2, a1: Vec2, b0: Vec2, b1: Vec2) -> f64 {
    if segments_intersect(a0, a1, b0, b1) {
        return 0.0;
    }
    point_segment_distance(a0, b0, b1)
        .min(point_segment_distance(a1, b0, b1))
        .min(point_segment_distance(b0, a0, a1))
        .min(point_segment_distance(b1, a0, a1))
}

/// The smallest |`p0` + `v`·s| over s ∈ [0, `duration`]: the closest approach of two points
/// whose offset starts at `p0` and changes at the constant rate `v`. This is what makes the
/// collision test exact over a step instead of only at its end.
#[inline]
pub fn closest_approach(p0: Vec2, v: Vec2, duration: f64) -> f64 {
    let vv = v.norm_squared();
    if vv <= f64::EPSILON {
        return p0.norm();
    }
    let s = (-p0.dot(&v) / vv).clamp(0.0, duration);
    (p0 + v * s).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_stays_in_half_open_interval() {
        assert!((wrap_angle(PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-5.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(0.3) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn segment_distances() {
        let a = Vec2::new(0.0, 0.0);
        let b = Vec2::new(2.0, 0.0);
        assert!((point_segment_distance(Vec2::new(1.0, 1.0), a, b) - 1.0).abs() < 1e-12);
        assert!((point_segment_distance(Vec2::new(3.0, 0.0), a, b) - 1.0).abs() < 1e-12);
        assert_eq!(segment_segment_distance(a, b, Vec2::new(1.0, -1.0), Vec2::new(1.0, 1.0)), 0.0);
        let d = segment_segment_distance(a, b, Vec2::new(0.0, 0.5), Vec2::new(2.0, 0.5));
        assert!((d - 0.5).abs() < 1e-12);
    }

    #[test]
    fn closest_approach_sees_a_pass_through_inside_the_step() {
        // Two agents 4 m apart closing at 16 m/s cross each other within a 0.25 s step: the
        // end-of-step distance is 0 here only by luck; the closest approach is 0 regardless.
        let p0 = Vec2::new(-2.0, 0.1);
        let v = Vec2::new(16.0, 0.0);
        assert!((closest_approach(p0, v, 0.25) - 0.1).abs() < 1e-12);
        // Moving apart: the start is the closest point.
        assert!((closest_approach(Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0), 1.0) - 1.0).abs() < 1e-12);
    }
}
