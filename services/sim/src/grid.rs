//! The occupancy grid, A* and the goal-rooted distance field.
//!
//! The grid is inflated by the robot's radius, so the robot's centre may stand on any free cell.
//! Moves are 8-connected (straight 1 cell, diagonal √2 cells) and never cut a corner of an
//! occupied cell. [`astar`] is the literal planner (octile heuristic). [`DistanceField`] runs the
//! same edge costs backwards from the goal once per map and goal: every cell then holds its A*
//! path length, which makes per-step replanning, and d_g at every lookahead pose, a lookup.

use crate::geometry::Vec2;
use crate::obstacles::ObstacleSet;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

const SQRT2: f64 = std::f64::consts::SQRT_2;
/// Neighbour offsets with their cost in cells: 4 straight moves then 4 diagonals.
const MOVES: [(i32, i32, f64); 8] = [
    (1, 0, 1.0),
    (-1, 0, 1.0),
    (0, 1, 1.0),
    (0, -1, 1.0),
    (1, 1, SQRT2),
    (1, -1, SQRT2),
    (-1, 1, SQRT2),
    (-1, -1, SQRT2),
];

/// Within this distance of the goal (m), d_g is the straight-line distance when in view.
const NEAR_GOAL: f64 = 1.0;

/// A cell index (column, row).
pub type Cell = (usize, usize);

/// An occupancy grid over an axis-aligned map.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    origin: Vec2,
    resolution: f64,
    width: usize,
    height: usize,
    occupied: Vec<bool>,
}

