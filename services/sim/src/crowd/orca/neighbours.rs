//! The neighbour search of ORCA: RVO2's `computeNeighbors` (the nearest agents, found by a sort
//! of all candidates rather than RVO2's kd-tree, with the same result) and
//! `computeObstacleNeighbors` (the obstacle edges in range, nearest first). Apart from the
//! planning because its speed comes from keeping each agent's order between plans, which the
//! planning need not know about.

use super::{left_of, Orca};
use crate::geometry::Vec2;

/// An agent's candidate neighbours (indices `0..total` but `skip`) in their order by distance
/// at its last plan.
#[derive(Debug, Clone, Default)]
pub(super) struct KeptOrder {
    total: usize,
    skip: Option<usize>,
    order: Vec<u32>,
}

impl Orca {
    /// RVO2's `computeObstacleNeighbors`: the obstacle edges within `range` of `pos` whose outer
    /// side faces it, nearest first, into `self.obst_nb`.
    pub(super) fn obstacle_neighbours(&mut self, pos: Vec2, range: f64) {
        self.obst_nb.clear();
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
    pub(super) fn nearest(&mut self, pos: Vec2, skip: Option<usize>, slot: Option<usize>) -> usize {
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

#[cfg(test)]
mod tests {
    use super::super::OrcaParams;
    use super::*;
    use crate::obstacles::ObstacleSet;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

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
}
