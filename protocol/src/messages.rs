//! What the buffer service is asked and what it answers (actors, learner, probe).

use crate::embedding::Embedding;
use crate::episode::{Action, DemoMode, Step};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A request to the buffer service. None of them changes the buffer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum BufferRequest {
    /// Alg. 3: a demonstration for a new episode that starts at `start` (e_0, after the
    /// env's warm-up; `None` where no episode is meant); `seed` makes the draw reproducible.
    /// An imitation demonstration leads from `start` where the buffer holds a trajectory
    /// from it that returns as much. `sit_out`: which imitation draws the env sits out
    /// ([`BufferResponse::SitOut`]).
    Demo {
        seed: u64,
        start: Option<Embedding>,
        sit_out: SitOut,
    },
    /// Eq. 3: `batch` windows of up to `window` steps of stored trajectories, starting at a
    /// multiple of `align` (where the actor's demonstration chunks start when it follows
    /// perfectly), each with `lookahead` embeddings past its last action.
    SlBatch {
        seed: u64,
        batch: u32,
        window: u32,
        lookahead: u32,
        align: u32,
    },
    /// The statistics of the buffer.
    Stats,
    /// The `n` best entries by (return desc, length asc).
    Top { n: u32 },
    /// One entry with its whole trajectory.
    Entry { embedding: Embedding },
    /// How many messages the buffer has taken from episode sender `sender` (accepted or
    /// rejected): a sender flushes by waiting until this reaches what it sent.
    Received { sender: u128 },
    /// Sync mode: ingest every held-back episode of rounds ≤ `round`, in (actor, env,
    /// episode) order. Sent by the learner once it has every actor's segments of `round`.
    Commit { round: u64 },
    /// Where actor `actor`'s episodes stand: how far each of its envs is ingested and how
    /// far it is on disk. An actor forgets an episode once it is durable. Sent once a round,
    /// it also names the host the actor runs on, for the per-host figures of [`Stats`].
    Ledger { actor: u32, host: String },
}

/// Which of Alg. 3's imitation draws an env sits out. Only an env that acts for the buffer
/// alone (one the learner does not train on, `actors.untrained_envs_sit_out`) asks for
/// anything but `Nothing`: its imitation episode teaches the learner nothing, and its steps
/// take the learner's CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SitOut {
    /// It imitates as the trained envs do.
    #[default]
    Nothing,
    /// A draw whose demonstration is the best trajectory of the env's own start: that
    /// start has its trajectory already, so the env acts only the imitation episodes from
    /// the starts that have none yet, where one that completes the demonstration gives
    /// them one.
    OwnStartImitation,
    /// Every imitation draw.
    Imitation,
}

/// The answer to a [`BufferRequest`], same variant order (a `Demo` request is answered
/// by `Demo` or `SitOut`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum BufferResponse {
    /// `None` while the buffer is empty.
    Demo(Option<Demo>),
    /// Alg. 3 drew imitation that the env sits out (its request's [`SitOut`]): it acts no
    /// episode this time.
    SitOut,
    SlBatch(Vec<SlWindow>),
    Stats(Stats),
    Top(Vec<EntryInfo>),
    /// `None` when no entry has that embedding.
    Entry(Option<EntryDetail>),
    Received(u64),
    /// Episodes ingested by the commit.
    Committed(u64),
    Ledger(ActorLedger),
    /// The request could not be decoded or served; says why.
    Error(String),
}

/// How far one actor's episodes have come, per env: `ingested[env]` episodes (numbered from
/// 0) are in the buffer, the first `durable[env]` of them fsync'd to its log. Envs the
/// buffer has no episode of are left out (0).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ActorLedger {
    /// Differs between two starts of the buffer service: an actor resends what is not
    /// durable when it changes, since the old service may have died with it queued.
    pub incarnation: u64,
    pub ingested: BTreeMap<u32, u64>,
    pub durable: BTreeMap<u32, u64>,
}

/// A demonstration g = {e_0, …, e_|g|} sampled by Alg. 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Demo {
    pub mode: DemoMode,
    /// e_0 … e_|g|: the start and every embedding after it, ending at the entry's embedding.
    pub embeddings: Vec<Embedding>,
    /// The return of the stored trajectory.
    #[serde(rename = "return")]
    pub ret: f64,
}