impl OccupancyGrid {
    /// Rasterises `obstacles` over `[min, max]` at `resolution` m per cell; a cell is occupied
    /// when its centre is closer than `inflation` to an obstacle. Cells outside the map do not
    /// exist, so the map border acts as a wall.
    pub fn new(min: Vec2, max: Vec2, resolution: f64, obstacles: &ObstacleSet, inflation: f64) -> Self {
        let width = (((max.x - min.x) / resolution).ceil() as usize).max(1);
        let height = (((max.y - min.y) / resolution).ceil() as usize).max(1);
        let mut grid = Self { origin: min, resolution, width, height, occupied: vec![false; width * height] };
        for poly in obstacles.polygons() {
            let (lo, hi) = poly.bounds();
            let (c0, r0) = grid.clamped_cell(lo - Vec2::repeat(inflation + resolution));
            let (c1, r1) = grid.clamped_cell(hi + Vec2::repeat(inflation + resolution));
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let idx = r * width + c;
                    if !grid.occupied[idx] && poly.distance(grid.center((c, r))) < inflation {
                        grid.occupied[idx] = true;
                    }
                }
            }
        }
        grid
    }

    /// Cells per row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Metres per cell.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Lower-left corner of the map.
    pub fn origin(&self) -> Vec2 {
        self.origin
    }

    /// Whether `cell` is occupied.
    #[inline]
    pub fn is_occupied(&self, cell: Cell) -> bool {
        self.occupied[cell.1 * self.width + cell.0]
    }

    /// Number of occupied cells.
    pub fn occupied_count(&self) -> usize {
        self.occupied.iter().filter(|o| **o).count()
    }

    /// The cell containing `p`, if `p` is on the map.
    #[inline]
    pub fn cell_of(&self, p: Vec2) -> Option<Cell> {
        let c = ((p.x - self.origin.x) / self.resolution).floor();
        let r = ((p.y - self.origin.y) / self.resolution).floor();
        if c < 0.0 || r < 0.0 || c >= self.width as f64 || r >= self.height as f64 {
            return None;
        }
        Some((c as usize, r as usize))
    }

    /// The cell containing `p`, or the nearest border cell when `p` is off the map.
    #[inline]
    pub fn clamped_cell(&self, p: Vec2) -> Cell {
        let c = ((p.x - self.origin.x) / self.resolution).floor();
        let r = ((p.y - self.origin.y) / self.resolution).floor();
        let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, (self.width - 1) as f64) };
        let r = if r.is_nan() { 0.0 } else { r.clamp(0.0, (self.height - 1) as f64) };
        (c as usize, r as usize)
    }

    /// Centre of `cell` in world coordinates.
    #[inline]
    pub fn center(&self, cell: Cell) -> Vec2 {
        Vec2::new(
            self.origin.x + (cell.0 as f64 + 0.5) * self.resolution,
            self.origin.y + (cell.1 as f64 + 0.5) * self.resolution,
        )
    }

    /// The free cell nearest to `p` (by centre distance), searching outward ring by ring.
    pub fn nearest_free(&self, p: Vec2) -> Option<Cell> {
        let (c0, r0) = self.clamped_cell(p);
        let max_ring = self.width.max(self.height);
        for ring in 0..=max_ring {
            let mut best: Option<(f64, Cell)> = None;
            let ring = ring as i64;
            for dr in -ring..=ring {
                for dc in -ring..=ring {
                    if dr.abs() != ring && dc.abs() != ring {
                        continue;
                    }
                    let (c, r) = (c0 as i64 + dc, r0 as i64 + dr);
                    if c < 0 || r < 0 || c >= self.width as i64 || r >= self.height as i64 {
                        continue;
                    }
                    let cell = (c as usize, r as usize);
                    if self.is_occupied(cell) {
                        continue;
                    }
                    let d = (self.center(cell) - p).norm_squared();
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, cell));
                    }
                }
            }
            if let Some((_, cell)) = best {
                return Some(cell);
            }
        }
        None
    }

    /// The 8-connected neighbours of `cell` reachable without cutting an occupied corner,
    /// with their step cost in cells.
    #[inline]
    fn neighbours(&self, cell: Cell) -> impl Iterator<Item = (Cell, f64)> + '_ {
        let (c, r) = (cell.0 as i32, cell.1 as i32);
        MOVES.iter().filter_map(move |&(dc, dr, cost)| {
            let (nc, nr) = (c + dc, r + dr);
            if nc < 0 || nr < 0 || nc >= self.width as i32 || nr >= self.height as i32 {
                return None;
            }
            let n = (nc as usize, nr as usize);
            if self.is_occupied(n) {
                return None;
            }
            if dc != 0
                && dr != 0
                && (self.is_occupied((nc as usize, r as usize)) || self.is_occupied((c as usize, nr as usize)))
            {
                return None;
            }
            Some((n, cost))
        })
    }

    /// Whether the straight segment from `a` to `b` crosses only free cells (every cell the
    /// segment touches is tested, so the line cannot slip through a diagonal gap).
    pub fn line_of_sight(&self, a: Vec2, b: Vec2) -> bool {
        let (Some(start), Some(end)) = (self.cell_of(a), self.cell_of(b)) else {
            return false;
        };
        let (mut c, mut r) = (start.0 as i64, start.1 as i64);
        let (ec, er) = (end.0 as i64, end.1 as i64);
        let d = b - a;
        let step_c: i64 = if d.x > 0.0 { 1 } else { -1 };
        let step_r: i64 = if d.y > 0.0 { 1 } else { -1 };
        let inv = |v: f64| if v.abs() < 1e-15 { f64::INFINITY } else { 1.0 / v.abs() };
        let (tdx, tdy) = (self.resolution * inv(d.x), self.resolution * inv(d.y));
        let local = (a - self.origin) / self.resolution;
        let frac = |x: f64, step: i64| if step > 0 { 1.0 - x.fract() } else { x.fract() };
        let mut tmx = if d.x.abs() < 1e-15 { f64::INFINITY } else { frac(local.x, step_c) * tdx };
        let mut tmy = if d.y.abs() < 1e-15 { f64::INFINITY } else { frac(local.y, step_r) * tdy };
        let limit = self.width + self.height + 2;
        for _ in 0..limit {
            if self.is_occupied((c as usize, r as usize)) {
                return false;
            }
            if c == ec && r == er {
                return true;
            }
            if (tmx - tmy).abs() < 1e-12 {
                // Passing exactly through a corner: both side cells must be free too.
                let (nc, nr) = (c + step_c, r + step_r);
                if self.in_map(nc, r) && self.is_occupied((nc as usize, r as usize)) {
                    return false;
                }
                if self.in_map(c, nr) && self.is_occupied((c as usize, nr as usize)) {
                    return false;
                }
                c = nc;
                r = nr;
                tmx += tdx;
                tmy += tdy;
            } else if tmx < tmy {
                c += step_c;
                tmx += tdx;
            } else {
                r += step_r;
                tmy += tdy;
            }
            if !self.in_map(c, r) {
                return false;
            }
        }
        false
    }

    #[inline]
    fn in_map(&self, c: i64, r: i64) -> bool {
        c >= 0 && r >= 0 && c < self.width as i64 && r < self.height as i64
    }
}

