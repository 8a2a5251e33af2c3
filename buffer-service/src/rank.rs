//! The order of Appendix E's imitation phase: highest total reward first, then fewest steps.

use protocol::Embedding;
use std::cmp::Ordering;
use std::collections::BTreeMap;

/// Sort key of an entry: return descending, length ascending, then the embedding so that
/// ties are broken the same way in every run.
#[derive(Debug, Clone, Copy)]
pub struct RankKey {
    ret: f64,
    length: u32,
    embedding: Embedding,
}

impl RankKey {
    pub fn new(ret: f64, length: u32, embedding: Embedding) -> Self {
        Self {
            ret,
            length,
            embedding,
        }
    }
}

impl Ord for RankKey {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .ret
            .total_cmp(&self.ret)
            .then(self.length.cmp(&other.length))
            .then(self.embedding.cmp(&other.embedding))
    }
}

impl PartialOrd for RankKey {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl PartialEq for RankKey {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for RankKey {}

/// All entries in rank order, kept up to date as entries improve: O(log N) per change.
#[derive(Debug, Default)]
pub struct Ranking {
    order: BTreeMap<RankKey, usize>,
}

impl Ranking {
    pub fn insert(&mut self, key: RankKey, entry: usize) {
        self.order.insert(key, entry);
    }

    pub fn remove(&mut self, key: &RankKey) {
        self.order.remove(key);
    }

    pub fn best(&self) -> Option<usize> {
        self.order.values().next().copied()
    }

    /// Entry indices from the best down.
    pub fn iter(&self) -> impl Iterator<Item = usize> + '_ {
        self.order.values().copied()
    }

    /// How many of the best `k` entries return at least `floor`.
    pub fn count_at_least(&self, k: usize, floor: f64) -> usize {
        self.order
            .keys()
            .take(k)
            .take_while(|key| key.ret >= floor)
            .count()
    }

    /// How many entries the top `fraction` holds: ⌊fraction · N⌋, at least one.
    pub fn top_count(&self, fraction: f64) -> usize {
        ((self.order.len() as f64 * fraction).floor() as usize).clamp(1, self.order.len().max(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_by_return_then_length() {
        let e = |v| Embedding::new(&[v]).unwrap();
        let mut r = Ranking::default();
        r.insert(RankKey::new(5.0, 10, e(0)), 0);
        r.insert(RankKey::new(8.0, 30, e(1)), 1);
        r.insert(RankKey::new(8.0, 20, e(2)), 2);
        r.insert(RankKey::new(-1.0, 1, e(3)), 3);
        assert_eq!(r.iter().collect::<Vec<_>>(), vec![2, 1, 0, 3]);
        assert_eq!(r.best(), Some(2));
        assert_eq!(r.top_count(0.01), 1);
        assert_eq!(r.count_at_least(4, 8.0), 2);
        assert_eq!(r.count_at_least(4, 5.0), 3);
        assert_eq!(r.count_at_least(1, 8.0), 1);
        r.remove(&RankKey::new(8.0, 20, e(2)));
        assert_eq!(r.best(), Some(1));
    }
}
