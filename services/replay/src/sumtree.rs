//! A sum tree over slot priorities: O(log n) update and proportional lookup, for prioritized
//! replay (Schaul et al. 2016, proportional variant).

/// Complete binary tree in an array: leaves at `[leaves, 2·leaves)`, each inner node the sum
/// of its children, the root at 1.
pub struct SumTree {
    leaves: usize,
    nodes: Vec<f64>,
}

impl SumTree {
    /// A tree of `capacity` slots, all of priority 0.
    pub fn new(capacity: usize) -> Self {
        let leaves = capacity.max(1).next_power_of_two();
        Self { leaves, nodes: vec![0.0; 2 * leaves] }
    }

    /// Sum of all priorities.
    pub fn total(&self) -> f64 {
        self.nodes[1]
    }

    /// Priority of `slot` (0 outside the tree).
    pub fn get(&self, slot: usize) -> f64 {
        self.nodes.get(self.leaves + slot).copied().unwrap_or(0.0)
    }

    /// Sets the priority of `slot` (ignored outside the tree; negatives and NaN count as 0).
    pub fn set(&mut self, slot: usize, priority: f64) {
        if slot >= self.leaves {
            return;
        }
        let mut i = self.leaves + slot;
        self.nodes[i] = if priority > 0.0 { priority } else { 0.0 };
        while i > 1 {
            i /= 2;
            self.nodes[i] = self.nodes[2 * i] + self.nodes[2 * i + 1];
        }
    }

    /// The slot whose cumulative priority range holds `mass` (clamped into [0, total)); never a
    /// slot of priority 0 unless every slot is 0.
    pub fn find(&self, mass: f64) -> usize {
        let mut mass = mass.clamp(0.0, self.total());
        let mut i = 1;
        while i < self.leaves {
            let left = self.nodes[2 * i];
            // Go right when the mass is past the left subtree, or the left holds nothing.
            if (mass >= left && self.nodes[2 * i + 1] > 0.0) || left <= 0.0 {
                mass -= left;
                i = 2 * i + 1;
            } else {
                i *= 2;
            }
        }
        i - self.leaves
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_and_lookups_follow_the_priorities() {
        let mut t = SumTree::new(5);
        for (slot, p) in [(0, 1.0), (1, 0.0), (2, 3.0), (3, 2.0), (4, 4.0)] {
            t.set(slot, p);
        }
        assert_eq!(t.total(), 10.0);
        assert_eq!(t.find(0.0), 0);
        assert_eq!(t.find(0.999), 0);
        assert_eq!(t.find(1.0), 2, "slot 1 has priority 0 and is skipped");
        assert_eq!(t.find(3.999), 2);
        assert_eq!(t.find(4.0), 3);
        assert_eq!(t.find(6.0), 4);
        assert_eq!(t.find(10.0), 4, "the total itself lands in the last nonzero slot");
        assert_eq!(t.find(-5.0), 0);
        t.set(4, 0.0);
        assert_eq!(t.total(), 6.0);
        assert_eq!(t.find(5.999), 3);
        assert_eq!(t.find(6.0), 3);
    }

    #[test]
    fn out_of_range_and_bad_priorities_are_harmless() {
        let mut t = SumTree::new(3);
        t.set(99, 5.0);
        t.set(0, f64::NAN);
        t.set(1, -1.0);
        t.set(2, 2.0);
        assert_eq!(t.total(), 2.0);
        assert_eq!(t.get(99), 0.0);
        assert_eq!(t.find(f64::NAN), 2);
    }
}