/// Octile distance between two cells, in cells: the exact 8-connected length on an empty grid.
#[inline]
pub fn octile(a: Cell, b: Cell) -> f64 {
    let dx = (a.0 as f64 - b.0 as f64).abs();
    let dy = (a.1 as f64 - b.1 as f64).abs();
    dx.max(dy) + (SQRT2 - 1.0) * dx.min(dy)
}

#[derive(Copy, Clone, PartialEq)]
struct Entry {
    priority: f64,
    g: f64,
    index: usize,
}
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on priority; among equals prefer the deeper node (larger g).
        other.priority.total_cmp(&self.priority).then(self.g.total_cmp(&other.g))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// An A* path: its cells from start to goal and its length in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPath {
    pub cells: Vec<Cell>,
    pub length: f64,
}

/// A* from `start` to `goal` on the 8-connected grid with the octile heuristic.
/// `None` when either cell is occupied or the goal is unreachable.
pub fn astar(grid: &OccupancyGrid, start: Cell, goal: Cell) -> Option<GridPath> {
    if grid.is_occupied(start) || grid.is_occupied(goal) {
        return None;
    }
    let w = grid.width;
    let idx = |c: Cell| c.1 * w + c.0;
    let mut g = vec![f64::INFINITY; w * grid.height];
    let mut parent = vec![usize::MAX; w * grid.height];
    let mut closed = vec![false; w * grid.height];
    let mut open = BinaryHeap::new();
    g[idx(start)] = 0.0;
    open.push(Entry { priority: octile(start, goal), g: 0.0, index: idx(start) });
    while let Some(Entry { index, g: gi, .. }) = open.pop() {
        if closed[index] {
            continue;
        }
        closed[index] = true;
        let cell = (index % w, index / w);
        if cell == goal {
            let mut cells = vec![cell];
            let mut at = index;
            while parent[at] != usize::MAX {
                at = parent[at];
                cells.push((at % w, at / w));
            }
            cells.reverse();
            return Some(GridPath { cells, length: gi * grid.resolution });
        }
        for (n, cost) in grid.neighbours(cell) {
            let ni = idx(n);
            let ng = gi + cost;
            if ng < g[ni] && !closed[ni] {
                g[ni] = ng;
                parent[ni] = index;
                open.push(Entry { priority: ng + octile(n, goal), g: ng, index: ni });
            }
        }
    }
    None
}

/// Path lengths to one goal from every cell: Dijkstra run backwards from the goal with A*'s
/// edge costs. Cell values are the exact A* lengths; [`DistanceField::distance`] adds the
/// offset from a continuous position to the cell it is read from.
#[derive(Debug, Clone)]
pub struct DistanceField {
    grid: OccupancyGrid,
    /// Metres to the goal from each cell centre (∞ where unreachable).
    dist: Vec<f64>,
    goal: Vec2,
    goal_cell: Cell,
}

impl DistanceField {
    /// Builds the field toward `goal` (snapped to the nearest free cell if it lies in an
    /// inflated one). `None` when the grid has no free cell at all.
    pub fn new(grid: OccupancyGrid, goal: Vec2) -> Option<Self> {
        let goal_cell = match grid.cell_of(goal) {
            Some(c) if !grid.is_occupied(c) => c,
            _ => grid.nearest_free(goal)?,
        };
        let goal = if grid.cell_of(goal) == Some(goal_cell) { goal } else { grid.center(goal_cell) };
        let w = grid.width;
        let mut dist = vec![f64::INFINITY; w * grid.height];
        let mut heap = BinaryHeap::new();
        let gi = goal_cell.1 * w + goal_cell.0;
        dist[gi] = 0.0;
        heap.push(Entry { priority: 0.0, g: 0.0, index: gi });
        while let Some(Entry { priority: d, index, .. }) = heap.pop() {
            if d > dist[index] {
                continue;
            }
            let cell = (index % w, index / w);
            // Diagonal moves are symmetric and the corner rule is symmetric, so the forward
            // neighbours are exactly the backward ones.
            for (n, cost) in grid.neighbours(cell) {
                let ni = n.1 * w + n.0;
                let nd = d + cost;
                if nd < dist[ni] {
                    dist[ni] = nd;
                    heap.push(Entry { priority: nd, g: nd, index: ni });
                }
            }
        }
        for d in &mut dist {
            *d *= grid.resolution;
        }
        Some(Self { grid, dist, goal, goal_cell })
    }

    /// The grid the field was built on.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }

    /// The goal (after snapping).
    pub fn goal(&self) -> Vec2 {
        self.goal
    }

    /// The goal's cell.
    pub fn goal_cell(&self) -> Cell {
        self.goal_cell
    }

    /// Path length from the centre of `cell` (m; ∞ where unreachable).
    #[inline]
    pub fn cell_distance(&self, cell: Cell) -> f64 {
        self.dist[cell.1 * self.grid.width + cell.0]
    }

    /// The cell a continuous position `p` reads the field from, with the value there: among
    /// its own cell and the 8 around it, the reachable one minimising `field + |p − centre|`;
    /// further out (an occupied pocket) the nearest free cell. The goal cell is read from the
    /// goal itself, so the distance falls to exactly 0 at the goal.
    #[inline]
    fn entry(&self, p: Vec2) -> Option<(Cell, f64)> {
        let (c0, r0) = self.grid.clamped_cell(p);
        let mut best: Option<(Cell, f64)> = None;
        for dr in -1i64..=1 {
            for dc in -1i64..=1 {
                let (c, r) = (c0 as i64 + dc, r0 as i64 + dr);
                if !self.grid.in_map(c, r) {
                    continue;
                }
                let cell = (c as usize, r as usize);
                let d = self.cell_distance(cell);
                if !d.is_finite() {
                    continue;
                }
                let anchor = if cell == self.goal_cell { self.goal } else { self.grid.center(cell) };
                let total = d + (p - anchor).norm();
                if best.is_none_or(|(_, b)| total < b) {
                    best = Some((cell, total));
                }
            }
        }
        if best.is_some() {
            return best;
        }
        let cell = self.grid.nearest_free(p)?;
        let d = self.cell_distance(cell);
        d.is_finite().then(|| (cell, d + (p - self.grid.center(cell)).norm()))
    }

    /// d_g: the A* path length from `p` to the goal (m). Where the goal cannot be reached from
    /// `p` the straight-line distance stands in, so the value is always finite.
    #[inline]
    pub fn distance(&self, p: Vec2) -> f64 {
        // Near the goal and in view of it, the path is the straight line: this keeps the goal
        // test (d_g < g_off) free of the grid's quantisation.
        let direct = (self.goal - p).norm();
        if direct <= NEAR_GOAL && self.grid.line_of_sight(p, self.goal) {
            return direct;
        }
        match self.entry(p) {
            Some((_, d)) => d,
            None => (self.goal - p).norm(),
        }
    }

    /// Appends to `out` the shortest path from `p` toward the goal, as world points starting at
    /// `p`, until its arc length reaches `max_length` (the last point is cut at exactly that
    /// length) or the goal is reached (the last point is the goal). Descending the field from
    /// cell to cell follows an optimal A* path.
    pub fn path_from(&self, p: Vec2, max_length: f64, out: &mut Vec<Vec2>) {
        out.push(p);
        let Some((mut cell, _)) = self.entry(p) else {
            push_cut(out, self.goal, max_length, &mut 0.0);
            return;
        };
        let mut length = 0.0;
        let first = if cell == self.goal_cell { self.goal } else { self.grid.center(cell) };
        if !push_cut(out, first, max_length, &mut length) {
            return;
        }
        while cell != self.goal_cell {
            let here = self.cell_distance(cell);
            let mut next: Option<(Cell, f64)> = None;
            for (n, cost) in self.grid.neighbours(cell) {
                let through = self.cell_distance(n) + cost * self.grid.resolution;
                if through <= here + 1e-9 && next.is_none_or(|(_, b)| through < b) {
                    next = Some((n, through));
                }
            }
            let Some((n, _)) = next else { return };
            cell = n;
            let point = if cell == self.goal_cell { self.goal } else { self.grid.center(cell) };
            if !push_cut(out, point, max_length, &mut length) {
                return;
            }
        }
    }

    /// The local goal g^l from `p`: the farthest point of the shortest path within arc length
    /// `lookahead` that is in line of sight from `p`. `scratch` is reused between calls.
    pub fn local_goal(&self, p: Vec2, lookahead: f64, scratch: &mut Vec<Vec2>) -> Vec2 {
        scratch.clear();
        self.path_from(p, lookahead, scratch);
        for &q in scratch.iter().skip(1).rev() {
            if self.grid.line_of_sight(p, q) {
                return q;
            }
        }
        scratch.get(1).copied().unwrap_or(self.goal)
    }
}