impl Demo {
    /// The embedding the demonstration leads to.
    pub fn target(&self) -> Embedding {
        *self
            .embeddings
            .last()
            .expect("a demo holds at least e_0 and e_1")
    }
}

/// A window of a stored trajectory for supervised imitation (Eq. 3): `embeddings[i]` is the
/// state in which `actions[i]` was taken; `embeddings` runs on past the last action (up to
/// the end of the trajectory) so that the demonstration chunk ahead can be formed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlWindow {
    /// Where the window starts in the stored trajectory.
    pub start: u32,
    /// Length of the whole stored trajectory.
    pub trajectory_len: u32,
    pub embeddings: Vec<Embedding>,
    pub actions: Vec<Action>,
    /// A pixel env's o_t before each of `actions`, when the buffer has the episode's frames
    /// (empty otherwise: the env has none, the episode came back from disk or its frames
    /// were lost or refused on the way, or the answer holds its most frames already).
    pub frames: crate::FrameSequence,
}

/// One buffer entry: e → (τ, return, length, n).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EntryInfo {
    pub embedding: Embedding,
    pub n: u64,
    pub length: u32,
    #[serde(rename = "return")]
    pub ret: f64,
}

/// An entry with its trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EntryDetail {
    pub embedding: Embedding,
    pub n: u64,
    pub length: u32,
    #[serde(rename = "return")]
    pub ret: f64,
    pub start: Embedding,
    pub steps: Vec<Step>,
}

/// The best trajectory held.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Best {
    pub embedding: Embedding,
    #[serde(rename = "return")]
    pub ret: f64,
    pub length: u32,
}

/// What the buffer holds and has seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Stats {
    /// Distinct embeddings stored.
    pub entries: u64,
    /// Σ n over entries.
    pub total_visits: u64,
    /// Episodes ingested.
    pub episodes: u64,
    /// Steps of all ingested episodes.
    pub steps: u64,
    /// Distinct episodes kept because some entry's trajectory is a prefix of them.
    pub episodes_held: u64,
    pub best: Option<Best>,
    /// Mean return of the last 40 ingested episodes.
    pub avg_return_last40: Option<f64>,
    /// Mean imitation success ratio of the last 40 ingested episodes.
    pub imitation_success_last40: Option<f64>,
    /// Bytes of trajectory data held in memory.
    pub bytes_held: u64,
    /// Episodes known to be on disk (fsync'd); equals `episodes` once the log is flushed.
    pub durable_episodes: u64,
    /// Alg. 3's mode if the next demonstration were drawn now (imitation when its
    /// probability is at least one half).
    pub mode: DemoMode,
    /// Probability that the next demonstration is an imitation one.
    pub imitation_probability: f64,
    pub embedding_dim: Option<u32>,
    /// What each integer of an embedding is (the env's names, e.g. level, room, bin_x,
    /// bin_y, keys); empty when the service was not told its env.
    pub embedding_fields: Vec<String>,
    /// Fig. 8's "rooms found": distinct rooms among the entries' embeddings, for domains
    /// made of rooms (Toy and Atari Montezuma's Revenge).
    pub rooms: Option<u64>,
    /// Messages dropped, by reason.
    pub rejected: BTreeMap<String, u64>,
    /// Per host its actors have named, since this start of the service, by host name.
    pub hosts: Vec<HostFigures>,
}

/// What one host's actors brought in since this start of the buffer service.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct HostFigures {
    pub host: String,
    /// The actors that checked in from this host.
    pub actors: Vec<u32>,
    /// Env steps of their ingested episodes.
    pub env_steps: u64,
    /// Env steps per second of the episodes ingested in the last
    /// [`HOST_RATE_WINDOW_S`] seconds (or since the host's first episode, if later): 0 for
    /// a host cut off that long.
    pub steps_per_s: f64,
}

/// The longest host name, in bytes.
pub const MAX_HOST_NAME: usize = 64;

/// The window of [`HostFigures::steps_per_s`], seconds: long enough to span several rounds
/// of every actor, short enough that a host cut off shows as one within the minute.
pub const HOST_RATE_WINDOW_S: f64 = 30.0;
