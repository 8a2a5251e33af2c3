//! Steps and episodes as actors produce them and the buffer stores them.

use crate::embedding::Embedding;
use serde::{Deserialize, Serialize};

/// The longest episode accepted (Atari's 4,500-step limit with room to spare).
pub const MAX_EPISODE_STEPS: usize = 100_000;

/// Components of a continuous action: (dx, dy) on the point mazes.
pub const CONTINUOUS_DIMS: usize = 2;

/// An action: a discrete index (grid domains, Atari) or a continuous (dx, dy) (MuJoCo).
///
/// In JSON an action is written as people write it, `3` or `[0.5, -0.1]`; in binary
/// formats (postcard) as a tagged enum, since those cannot guess a type from the data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    Discrete(u32),
    Continuous([f32; CONTINUOUS_DIMS]),
}

#[derive(Serialize, Deserialize)]
enum TaggedAction {
    Discrete(u32),
    Continuous([f32; CONTINUOUS_DIMS]),
}

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum PlainAction {
    Discrete(u32),
    Continuous([f32; CONTINUOUS_DIMS]),
}

impl Serialize for Action {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match (*self, serializer.is_human_readable()) {
            (Action::Discrete(a), true) => PlainAction::Discrete(a).serialize(serializer),
            (Action::Continuous(a), true) => PlainAction::Continuous(a).serialize(serializer),
            (Action::Discrete(a), false) => TaggedAction::Discrete(a).serialize(serializer),
            (Action::Continuous(a), false) => TaggedAction::Continuous(a).serialize(serializer),
        }
    }
}

impl<'de> Deserialize<'de> for Action {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        if deserializer.is_human_readable() {
            Ok(match PlainAction::deserialize(deserializer)? {
                PlainAction::Discrete(a) => Action::Discrete(a),
                PlainAction::Continuous(a) => Action::Continuous(a),
            })
        } else {
            Ok(match TaggedAction::deserialize(deserializer)? {
                TaggedAction::Discrete(a) => Action::Discrete(a),
                TaggedAction::Continuous(a) => Action::Continuous(a),
            })
        }
    }
}

/// One transition: `action` taken, `reward` received, `embedding` of the state it led to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Step {
    pub action: Action,
    pub reward: f32,
    pub embedding: Embedding,
}

/// How the demonstration an episode followed was chosen (Alg. 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DemoMode {
    /// No demonstration (empty buffer, or a baseline without demos).
    #[default]
    None,
    /// Sampled with probability ∝ 1/sqrt(n) (exploration).
    Explore,
    /// Sampled among the best trajectories (imitation).
    Imitate,
}

/// What the actor knows about an episode besides its steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct EpisodeHeader {
    pub actor: u32,
    pub env: u32,
    /// Counts the episodes of one (actor, env) pair from 0.
    pub episode: u64,
    /// The embedding at the end of the followed demonstration, if any.
    pub demo_target: Option<Embedding>,
    pub demo_mode: DemoMode,
    /// Imitation success ratio u/|g| reached in this episode (0 without a demo).
    pub imitation_success: f32,
    /// Version of the policy weights that acted.
    pub weight_version: u64,
    /// In sync mode, the round the episode ended in: the buffer holds it back until the
    /// learner commits that round, so every actor's demonstrations of the next round come
    /// from the same buffer.
    pub round: Option<u64>,
}

/// The actor number the user's demonstrations (`dtsil-run --demos`) reach the buffer
/// under: outside any run's actors, and fixed, so a continued run sending them again is
/// refused by the buffer's ledger as the duplicates they are.
pub const DEMO_ACTOR: u32 = 999_999;

/// An episode: the start embedding e_0 and the steps after it, so that
/// `embeddings()[t + 1]` is the state after `steps[t].action`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub header: EpisodeHeader,
    pub start: Embedding,
    pub steps: Vec<Step>,
}

/// Why a message from another process was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    /// The bytes are not a message of this protocol.
    Undecodable,
    /// A message of another protocol version.
    WrongVersion,
    /// An embedding whose dimension differs from the run's.
    WrongEmbeddingDim,
    /// A NaN or infinite reward or action.
    NonFinite,
    /// More than [`MAX_EPISODE_STEPS`] steps.
    TooLong,
    /// Discrete and continuous actions mixed in one episode.
    MixedActions,
    /// An episode the buffer has already ingested (a resend after a restart).
    Duplicate,
    /// Frames that do not fit their episode (`dtsil/frames`); the episode is kept without
    /// them.
    BadFrames,
    /// An episode past the next one its (actor, env) owes: an earlier one was lost on the
    /// way, and the actor's outbox sends both again, in order.
    OutOfOrder,
}