/// Pushes `point` onto a path whose arc length so far is `length`; if that would pass
/// `max_length`, pushes the point at exactly `max_length` instead and returns false.
fn push_cut(out: &mut Vec<Vec2>, point: Vec2, max_length: f64, length: &mut f64) -> bool {
    let last = *out.last().unwrap_or(&point);
    let seg = (point - last).norm();
    if *length + seg >= max_length {
        let t = if seg > 0.0 { (max_length - *length) / seg } else { 0.0 };
        out.push(last + (point - last) * t.clamp(0.0, 1.0));
        *length = max_length;
        return false;
    }
    *length += seg;
    out.push(point);
    true
}

/// Shortens a grid path to the waypoints a walker would use: from each kept point, the
/// farthest later point still in line of sight.
pub fn smooth_path(grid: &OccupancyGrid, points: &[Vec2]) -> Vec<Vec2> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 1 < points.len() {
        let mut j = points.len() - 1;
        while j > i + 1 && !grid.line_of_sight(points[i], points[j]) {
            j -= 1;
        }
        out.push(points[j]);
        i = j;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacles::Polygon;
    use proptest::prelude::*;

    /// A grid with the given occupied cells, built directly (no rasterising).
    fn grid_from(width: usize, height: usize, occupied: Vec<bool>) -> OccupancyGrid {
        OccupancyGrid { origin: Vec2::zeros(), resolution: 1.0, width, height, occupied }
    }

    /// Textbook Dijkstra over an explicit adjacency scan, independent of the heap code above:
    /// repeatedly settles the unsettled cell with the smallest tentative distance.
    fn plain_dijkstra(grid: &OccupancyGrid, start: Cell) -> Vec<f64> {
        let n = grid.width * grid.height;
        let mut dist = vec![f64::INFINITY; n];
        let mut done = vec![false; n];
        dist[start.1 * grid.width + start.0] = 0.0;
        loop {
            let mut best = None;
            for i in 0..n {
                if !done[i] && dist[i].is_finite() && best.is_none_or(|b: usize| dist[i] < dist[b]) {
                    best = Some(i);
                }
            }
            let Some(i) = best else { break };
            done[i] = true;
            let cell = (i % grid.width, i / grid.width);
            for dc in -1i64..=1 {
                for dr in -1i64..=1 {
                    if dc == 0 && dr == 0 {
                        continue;
                    }
                    let (c, r) = (cell.0 as i64 + dc, cell.1 as i64 + dr);
                    if !grid.in_map(c, r) || grid.is_occupied((c as usize, r as usize)) {
                        continue;
                    }
                    let diagonal = dc != 0 && dr != 0;
                    if diagonal && (grid.is_occupied((c as usize, cell.1)) || grid.is_occupied((cell.0, r as usize))) {
                        continue;
                    }
                    let j = r as usize * grid.width + c as usize;
                    let nd = dist[i] + if diagonal { SQRT2 } else { 1.0 };
                    if nd < dist[j] {
                        dist[j] = nd;
                    }
                }
            }
        }
        dist
    }

    fn random_grid() -> impl Strategy<Value = (usize, usize, Vec<bool>, usize, usize)> {
        (3usize..14, 3usize..14).prop_flat_map(|(w, h)| {
            (Just(w), Just(h), proptest::collection::vec(proptest::bool::weighted(0.3), w * h), 0..w * h, 0..w * h)
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        #[test]
        fn astar_is_optimal_and_the_field_agrees((w, h, mut occ, s, g) in random_grid()) {
            occ[s] = false;
            occ[g] = false;
            let grid = grid_from(w, h, occ);
            let start = (s % w, s / w);
            let goal = (g % w, g / w);
            let reference = plain_dijkstra(&grid, start);
            let expected = reference[g];
            match astar(&grid, start, goal) {
                None => prop_assert!(expected.is_infinite()),
                Some(path) => {
                    prop_assert!((path.length - expected).abs() < 1e-9, "A* {} vs Dijkstra {}", path.length, expected);
                    // The path is connected, starts and ends right, and its length adds up.
                    prop_assert_eq!(path.cells[0], start);
                    prop_assert_eq!(*path.cells.last().unwrap(), goal);
                    let sum: f64 = path.cells.windows(2).map(|p| octile(p[0], p[1])).sum();
                    prop_assert!((sum - path.length).abs() < 1e-9);
                }
            }
            // The goal-rooted field holds the A* length of every cell (paths are symmetric).
            let field = DistanceField::new(grid.clone(), grid.center(start)).unwrap();
            let from_goal = plain_dijkstra(&grid, start);
            for (i, expected) in from_goal.iter().enumerate() {
                let f = field.cell_distance((i % w, i / w));
                prop_assert!((f - expected).abs() < 1e-9 || (f.is_infinite() && expected.is_infinite()));
            }
        }
    }

    fn walled_field() -> DistanceField {
        let wall = Polygon::from_segment(Vec2::new(-1.5, 2.5), Vec2::new(1.5, 2.5), 0.2).unwrap();
        let obstacles = ObstacleSet::new(vec![wall]);
        let grid = OccupancyGrid::new(Vec2::new(-6.0, -7.0), Vec2::new(6.0, 7.0), 0.1, &obstacles, 0.3);
        DistanceField::new(grid, Vec2::new(0.0, 4.0)).unwrap()
    }

    #[test]
    fn inflation_covers_the_wall_by_the_radius() {
        let field = walled_field();
        let grid = field.grid();
        assert!(grid.is_occupied(grid.cell_of(Vec2::new(0.0, 2.5)).unwrap()));
        assert!(grid.is_occupied(grid.cell_of(Vec2::new(0.0, 2.25)).unwrap()));
        assert!(!grid.is_occupied(grid.cell_of(Vec2::new(0.0, 2.1)).unwrap()));
        assert!(grid.is_occupied(grid.cell_of(Vec2::new(1.7, 2.5)).unwrap()));
        assert!(!grid.is_occupied(grid.cell_of(Vec2::new(1.9, 2.5)).unwrap()));
    }

    #[test]
    fn distance_agrees_with_astar_within_one_cell() {
        let field = walled_field();
        let grid = field.grid();
        for p in [Vec2::new(0.0, -4.0), Vec2::new(0.03, 1.0), Vec2::new(-3.0, 5.0), Vec2::new(4.0, -6.0)] {
            let path = astar(grid, grid.cell_of(p).unwrap(), field.goal_cell()).unwrap();
            let d = field.distance(p);
            assert!((d - path.length).abs() <= grid.resolution * 1.01, "{p:?}: field {d} vs A* {}", path.length);
        }
        // In free space, close to the goal, d_g is the straight-line distance.
        assert!((field.distance(Vec2::new(0.0, 4.0))).abs() < 1e-9);
        assert!((field.distance(Vec2::new(0.3, 4.0)) - 0.3).abs() < 0.02);
    }

    #[test]
    fn local_goal_lies_on_the_path_at_the_lookahead() {
        let field = walled_field();
        let mut scratch = Vec::new();
        // Straight run in free space, far from the wall: 2.5 m ahead, on the line to the goal.
        let p = Vec2::new(-4.0, -5.0);
        let g = field.local_goal(p, 2.5, &mut scratch);
        assert!((g - p).norm() <= 2.5 + 1e-9);
        assert!((g - p).norm() >= 2.5 * 0.9, "{}", (g - p).norm());
        let mut path = Vec::new();
        field.path_from(p, 2.5, &mut path);
        let on_path = path.windows(2).any(|s| crate::geometry::point_segment_distance(g, s[0], s[1]) < 1e-9);
        assert!(on_path, "local goal {g:?} is on the path");
        // Just below the wall's middle, the path turns around the end: the local goal is in
        // view and off the wall, and the remaining path from it is shorter.
        let p = Vec2::new(0.0, 1.8);
        let g = field.local_goal(p, 2.5, &mut scratch);
        assert!(field.grid().line_of_sight(p, g));
        assert!(field.distance(g) < field.distance(p) - 1.0);
        // Near the goal the local goal is the goal itself.
        let g = field.local_goal(Vec2::new(0.5, 4.5), 2.5, &mut scratch);
        assert!((g - Vec2::new(0.0, 4.0)).norm() < 1e-9);
    }

    #[test]
    fn line_of_sight_is_blocked_by_the_wall() {
        let field = walled_field();
        let grid = field.grid();
        assert!(!grid.line_of_sight(Vec2::new(0.0, 1.0), Vec2::new(0.0, 4.0)));
        assert!(grid.line_of_sight(Vec2::new(-3.0, 1.0), Vec2::new(-3.0, 4.0)));
        assert!(!grid.line_of_sight(Vec2::new(0.0, 0.0), Vec2::new(100.0, 0.0)), "off the map");
    }
}
