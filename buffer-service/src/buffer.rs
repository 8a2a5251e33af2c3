//! The trajectory buffer D = {(e, τ, n)} of §3.2 and its update rule (Alg. 2).
//!
//! Each accepted episode is stored once; an entry's trajectory τ is a prefix of one stored
//! episode, so memory grows with the distinct episodes still referenced, not with
//! entries × trajectory length. An episode no entry points at any more is freed. Beside
//! Alg. 2's entries the buffer keeps, per start e_0, the best trajectory of the episodes
//! that started there: the demonstration an agent that starts there imitates.

mod state;

pub use state::{
    BufferState, Entry, EpisodeKey, RECENT_EPISODES, StateError, StoredEpisode, StoredPrefix,
};

use crate::rank::Ranking;
use crate::sum_tree::SumTree;
use protocol::{Best, DEMO_ACTOR, Embedding, EntryDetail, Episode, PackedFrames, Step};
use std::collections::HashMap;

/// The buffer with its indexes: embedding → entry, the 1/sqrt(n) sum tree, the ranking.
#[derive(Debug, Default)]
pub struct TrajectoryBuffer {
    state: BufferState,
    index: HashMap<Embedding, usize>,
    weights: SumTree,
    ranking: Ranking,
    total_visits: u64,
    bytes_held: u64,
}

/// Means over the most recent episodes, as the statistics report them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecentMeans {
    pub ret: f64,
    pub imitation_success: f64,
}

/// e_0 … e_|τ| of the path that starts at `start` and takes `steps`.
pub fn path_embeddings(start: Embedding, steps: &[Step]) -> Vec<Embedding> {
    std::iter::once(start)
        .chain(steps.iter().map(|s| s.embedding))
        .collect()
}

/// Alg. 3's exploration weight of an entry visited n times.
fn exploration_weight(n: u64) -> f64 {
    1.0 / (n as f64).sqrt()
}