impl Rejection {
    pub const ALL: [Rejection; 9] = [
        Rejection::Undecodable,
        Rejection::WrongVersion,
        Rejection::WrongEmbeddingDim,
        Rejection::NonFinite,
        Rejection::TooLong,
        Rejection::MixedActions,
        Rejection::Duplicate,
        Rejection::BadFrames,
        Rejection::OutOfOrder,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Rejection::Undecodable => "undecodable",
            Rejection::WrongVersion => "wrong_version",
            Rejection::WrongEmbeddingDim => "wrong_embedding_dim",
            Rejection::NonFinite => "non_finite",
            Rejection::TooLong => "too_long",
            Rejection::MixedActions => "mixed_actions",
            Rejection::Duplicate => "duplicate",
            Rejection::BadFrames => "bad_frames",
            Rejection::OutOfOrder => "out_of_order",
        }
    }
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Episode {
    /// The episode's length |E| in steps.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// The undiscounted return Σ r_t.
    pub fn total_return(&self) -> f64 {
        self.steps.iter().map(|s| s.reward as f64).sum()
    }

    /// e_0, e_1, …, e_T.
    pub fn embeddings(&self) -> impl Iterator<Item = Embedding> + '_ {
        std::iter::once(self.start).chain(self.steps.iter().map(|s| s.embedding))
    }

    /// Checks what decoding cannot: one embedding dimension (`dim`, or the start's when
    /// `None`), finite numbers, one kind of action, a bounded length.
    pub fn validate(&self, dim: Option<usize>) -> Result<(), Rejection> {
        if self.steps.len() > MAX_EPISODE_STEPS {
            return Err(Rejection::TooLong);
        }
        let dim = dim.unwrap_or(self.start.dim());
        if self.embeddings().any(|e| e.dim() != dim) {
            return Err(Rejection::WrongEmbeddingDim);
        }
        let finite = |s: &Step| {
            s.reward.is_finite()
                && match s.action {
                    Action::Discrete(_) => true,
                    Action::Continuous(a) => a.iter().all(|v| v.is_finite()),
                }
        };
        if !self.steps.iter().all(finite) || !self.header.imitation_success.is_finite() {
            return Err(Rejection::NonFinite);
        }
        let discrete = |s: &Step| matches!(s.action, Action::Discrete(_));
        if let Some(first) = self.steps.first() {
            let kind = discrete(first);
            if self.steps.iter().any(|s| discrete(s) != kind) {
                return Err(Rejection::MixedActions);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(v: &[i32]) -> Embedding {
        Embedding::new(v).unwrap()
    }

    fn episode(rewards: &[f32]) -> Episode {
        Episode {
            header: EpisodeHeader::default(),
            start: e(&[0, 0]),
            steps: rewards
                .iter()
                .enumerate()
                .map(|(i, &r)| Step {
                    action: Action::Discrete(1),
                    reward: r,
                    embedding: e(&[i as i32 + 1, 0]),
                })
                .collect(),
        }
    }

    #[test]
    fn actions_are_plain_in_json_and_tagged_in_postcard() {
        let steps = [Action::Discrete(3), Action::Continuous([0.5, -1.0])];
        assert_eq!(serde_json::to_string(&steps).unwrap(), "[3,[0.5,-1.0]]");
        let back: Vec<Action> = serde_json::from_str("[3,[0.5,-1.0]]").unwrap();
        assert_eq!(back, steps);
        let ep = episode(&[1.0, 0.0]);
        let bytes = postcard::to_stdvec(&ep).unwrap();
        assert_eq!(postcard::from_bytes::<Episode>(&bytes).unwrap(), ep);
    }

    #[test]
    fn validation_names_the_problem() {
        assert_eq!(episode(&[1.0, 2.0]).validate(None), Ok(()));
        assert_eq!(episode(&[1.0]).total_return(), 1.0);
        assert_eq!(
            episode(&[f32::NAN]).validate(None),
            Err(Rejection::NonFinite)
        );
        assert_eq!(
            episode(&[1.0]).validate(Some(3)),
            Err(Rejection::WrongEmbeddingDim)
        );
        let mut mixed = episode(&[0.0, 0.0]);
        mixed.steps[1].action = Action::Continuous([0.5, 0.5]);
        assert_eq!(mixed.validate(None), Err(Rejection::MixedActions));
    }
}
