//! Plot-space helpers: bounding boxes, clipping to the view, tick steps, moving averages.

/// A point in plot coordinates.
pub(crate) type P = (f64, f64);

/// An axis-aligned rectangle `[x0, x1] × [y0, y1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rect {
    pub x0: f64,
    pub x1: f64,
    pub y0: f64,
    pub y1: f64,
}

impl Rect {
    /// The smallest rectangle holding the finite points, `None` without one.
    pub fn around(points: impl IntoIterator<Item = P>) -> Option<Self> {
        let mut r: Option<Rect> = None;
        for (x, y) in points {
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            r = Some(match r {
                None => Rect { x0: x, x1: x, y0: y, y1: y },
                Some(r) => Rect { x0: r.x0.min(x), x1: r.x1.max(x), y0: r.y0.min(y), y1: r.y1.max(y) },
            });
        }
        r
    }

    /// From `[[min_x, min_y], [max_x, max_y]]`, `None` unless finite and non-empty.
    pub fn from_bounds(b: [[f64; 2]; 2]) -> Option<Self> {
        let r = Rect { x0: b[0][0], x1: b[1][0], y0: b[0][1], y1: b[1][1] };
        r.is_valid().then_some(r)
    }

    pub fn is_valid(&self) -> bool {
        [self.x0, self.x1, self.y0, self.y1].iter().all(|v| v.is_finite()) && self.x1 > self.x0 && self.y1 > self.y0
    }

    pub fn width(&self) -> f64 {
        self.x1 - self.x0
    }

    pub fn height(&self) -> f64 {
        self.y1 - self.y0
    }

    pub fn grow(&self, m: f64) -> Self {
        Rect { x0: self.x0 - m, x1: self.x1 + m, y0: self.y0 - m, y1: self.y1 + m }
    }

    pub fn intersect(&self, o: &Rect) -> Option<Self> {
        let r = Rect { x0: self.x0.max(o.x0), x1: self.x1.min(o.x1), y0: self.y0.max(o.y0), y1: self.y1.min(o.y1) };
        r.is_valid().then_some(r)
    }

    pub fn contains(&self, (x, y): P) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }

    /// Widens the narrower side (about the centre) so that each side is at least `min_span` and
    /// the aspect ratio stays within `[1 / max_ratio, max_ratio]`.
    pub fn reshaped(&self, min_span: f64, max_ratio: f64) -> Self {
        let (cx, cy) = ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0);
        let mut w = self.width().max(min_span);
        let mut h = self.height().max(min_span);
        w = w.max(h / max_ratio);
        h = h.max(w / max_ratio);
        Rect { x0: cx - w / 2.0, x1: cx + w / 2.0, y0: cy - h / 2.0, y1: cy + h / 2.0 }
    }
}

/// A value range padded by `frac` of its span; a single value or no value gets a unit span.
pub(crate) fn padded_range(values: impl IntoIterator<Item = f64>, frac: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(1.0) {
        let d = (lo.abs() * 0.1).max(0.5);
        return (lo - d, hi + d);
    }
    (lo - frac * span, hi + frac * span)
}

/// The number of multiples of `step` within `[lo, hi]` (what plotters needs to pick `step`).
pub(crate) fn tick_count(lo: f64, hi: f64, step: f64) -> usize {
    let first = (lo / step - 1e-9).ceil();
    let last = (hi / step + 1e-9).floor();
    ((last - first) as i64 + 1).max(2) as usize
}

/// A "nice" step (1, 2 or 5 × 10^k) giving at most `max_ticks` ticks over `span`.
pub(crate) fn nice_step(span: f64, max_ticks: usize) -> f64 {
    let raw = span / max_ticks.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * mag >= raw {
            return m * mag;
        }
    }
    10.0 * mag
}

/// Sutherland–Hodgman clipping of a polygon to `r`.
pub(crate) fn clip_polygon(poly: &[P], r: &Rect) -> Vec<P> {
    type Inside = fn(P, &Rect) -> bool;
    type Cut = fn(P, P, &Rect) -> P;
    fn at_x(a: P, b: P, x: f64) -> P {
        let t = (x - a.0) / (b.0 - a.0);
        (x, a.1 + (b.1 - a.1) * t)
    }
    fn at_y(a: P, b: P, y: f64) -> P {
        let t = (y - a.1) / (b.1 - a.1);
        (a.0 + (b.0 - a.0) * t, y)
    }
    let edges: [(Inside, Cut); 4] = [
        (|p, r| p.0 >= r.x0, |a, b, r| at_x(a, b, r.x0)),
        (|p, r| p.0 <= r.x1, |a, b, r| at_x(a, b, r.x1)),
        (|p, r| p.1 >= r.y0, |a, b, r| at_y(a, b, r.y0)),
        (|p, r| p.1 <= r.y1, |a, b, r| at_y(a, b, r.y1)),
    ];
    let mut out: Vec<P> = poly.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
    for (inside, cut) in edges {
        if out.is_empty() {
            break;
        }
        let input = std::mem::take(&mut out);
        let mut prev = *input.last().expect("non-empty");
        for &cur in &input {
            match (inside(cur, r), inside(prev, r)) {
                (true, true) => out.push(cur),
                (true, false) => {
                    out.push(cut(prev, cur, r));
                    out.push(cur);
                }
                (false, true) => out.push(cut(prev, cur, r)),
                (false, false) => {}
            }
            prev = cur;
        }
    }
    out
}

