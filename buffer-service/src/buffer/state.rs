//! What the trajectory buffer holds (entries, the episodes they point into, the counters
//! of its statistics) and the checks a restored copy of it must pass.

use crate::rank::RankKey;
use protocol::{Embedding, EntryInfo, Step};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};

/// Episodes the running averages of the statistics are taken over (as in Fig. 4).
pub const RECENT_EPISODES: usize = 40;

/// Key of a stored episode: its position in the order of ingestion.
pub type EpisodeKey = u64;

/// One entry (e, τ, n): τ is the first `length` steps of episode `episode`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    pub embedding: Embedding,
    pub episode: EpisodeKey,
    pub length: u32,
    #[serde(rename = "return")]
    pub ret: f64,
    pub n: u64,
}

impl Entry {
    pub(crate) fn rank_key(&self) -> RankKey {
        RankKey::new(self.ret, self.length, self.embedding)
    }

    /// τ as a prefix of its stored episode.
    pub fn trajectory(&self) -> StoredPrefix {
        StoredPrefix {
            episode: self.episode,
            length: self.length,
            ret: self.ret,
        }
    }

    pub fn info(&self) -> EntryInfo {
        EntryInfo {
            embedding: self.embedding,
            n: self.n,
            length: self.length,
            ret: self.ret,
        }
    }
}

/// A trajectory held as the first `length` steps of stored episode `episode`, with their
/// return.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StoredPrefix {
    pub episode: EpisodeKey,
    pub length: u32,
    #[serde(rename = "return")]
    pub ret: f64,
}

impl StoredPrefix {
    /// Alg. 2's order: a higher return, or the same in fewer steps.
    pub fn is_better_than(&self, other: &StoredPrefix) -> bool {
        self.ret > other.ret || (self.ret == other.ret && self.length < other.length)
    }
}

/// A stored episode, cut after the last step any entry's trajectory uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredEpisode {
    pub start: Embedding,
    pub steps: Vec<Step>,
    /// Entries (and starts, [`BufferState::from_start`]) whose trajectory is a prefix of
    /// this episode.
    pub refs: u32,
    /// A pixel env's o_t before each kept step, for SL windows; held in memory only (not
    /// in snapshots), so an episode restored from disk has none.
    #[serde(skip)]
    pub frames: Option<protocol::PackedFrames>,
}

impl StoredEpisode {
    pub(crate) fn bytes(&self) -> u64 {
        let frames = self.frames.as_ref().map_or(0, |f| f.bytes());
        (std::mem::size_of::<Self>() + self.steps.len() * std::mem::size_of::<Step>() + frames)
            as u64
    }
}

/// Everything the buffer must keep to be restored exactly (the snapshot's content); the
/// indexes of [`super::TrajectoryBuffer`] are derived from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct BufferState {
    pub entries: Vec<Entry>,
    pub episodes: HashMap<EpisodeKey, StoredEpisode>,
    /// Visits of start embeddings e_0, which Alg. 2 does not store but N(e) counts.
    pub start_visits: HashMap<Embedding, u64>,
    /// Per start e_0, the best trajectory (return, then length) of all the episodes that
    /// started there, to wherever it ends: what an agent that starts there imitates
    /// (`sampling::imitation_trajectory`).
    pub from_start: BTreeMap<Embedding, StoredPrefix>,
    pub episodes_ingested: u64,
    pub steps_ingested: u64,
    /// (return, imitation success) of the most recent episodes.
    pub recent: VecDeque<(f64, f32)>,
    pub embedding_dim: Option<u32>,
}

/// Why a restored state cannot back a buffer (it passed its checksum, so it was written
/// wrong or tampered with; the log can rebuild it).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StateError {
    #[error("entry {0}: a second entry for its embedding")]
    DuplicateEmbedding(usize),
    #[error("entry {0}: an embedding of another dimension")]
    WrongDimension(usize),
    #[error("entry {0}: its episode is not stored")]
    EpisodeNotStored(usize),
    #[error("entry {0}: an empty trajectory, or one longer than its episode")]
    BadLength(usize),
    #[error("entry {0}: a non-finite return or no visit")]
    BadReturnOrVisits(usize),
    #[error("entry {0}: visit counts overflow")]
    VisitOverflow(usize),
    #[error("the best trajectory from start {0}: not a prefix of a stored episode from there")]
    BadStartTrajectory(Embedding),
    #[error("episode {key}: reference count {refs} is wrong")]
    WrongRefCount { key: EpisodeKey, refs: u32 },
    #[error("episode {0}: not one this buffer could hold")]
    ForeignEpisode(EpisodeKey),
    #[error("more recent episodes than kept")]
    TooManyRecent,
}

