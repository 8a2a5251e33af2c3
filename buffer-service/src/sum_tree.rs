//! A sum tree: per-leaf weights with O(log N) update and O(log N) sampling in proportion to
//! weight, so Alg. 3's 1/sqrt(n) draw never scans the buffer.

/// Binary tree over `capacity` leaves (a power of two) stored as an array; node `i` has
/// children `2i` and `2i + 1`, leaves start at `capacity`.
#[derive(Debug, Clone, Default)]
pub struct SumTree {
    nodes: Vec<f64>,
    capacity: usize,
    len: usize,
}

impl SumTree {
    pub fn new() -> Self {
        Self::default()
    }

    /// Leaves in use.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sum of all weights.
    pub fn total(&self) -> f64 {
        if self.capacity == 0 {
            0.0
        } else {
            self.nodes[1]
        }
    }

    pub fn weight(&self, leaf: usize) -> f64 {
        self.nodes[self.capacity + leaf]
    }

    /// Appends a leaf with `weight`; returns its index.
    pub fn push(&mut self, weight: f64) -> usize {
        if self.len == self.capacity {
            self.grow();
        }
        let leaf = self.len;
        self.len += 1;
        self.set(leaf, weight);
        leaf
    }

    /// Sets a leaf's weight. Parents are recomputed from their children rather than
    /// adjusted by the difference, so rounding errors never accumulate.
    pub fn set(&mut self, leaf: usize, weight: f64) {
        debug_assert!(leaf < self.len && weight >= 0.0);
        let mut i = self.capacity + leaf;
        self.nodes[i] = weight;
        while i > 1 {
            i /= 2;
            self.nodes[i] = self.nodes[2 * i] + self.nodes[2 * i + 1];
        }
    }

    /// The leaf where the running sum of weights passes `u · total` (`u` in [0, 1)).
    pub fn sample(&self, u: f64) -> Option<usize> {
        if self.len == 0 || self.total() <= 0.0 {
            return None;
        }
        let mut target = u * self.total();
        let mut i = 1;
        while i < self.capacity {
            let left = self.nodes[2 * i];
            if target < left {
                i *= 2;
            } else if self.nodes[2 * i + 1] <= 0.0 {
                // Only rounding gets here (target ≥ this node's sum): stay inside `left`.
                target = left * (1.0 - f64::EPSILON);
                i *= 2;
            } else {
                target -= left;
                i = 2 * i + 1;
            }
        }
        Some(i - self.capacity)
    }

    fn grow(&mut self) {
        let capacity = (self.capacity * 2).max(16);
        let mut nodes = vec![0.0; 2 * capacity];
        nodes[capacity..capacity + self.len]
            .copy_from_slice(&self.nodes[self.capacity..self.capacity + self.len]);
        for i in (1..capacity).rev() {
            nodes[i] = nodes[2 * i] + nodes[2 * i + 1];
        }
        self.nodes = nodes;
        self.capacity = capacity;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn samples_by_running_sum() {
        let mut tree = SumTree::new();
        for w in [1.0, 0.0, 3.0] {
            tree.push(w);
        }
        assert_eq!(tree.total(), 4.0);
        assert_eq!(tree.sample(0.0), Some(0));
        assert_eq!(tree.sample(0.2), Some(0));
        assert_eq!(tree.sample(0.25), Some(2));
        assert_eq!(tree.sample(0.999), Some(2));
        tree.set(0, 0.0);
        assert_eq!(tree.sample(0.0), Some(2));
    }

    proptest! {
        #[test]
        fn total_is_sum_after_updates(weights in proptest::collection::vec(0.0f64..10.0, 1..200),
                                      updates in proptest::collection::vec((0usize..200, 0.0f64..10.0), 0..100)) {
            let mut tree = SumTree::new();
            let mut plain = weights.clone();
            for &w in &weights { tree.push(w); }
            for (i, w) in updates {
                let i = i % plain.len();
                plain[i] = w;
                tree.set(i, w);
            }
            let sum: f64 = plain.iter().sum();
            prop_assert!((tree.total() - sum).abs() < 1e-9 * sum.max(1.0));
            // Every sampled leaf has positive weight.
            for k in 0..50 {
                if let Some(leaf) = tree.sample(k as f64 / 50.0) {
                    prop_assert!(plain[leaf] > 0.0);
                }
            }
        }
    }
}