impl TrajectoryBuffer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Rebuilds the indexes of a restored state.
    pub fn from_state(state: BufferState) -> Self {
        let mut buffer = Self {
            state,
            ..Self::default()
        };
        for (i, entry) in buffer.state.entries.iter().enumerate() {
            buffer.index.insert(entry.embedding, i);
            buffer.weights.push(exploration_weight(entry.n));
            buffer.ranking.insert(entry.rank_key(), i);
            buffer.total_visits += entry.n;
        }
        buffer.bytes_held = buffer
            .state
            .episodes
            .values()
            .map(StoredEpisode::bytes)
            .sum();
        buffer
    }

    pub fn state(&self) -> &BufferState {
        &self.state
    }

    /// Alg. 2: UpdateBuffer. For every step t ≥ 1 of the episode, the prefix τ_≤t reaching
    /// e_t becomes e_t's trajectory if e_t is new, or if it has a higher return than the
    /// stored one, or the same return in fewer steps; n(e_t) += 1 on every visit.
    /// e_0 is not stored (it is the start, reached by no action), only counted in N(e).
    /// The episode's best prefix, by the same order, becomes its start's best trajectory
    /// where it is better than the one held.
    pub fn update(&mut self, episode: &Episode) {
        self.update_with_frames(episode, None);
    }

    /// [`TrajectoryBuffer::update`] keeping `frames` (o_t before each step; the caller has
    /// checked that they fit the episode) with the stored part of the episode.
    pub fn update_with_frames(&mut self, episode: &Episode, frames: Option<PackedFrames>) {
        let key = self.state.episodes_ingested;
        *self.state.start_visits.entry(episode.start).or_default() += 1;
        self.state
            .embedding_dim
            .get_or_insert(episode.start.dim() as u32);

        let mut ret = 0.0f64;
        let mut refs = 0u32;
        let mut used_steps = 0usize;
        let mut touched = Vec::new();
        let mut best_prefix: Option<StoredPrefix> = None;
        for (t, step) in episode.steps.iter().enumerate() {
            ret += step.reward as f64;
            let length = t as u32 + 1;
            let prefix = StoredPrefix {
                episode: key,
                length,
                ret,
            };
            if best_prefix.is_none_or(|best| prefix.is_better_than(&best)) {
                best_prefix = Some(prefix);
            }
            let i = match self.index.get(&step.embedding) {
                Some(&i) => {
                    let old = self.state.entries[i];
                    if prefix.is_better_than(&old.trajectory()) {
                        if old.episode == key {
                            refs -= 1;
                        } else {
                            self.release(old.episode);
                        }
                        self.ranking.remove(&old.rank_key());
                        let entry = &mut self.state.entries[i];
                        entry.episode = key;
                        entry.length = length;
                        entry.ret = ret;
                        self.ranking.insert(entry.rank_key(), i);
                        refs += 1;
                        used_steps = used_steps.max(length as usize);
                    }
                    self.state.entries[i].n += 1;
                    i
                }
                None => {
                    let entry = Entry {
                        embedding: step.embedding,
                        episode: key,
                        length,
                        ret,
                        n: 1,
                    };
                    let i = self.state.entries.len();
                    self.state.entries.push(entry);
                    self.index.insert(step.embedding, i);
                    self.weights.push(exploration_weight(1));
                    self.ranking.insert(entry.rank_key(), i);
                    refs += 1;
                    used_steps = used_steps.max(length as usize);
                    i
                }
            };
            touched.push(i);
        }
        if let Some(prefix) = best_prefix {
            let held = self.state.from_start.get(&episode.start).copied();
            if held.is_none_or(|held| prefix.is_better_than(&held)) {
                if let Some(held) = held {
                    self.release(held.episode);
                }
                self.state.from_start.insert(episode.start, prefix);
                refs += 1;
                used_steps = used_steps.max(prefix.length as usize);
            }
        }
        self.total_visits += episode.steps.len() as u64;
        // One sum-tree update per distinct entry, however often the episode revisited it.
        touched.sort_unstable();
        touched.dedup();
        for i in touched {
            self.weights
                .set(i, exploration_weight(self.state.entries[i].n));
        }
        if refs > 0 {
            let stored = StoredEpisode {
                start: episode.start,
                steps: episode.steps[..used_steps].to_vec(),
                refs,
                frames: frames.map(|mut f| {
                    f.truncate(used_steps);
                    f
                }),
            };
            self.bytes_held += stored.bytes();
            self.state.episodes.insert(key, stored);
        }

        self.state.episodes_ingested += 1;
        self.state.steps_ingested += episode.steps.len() as u64;
        // The user's demonstrations (`dtsil-run --demos`) are not the policy's episodes: its
        // average return and imitation success are measured without them.
        if episode.header.actor == DEMO_ACTOR {
            return;
        }
        if self.state.recent.len() == RECENT_EPISODES {
            self.state.recent.pop_front();
        }
        self.state
            .recent
            .push_back((ret, episode.header.imitation_success));
    }

    fn release(&mut self, key: EpisodeKey) {
        let stored = self
            .state
            .episodes
            .get_mut(&key)
            .expect("an entry or a start points at a stored episode");
        stored.refs -= 1;
        if stored.refs == 0 {
            let bytes = stored.bytes();
            self.state.episodes.remove(&key);
            self.bytes_held -= bytes;
        }
    }

    pub fn len(&self) -> usize {
        self.state.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.state.entries.is_empty()
    }

    pub fn entries(&self) -> &[Entry] {
        &self.state.entries
    }

    pub fn entry_index(&self, embedding: &Embedding) -> Option<usize> {
        self.index.get(embedding).copied()
    }

    /// The trajectory τ of entry `i`: its start and its steps.
    pub fn trajectory(&self, i: usize) -> (Embedding, &[Step]) {
        self.prefix(&self.state.entries[i].trajectory())
    }

    /// A held trajectory's start and steps.
    pub fn prefix(&self, prefix: &StoredPrefix) -> (Embedding, &[Step]) {
        let stored = &self.state.episodes[&prefix.episode];
        (stored.start, &stored.steps[..prefix.length as usize])
    }

    /// o_t before each step of a held trajectory's episode, when its frames came with it.
    pub fn prefix_frames(&self, prefix: &StoredPrefix) -> Option<&PackedFrames> {
        self.state.episodes[&prefix.episode].frames.as_ref()
    }

    /// e_0 … e_|τ| of a held trajectory.
    pub fn prefix_embeddings(&self, prefix: &StoredPrefix) -> Vec<Embedding> {
        let (start, steps) = self.prefix(prefix);
        path_embeddings(start, steps)
    }

    /// e_0 … e_|τ| of entry `i`'s trajectory.
    pub fn trajectory_embeddings(&self, i: usize) -> Vec<Embedding> {
        self.prefix_embeddings(&self.state.entries[i].trajectory())
    }

    /// The best trajectory of the episodes that started at `start`.
    pub fn best_from_start(&self, start: &Embedding) -> Option<StoredPrefix> {
        self.state.from_start.get(start).copied()
    }

    /// The starts with a best trajectory, in embedding order, each with N(e_0), how many
    /// episodes started there.
    pub fn starts(&self) -> impl Iterator<Item = (&Embedding, u64)> + '_ {
        self.state.from_start.keys().map(|start| {
            let visits = self.state.start_visits.get(start).copied().unwrap_or(0);
            (start, visits)
        })
    }

    pub fn detail(&self, embedding: &Embedding) -> Option<EntryDetail> {
        let i = self.entry_index(embedding)?;
        let (start, steps) = self.trajectory(i);
        let entry = &self.state.entries[i];
        Some(EntryDetail {
            embedding: entry.embedding,
            n: entry.n,
            length: entry.length,
            ret: entry.ret,
            start,
            steps: steps.to_vec(),
        })
    }

    /// N(e): how often e was visited in all episodes, e_0 included.
    pub fn visit_count(&self, embedding: &Embedding) -> u64 {
        let stored = self
            .entry_index(embedding)
            .map_or(0, |i| self.state.entries[i].n);
        stored + self.state.start_visits.get(embedding).copied().unwrap_or(0)
    }

    pub fn weights(&self) -> &SumTree {
        &self.weights
    }

    pub fn ranking(&self) -> &Ranking {
        &self.ranking
    }

    pub fn best(&self) -> Option<Best> {
        let i = self.ranking.best()?;
        let e = &self.state.entries[i];
        Some(Best {
            embedding: e.embedding,
            ret: e.ret,
            length: e.length,
        })
    }

    pub fn total_visits(&self) -> u64 {
        self.total_visits
    }

    pub fn bytes_held(&self) -> u64 {
        self.bytes_held
    }

    pub fn episodes_held(&self) -> usize {
        self.state.episodes.len()
    }

    pub fn episodes_ingested(&self) -> u64 {
        self.state.episodes_ingested
    }

    pub fn steps_ingested(&self) -> u64 {
        self.state.steps_ingested
    }

    pub fn embedding_dim(&self) -> Option<usize> {
        self.state.embedding_dim.map(|d| d as usize)
    }

    /// Means over the last [`RECENT_EPISODES`] episodes; `None` before the first.
    pub fn recent_means(&self) -> Option<RecentMeans> {
        let recent = &self.state.recent;
        if recent.is_empty() {
            return None;
        }
        let n = recent.len() as f64;
        Some(RecentMeans {
            ret: recent.iter().map(|r| r.0).sum::<f64>() / n,
            imitation_success: recent.iter().map(|r| r.1 as f64).sum::<f64>() / n,
        })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;
    use protocol::{Action, EpisodeHeader};

    pub fn emb(v: &[i32]) -> Embedding {
        Embedding::new(v).unwrap()
    }

    /// An episode over 1-D positions from `start`, with the given (position, reward) steps.
    pub fn episode(start: i32, steps: &[(i32, f32)]) -> Episode {
        Episode {
            header: EpisodeHeader::default(),
            start: emb(&[start]),
            steps: steps
                .iter()
                .map(|&(x, r)| Step {
                    action: Action::Discrete(0),
                    reward: r,
                    embedding: emb(&[x]),
                })
                .collect(),
        }
    }

    #[test]
    fn keeps_the_better_prefix_and_counts_visits() {
        let mut b = TrajectoryBuffer::new();
        b.update(&episode(0, &[(1, 0.0), (2, 0.0), (3, 1.0)]));
        b.update(&episode(0, &[(2, 0.0), (3, 0.0)]));
        let e3 = b.entry_index(&emb(&[3])).unwrap();
        // Same return would prefer fewer steps, but the first trajectory's return is higher.
        assert_eq!(b.entries()[e3].ret, 1.0);
        assert_eq!(b.entries()[e3].length, 3);
        assert_eq!(b.entries()[e3].n, 2);
        // e = 2: equal return (0) in 1 step instead of 2 replaces.
        let e2 = b.entry_index(&emb(&[2])).unwrap();
        assert_eq!(b.entries()[e2].length, 1);
        assert_eq!(b.trajectory_embeddings(e2), vec![emb(&[0]), emb(&[2])]);
        // The start is not stored, but counted in N(e).
        assert!(b.entry_index(&emb(&[0])).is_none());
        assert_eq!(b.visit_count(&emb(&[0])), 2);
        assert_eq!(b.total_visits(), 5);
        assert_eq!(b.episodes_held(), 2);
    }

    #[test]
    fn the_users_demonstrations_are_kept_but_not_averaged_as_the_policys() {
        let mut b = TrajectoryBuffer::new();
        let mut demo = episode(0, &[(1, 0.0), (2, 400.0)]);
        demo.header.actor = DEMO_ACTOR;
        b.update(&demo);
        assert!(b.recent_means().is_none());
        assert_eq!(b.best().unwrap().ret, 400.0);
        b.update(&episode(0, &[(1, 0.0)]));
        let recent = b.recent_means().unwrap();
        assert_eq!(recent.ret, 0.0);
        assert_eq!(b.episodes_ingested(), 2);
    }

    #[test]
    fn frees_episodes_nobody_points_at() {
        let mut b = TrajectoryBuffer::new();
        b.update(&episode(0, &[(1, 0.0), (2, 0.0)]));
        b.update(&episode(0, &[(1, 1.0), (2, 0.0)]));
        assert_eq!(b.episodes_held(), 1);
        assert_eq!(
            b.bytes_held(),
            b.state()
                .episodes
                .values()
                .map(StoredEpisode::bytes)
                .sum::<u64>()
        );
    }

    #[test]
    fn cuts_stored_episodes_after_the_last_used_step() {
        let mut b = TrajectoryBuffer::new();
        b.update(&episode(0, &[(1, 0.0), (2, 0.0), (3, 0.0)]));
        b.update(&episode(0, &[(3, 0.0), (1, 0.0), (2, 0.0), (9, 0.0)]));
        // The second episode improves e=3 (step 1) and adds e=9 (step 4).
        assert_eq!(b.state().episodes[&1].steps.len(), 4);
        b.update(&episode(0, &[(5, 0.0), (6, 0.0), (7, 0.0), (3, 5.0)]));
        assert_eq!(b.state().episodes[&2].steps.len(), 4);
    }

    #[test]
    fn restores_from_state() {
        let mut b = TrajectoryBuffer::new();
        b.update(&episode(0, &[(1, 0.0), (2, 3.0)]));
        b.update(&episode(0, &[(2, 0.0), (1, 0.0)]));
        let restored = TrajectoryBuffer::from_state(b.state().clone());
        assert_eq!(restored.total_visits(), b.total_visits());
        assert_eq!(restored.best(), b.best());
        assert_eq!(restored.bytes_held(), b.bytes_held());
        assert_eq!(restored.weights().total(), b.weights().total());
    }

    /// Brute force: the best (return, length) over every prefix of every episode per e.
    fn brute_force(episodes: &[Episode]) -> HashMap<Embedding, (f64, u32, u64)> {
        let mut best: HashMap<Embedding, (f64, u32, u64)> = HashMap::new();
        for ep in episodes {
            let mut ret = 0.0f64;
            for (t, s) in ep.steps.iter().enumerate() {
                ret += s.reward as f64;
                let len = t as u32 + 1;
                let e = best.entry(s.embedding).or_insert((ret, len, 0));
                if ret > e.0 || (ret == e.0 && len < e.1) {
                    e.0 = ret;
                    e.1 = len;
                }
                e.2 += 1;
            }
        }
        best
    }

    fn arb_episodes() -> impl Strategy<Value = Vec<Episode>> {
        let step = (
            0i32..6,
            prop_oneof![Just(0.0f32), Just(1.0), Just(-1.0), Just(0.5)],
        );
        proptest::collection::vec((0i32..3, proptest::collection::vec(step, 0..12)), 1..25)
            .prop_map(|eps| eps.iter().map(|(s, st)| episode(*s, st)).collect())
    }

    proptest! {
        #[test]
        fn alg2_matches_brute_force(episodes in arb_episodes()) {
            let mut b = TrajectoryBuffer::new();
            for ep in &episodes { b.update(ep); }
            let expected = brute_force(&episodes);
            prop_assert_eq!(b.len(), expected.len());
            for (e, (ret, len, n)) in expected {
                let i = b.entry_index(&e).unwrap();
                let entry = b.entries()[i];
                prop_assert_eq!(entry.ret, ret);
                prop_assert_eq!(entry.length, len);
                prop_assert_eq!(entry.n, n);
                // The stored trajectory ends at its embedding, has its length and return.
                let (_, steps) = b.trajectory(i);
                prop_assert_eq!(steps.len() as u32, len);
                prop_assert_eq!(steps.last().unwrap().embedding, e);
                prop_assert_eq!(steps.iter().map(|s| s.reward as f64).sum::<f64>(), ret);
            }
            // Per start, the best (return, length) over every prefix of its episodes.
            let mut from_start: HashMap<Embedding, (f64, u32)> = HashMap::new();
            for ep in &episodes {
                let mut ret = 0.0f64;
                for (t, s) in ep.steps.iter().enumerate() {
                    ret += s.reward as f64;
                    let len = t as u32 + 1;
                    let best = from_start.entry(ep.start).or_insert((ret, len));
                    if ret > best.0 || (ret == best.0 && len < best.1) {
                        *best = (ret, len);
                    }
                }
            }
            prop_assert_eq!(b.state().from_start.len(), from_start.len());
            for (start, (ret, len)) in from_start {
                let prefix = b.best_from_start(&start).unwrap();
                prop_assert_eq!((prefix.ret, prefix.length), (ret, len));
                let (held_start, steps) = b.prefix(&prefix);
                prop_assert_eq!(held_start, start);
                prop_assert_eq!(steps.iter().map(|s| s.reward as f64).sum::<f64>(), ret);
            }
            // Every held episode is referenced, by exactly `refs` entries and starts.
            let mut refs: HashMap<u64, u32> = HashMap::new();
            for entry in b.entries() { *refs.entry(entry.episode).or_default() += 1; }
            for prefix in b.state().from_start.values() { *refs.entry(prefix.episode).or_default() += 1; }
            prop_assert_eq!(refs.len(), b.episodes_held());
            for (k, r) in refs { prop_assert_eq!(b.state().episodes[&k].refs, r); }
            prop_assert_eq!(b.total_visits(), b.entries().iter().map(|e| e.n).sum::<u64>());
        }
    }
}