impl BufferState {
    /// Checks what a restored state must satisfy for the buffer built on it to work: one
    /// entry per embedding, all of the run's dimension; each entry's trajectory a non-empty
    /// prefix of a stored episode it is counted in; finite returns; counts that add up.
    pub fn check(&self) -> Result<(), StateError> {
        let mut refs: HashMap<EpisodeKey, u32> = HashMap::new();
        let mut seen = HashSet::with_capacity(self.entries.len());
        let mut visits: u64 = 0;
        let dim = self.embedding_dim.map(|d| d as usize);
        for (i, e) in self.entries.iter().enumerate() {
            if !seen.insert(e.embedding) {
                return Err(StateError::DuplicateEmbedding(i));
            }
            if dim.is_some_and(|d| e.embedding.dim() != d) {
                return Err(StateError::WrongDimension(i));
            }
            let Some(episode) = self.episodes.get(&e.episode) else {
                return Err(StateError::EpisodeNotStored(i));
            };
            if e.length == 0 || e.length as usize > episode.steps.len() {
                return Err(StateError::BadLength(i));
            }
            if !e.ret.is_finite() || e.n == 0 {
                return Err(StateError::BadReturnOrVisits(i));
            }
            visits = visits
                .checked_add(e.n)
                .ok_or(StateError::VisitOverflow(i))?;
            *refs.entry(e.episode).or_default() += 1;
        }
        for (start, prefix) in &self.from_start {
            let fits = self.episodes.get(&prefix.episode).is_some_and(|episode| {
                episode.start == *start
                    && prefix.length >= 1
                    && prefix.length as usize <= episode.steps.len()
                    && prefix.ret.is_finite()
            });
            if !fits {
                return Err(StateError::BadStartTrajectory(*start));
            }
            *refs.entry(prefix.episode).or_default() += 1;
        }
        for (&key, episode) in &self.episodes {
            if refs.get(&key).copied().unwrap_or(0) != episode.refs {
                return Err(StateError::WrongRefCount {
                    key,
                    refs: episode.refs,
                });
            }
            let dims_ok = std::iter::once(&episode.start)
                .chain(episode.steps.iter().map(|s| &s.embedding))
                .all(|x| dim.is_none_or(|d| x.dim() == d));
            if !dims_ok || key >= self.episodes_ingested {
                return Err(StateError::ForeignEpisode(key));
            }
        }
        if self.recent.len() > RECENT_EPISODES {
            return Err(StateError::TooManyRecent);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::buffer::TrajectoryBuffer;
    use crate::buffer::tests::{emb, episode};

    #[test]
    fn a_state_that_does_not_add_up_fails_its_check() {
        let mut b = TrajectoryBuffer::new();
        b.update(&episode(0, &[(1, 0.0), (2, 1.0)]));
        b.update(&episode(0, &[(3, 0.0)]));
        assert_eq!(b.state().check(), Ok(()));
        let broken = |edit: &dyn Fn(&mut BufferState)| {
            let mut s = b.state().clone();
            edit(&mut s);
            s.check().unwrap_err()
        };
        assert_eq!(
            broken(&|s| s.entries[0].length = 9),
            StateError::BadLength(0)
        );
        assert_eq!(
            broken(&|s| s.entries[0].length = 0),
            StateError::BadLength(0)
        );
        assert_eq!(
            broken(&|s| s.entries[0].episode = 42),
            StateError::EpisodeNotStored(0)
        );
        assert_eq!(
            broken(&|s| s.entries[1].embedding = s.entries[0].embedding),
            StateError::DuplicateEmbedding(1)
        );
        assert_eq!(
            broken(&|s| s.entries[0].ret = f64::NAN),
            StateError::BadReturnOrVisits(0)
        );
        assert_eq!(
            broken(&|s| s.entries[0].n = u64::MAX),
            StateError::VisitOverflow(1)
        );
        assert!(matches!(
            broken(&|s| s.episodes.values_mut().for_each(|e| e.refs += 1)),
            StateError::WrongRefCount { .. }
        ));
        let start = emb(&[0]);
        assert_eq!(
            broken(&|s| s.from_start.get_mut(&start).unwrap().length = 9),
            StateError::BadStartTrajectory(start)
        );
        assert_eq!(
            broken(&|s| {
                let prefix = s.from_start.remove(&start).unwrap();
                s.from_start.insert(emb(&[5]), prefix);
            }),
            StateError::BadStartTrajectory(emb(&[5]))
        );
        assert_eq!(
            broken(&|s| s.embedding_dim = Some(2)),
            StateError::WrongDimension(0)
        );
        assert!(matches!(
            broken(&|s| s.episodes_ingested = 1),
            StateError::ForeignEpisode(1)
        ));
        // The message names the entry and what is wrong with it.
        assert_eq!(
            StateError::BadLength(3).to_string(),
            "entry 3: an empty trajectory, or one longer than its episode"
        );
    }
}