/// Liang–Barsky clipping of the segment `a`–`b` to `r`.
pub(crate) fn clip_segment(a: P, b: P, r: &Rect) -> Option<(P, P)> {
    if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
        return None;
    }
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a.0 - r.x0), (dx, r.x1 - a.0), (-dy, a.1 - r.y0), (dy, r.y1 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some(((a.0 + t0 * dx, a.1 + t0 * dy), (a.0 + t1 * dx, a.1 + t1 * dy)))
}

/// The parts of a polyline inside `r`, each with at least two points.
pub(crate) fn clip_polyline(points: &[P], r: &Rect) -> Vec<Vec<P>> {
    let mut parts: Vec<Vec<P>> = Vec::new();
    let mut cur: Vec<P> = Vec::new();
    for w in points.windows(2) {
        match clip_segment(w[0], w[1], r) {
            Some((a, b)) => {
                let joined = cur.last().is_some_and(|&l| l == a);
                if !joined {
                    if cur.len() >= 2 {
                        parts.push(std::mem::take(&mut cur));
                    }
                    cur.clear();
                    cur.push(a);
                }
                cur.push(b);
            }
            None => {
                if cur.len() >= 2 {
                    parts.push(std::mem::take(&mut cur));
                }
                cur.clear();
            }
        }
    }
    if cur.len() >= 2 {
        parts.push(cur);
    }
    parts
}

/// A centred moving average over `window` points (shrinking at the ends).
pub(crate) fn moving_average(points: &[P], window: usize) -> Vec<P> {
    let half = window / 2;
    let n = points.len();
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0);
    for p in points {
        prefix.push(prefix.last().copied().unwrap_or(0.0) + p.1);
    }
    (0..n)
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(n);
            (points[i].0, (prefix[hi] - prefix[lo]) / (hi - lo) as f64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const UNIT: Rect = Rect { x0: 0.0, x1: 1.0, y0: 0.0, y1: 1.0 };

    #[test]
    fn polygon_clipping_cuts_to_the_rectangle() {
        let big = [(-1.0, -1.0), (2.0, -1.0), (2.0, 2.0), (-1.0, 2.0)];
        let c = clip_polygon(&big, &UNIT);
        assert_eq!(c.len(), 4);
        assert!(c.iter().all(|&p| UNIT.contains(p)));
        assert!(clip_polygon(&[(5.0, 5.0), (6.0, 5.0), (6.0, 6.0)], &UNIT).is_empty());
        assert!(clip_polygon(&[], &UNIT).is_empty());
    }

    #[test]
    fn polyline_clipping_splits_at_the_border() {
        let line = [(0.5, 0.5), (2.0, 0.5), (2.0, 0.8), (0.5, 0.8)];
        let parts = clip_polyline(&line, &UNIT);
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[0], vec![(0.5, 0.5), (1.0, 0.5)]);
        assert_eq!(parts[1], vec![(1.0, 0.8), (0.5, 0.8)]);
        assert!(clip_polyline(&[(0.5, 0.5)], &UNIT).is_empty());
    }

    #[test]
    fn moving_average_smooths_and_keeps_length() {
        let pts: Vec<P> = (0..10).map(|i| (i as f64, if i % 2 == 0 { 0.0 } else { 2.0 })).collect();
        let ma = moving_average(&pts, 4);
        assert_eq!(ma.len(), 10);
        assert!(ma[3..7].iter().all(|p| (p.1 - 1.0).abs() < 0.5));
        assert!(moving_average(&[], 5).is_empty());
    }

    #[test]
    fn ranges_and_steps_are_sane() {
        assert_eq!(padded_range([], 0.1), (0.0, 1.0));
        let (lo, hi) = padded_range([3.0], 0.1);
        assert!(lo < 3.0 && hi > 3.0);
        assert_eq!(nice_step(9.0, 8), 2.0);
        assert_eq!(nice_step(0.9, 10), 0.1);
        assert_eq!(tick_count(-4.5, 4.5, 2.0), 5);
        let r = Rect { x0: 0.0, x1: 10.0, y0: 0.0, y1: 1.0 }.reshaped(2.0, 2.0);
        assert!((r.height() - 5.0).abs() < 1e-9 && (r.width() - 10.0).abs() < 1e-9);
    }
}
