//! The count-based exploration bonus of the EXP variants (§4.2 PPO+EXP, §4.4 DTSIL+EXP).

use protocol::{Embedding, RolloutSegment};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// N(e): how often the learner has seen each embedding in the segments it trained on, over
/// the whole run (checkpointed, so a resumed run keeps counting; ordered, so the checkpoint
/// bytes are the same for the same run).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VisitCounts {
    counts: BTreeMap<Embedding, u64>,
}

impl VisitCounts {
    /// r_t^+ = 1/sqrt(N(e_t)), added to each step's reward: the steps are counted in segment
    /// order, each with the visits before it and itself, so the first visit earns 1 and the
    /// bonus falls as an embedding grows familiar. Returns the sum of the bonuses added.
    pub fn add_bonus(&mut self, segment: &mut RolloutSegment) -> f64 {
        let mut total = 0.0;
        for (reward, e) in segment.rewards.iter_mut().zip(&segment.embeddings) {
            let n = self.counts.entry(*e).or_insert(0);
            *n += 1;
            let bonus = 1.0 / (*n as f32).sqrt();
            *reward += bonus;
            total += f64::from(bonus);
        }
        total
    }

    /// N(e), 0 for an embedding never seen.
    pub fn get(&self, e: &Embedding) -> u64 {
        self.counts.get(e).copied().unwrap_or(0)
    }

    /// Distinct embeddings counted.
    pub fn len(&self) -> usize {
        self.counts.len()
    }

    pub fn is_empty(&self) -> bool {
        self.counts.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(x: i32) -> Embedding {
        Embedding::new(&[x, 0, 0]).unwrap()
    }

    fn segment(xs: &[i32], rewards: &[f32]) -> RolloutSegment {
        RolloutSegment {
            embeddings: xs.iter().map(|&x| e(x)).collect(),
            rewards: rewards.to_vec(),
            actions: vec![protocol::Action::Discrete(0); xs.len()],
            ..RolloutSegment::default()
        }
    }

    #[test]
    fn the_bonus_is_one_over_the_root_of_the_visits_so_far() {
        let mut counts = VisitCounts::default();
        let mut first = segment(&[1, 1, 2, 1], &[0.0, 2.0, 0.0, 0.0]);
        let total = counts.add_bonus(&mut first);
        let expected = [1.0, 2.0 + 1.0 / 2f32.sqrt(), 1.0, 1.0 / 3f32.sqrt()];
        for (got, want) in first.rewards.iter().zip(expected) {
            assert!((got - want).abs() < 1e-6, "{:?}", first.rewards);
        }
        // The first visits of 1 and 2 earn 1 each, then 1/sqrt(2) and 1/sqrt(3) for 1.
        let sum = 2.0 + 1.0 / 2f64.sqrt() + 1.0 / 3f64.sqrt();
        assert!((total - sum).abs() < 1e-5, "{total} vs {sum}");
        // Counts carry over to later segments: the fourth visit of 1 earns 1/sqrt(4).
        let mut second = segment(&[1, 3], &[0.0, 0.0]);
        counts.add_bonus(&mut second);
        assert!((second.rewards[0] - 0.5).abs() < 1e-6);
        assert_eq!(second.rewards[1], 1.0);
        assert_eq!(
            (counts.get(&e(1)), counts.get(&e(2)), counts.get(&e(9))),
            (4, 1, 0)
        );
        assert_eq!(counts.len(), 3);
    }

    #[test]
    fn counts_survive_a_checkpoint_round_trip() {
        let mut counts = VisitCounts::default();
        counts.add_bonus(&mut segment(&[4, 4, 7], &[0.0; 3]));
        let bytes = postcard::to_stdvec(&counts).unwrap();
        let back: VisitCounts = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back, counts);
    }
}
