//! The buffer with its configuration: takes episodes, answers requests, reports statistics.
//! Used both by the live service and by the offline `ingest` command, so both say the same.

use crate::buffer::TrajectoryBuffer;
use crate::hosts::HostTally;
use crate::ledger::Ledger;
use crate::rooms::RoomTally;
use crate::sampling::{self, DemoDraw};
use experiment::config::BufferConfig;
use protocol::{
    BufferRequest, BufferResponse, DemoMode, Episode, EpisodeFrames, PackedFrames, Rejection,
    Stats, codec,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::time::Instant;

/// The most windows one SL request may ask for.
pub const MAX_SL_BATCH: u32 = 4096;

/// Episodes' frames that may wait for their episodes (in sync mode a round's episodes wait
/// for its commit: 16 actors × 16 envs); beyond it the oldest go, and their episodes are
/// kept without frames.
pub const MAX_PENDING_FRAMES: usize = 256;

/// (actor, env, episode): which episode frames belong to.
type FramesKey = (u32, u32, u64);

pub struct BufferCore {
    pub buffer: TrajectoryBuffer,
    pub config: BufferConfig,
    /// Which episodes of each actor the buffer holds (kept up to date by the service).
    pub ledger: Ledger,
    /// This start of the service, as actors see it in their ledgers.
    pub incarnation: u64,
    rejected: BTreeMap<Rejection, u64>,
    /// Ingested episodes not yet fsync'd (kept up to date by the service).
    pub unsynced: u64,
    /// Messages taken per episode sender, for their flushes.
    received: HashMap<u128, u64>,
    /// Sync mode: episodes waiting for their round's commit, with their encoded bodies.
    held: Vec<(Episode, Vec<u8>)>,
    /// Frames come before their episode (`dtsil/frames`) and wait here for it.
    pending_frames: VecDeque<(FramesKey, PackedFrames)>,
    /// Each actor's host and the env steps it brought (kept up to date by the service).
    pub hosts: HostTally,
    /// The env's rooms among the entries, once the service is told its env
    /// ([`BufferCore::know_env`]); counted when statistics are asked for.
    rooms: Option<RefCell<RoomTally>>,
}

impl BufferCore {
    pub fn new(buffer: TrajectoryBuffer, config: BufferConfig) -> Self {
        Self {
            buffer,
            config,
            ledger: Ledger::default(),
            incarnation: 0,
            rejected: BTreeMap::new(),
            unsynced: 0,
            received: HashMap::new(),
            held: Vec::new(),
            pending_frames: VecDeque::new(),
            hosts: HostTally::default(),
            rooms: None,
        }
    }

    /// Names the env whose embeddings the buffer holds, so statistics can say what each
    /// integer of an embedding is and how many rooms the entries lie in.
    pub fn know_env(&mut self, domain: Box<dyn envs::Domain>) {
        self.rooms = Some(RefCell::new(RoomTally::new(domain)));
    }

    /// Takes one message off `dtsil/frames`: it waits for its episode, or is rejected (and
    /// counted) when it does not decode.
    pub fn accept_frames(&mut self, bytes: &[u8]) {
        match codec::decode::<EpisodeFrames>(bytes) {
            Ok(f) => {
                // A restarted actor numbers on from what the buffer has: frames of an
                // episode it never sent are replaced by the ones of the episode it sends.
                let key = (f.actor, f.env, f.episode);
                self.forget_frames(key);
                if self.pending_frames.len() == MAX_PENDING_FRAMES {
                    let ((actor, env, episode), _) = self.pending_frames.pop_front().expect("full");
                    tracing::warn!(
                        "frames of actor {actor}'s env {env} episode {episode} waited too long for their episode: dropped"
                    );
                }
                self.pending_frames.push_back((key, f.frames));
            }
            Err(why) => self.reject(why),
        }
    }

    /// Forgets the frames of an episode that is refused.
    pub fn discard_frames(&mut self, h: &protocol::EpisodeHeader) {
        self.forget_frames((h.actor, h.env, h.episode));
    }

    fn forget_frames(&mut self, key: FramesKey) {
        self.pending_frames.retain(|(k, _)| *k != key);
    }

    /// The frames that came for `episode`, if they fit it (frames that do not are counted
    /// as [`Rejection::BadFrames`], and the episode goes on without them).
    pub fn frames_for(&mut self, episode: &Episode) -> Option<PackedFrames> {
        let h = &episode.header;
        let at = self
            .pending_frames
            .iter()
            .position(|(key, _)| *key == (h.actor, h.env, h.episode))?;
        let (_, frames) = self.pending_frames.remove(at)?;
        match frames.check(episode.steps.len()) {
            Ok(()) => Some(frames),
            Err(why) => {
                tracing::warn!(
                    "frames of actor {}'s env {} episode {}: {why}",
                    h.actor,
                    h.env,
                    h.episode
                );
                self.reject(Rejection::BadFrames);
                None
            }
        }
    }

    /// Counts a message taken from `sender`, whatever becomes of it.
    pub fn note_received(&mut self, sender: u128) {
        *self.received.entry(sender).or_default() += 1;
    }

    /// Holds a sync-mode episode back until its round is committed.
    pub fn hold(&mut self, episode: Episode, body: &[u8]) {
        self.held.push((episode, body.to_vec()));
    }

    /// Takes the held episodes of rounds ≤ `round`, in (actor, env, episode) order, so that
    /// the buffer grows the same way whatever order the actors' messages came in.
    pub fn take_committed(&mut self, round: u64) -> Vec<(Episode, Vec<u8>)> {
        let (mut due, rest): (Vec<_>, Vec<_>) = std::mem::take(&mut self.held)
            .into_iter()
            .partition(|(ep, _)| ep.header.round.is_some_and(|r| r <= round));
        self.held = rest;
        due.sort_by_key(|(ep, _)| (ep.header.actor, ep.header.env, ep.header.episode));
        due
    }

    /// Checks an episode against the run (one embedding dimension, finite numbers).
    pub fn check(&self, episode: &Episode) -> Result<(), Rejection> {
        episode.validate(self.buffer.embedding_dim())
    }

    /// Counts a dropped message, with a log line for the first few of each kind (garbage
    /// can come fast; the log must not drown in it).
    pub fn reject(&mut self, why: Rejection) {
        let count = self.rejected.entry(why).or_default();
        *count += 1;
        if *count <= 10 || count.is_power_of_two() {
            tracing::warn!("dropped a message: {why} ({count} so far)");
        }
    }

    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }

    pub fn stats(&self) -> Stats {
        let b = &self.buffer;
        let p = sampling::imitation_probability(b, &self.config);
        let recent = b.recent_means();
        // Episodes of another env than the config's (an `ingest` without its config) are
        // left unnamed.
        let env = self
            .rooms
            .as_ref()
            .filter(|r| b.embedding_dim().is_none_or(|d| d == r.borrow().dim()));
        Stats {
            entries: b.len() as u64,
            total_visits: b.total_visits(),
            episodes: b.episodes_ingested(),
            steps: b.steps_ingested(),
            episodes_held: b.episodes_held() as u64,
            best: b.best(),
            avg_return_last40: recent.map(|r| r.ret),
            imitation_success_last40: recent.map(|r| r.imitation_success),
            bytes_held: b.bytes_held(),
            durable_episodes: b.episodes_ingested() - self.unsynced,
            mode: if p >= 0.5 {
                DemoMode::Imitate
            } else {
                DemoMode::Explore
            },
            imitation_probability: p,
            embedding_dim: b.embedding_dim().map(|d| d as u32),
            embedding_fields: env.map_or_else(Vec::new, |r| r.borrow().fields()),
            rooms: env.and_then(|r| r.borrow_mut().count(b.entries())),
            rejected: self
                .rejected
                .iter()
                .map(|(r, n)| (r.name().to_owned(), *n))
                .collect(),
            hosts: self.hosts.figures(Instant::now()),
        }
    }

    /// Answers one request.
    pub fn answer(&self, request: &BufferRequest) -> BufferResponse {
        let b = &self.buffer;
        match request {
            BufferRequest::Demo {
                seed,
                start,
                sit_out,
            } => match sampling::sample_demo(
                b,
                &self.config,
                start.as_ref(),
                *sit_out,
                &mut ChaCha8Rng::seed_from_u64(*seed),
            ) {
                DemoDraw::Drawn(demo) => BufferResponse::Demo(Some(demo)),
                DemoDraw::Empty => BufferResponse::Demo(None),
                DemoDraw::SitOut => BufferResponse::SitOut,
            },
            BufferRequest::SlBatch {
                seed,
                batch,
                window,
                lookahead,
                align,
            } => BufferResponse::SlBatch(sampling::sl_batch(
                b,
                &self.config,
                (*batch).min(MAX_SL_BATCH) as usize,
                sampling::WindowShape {
                    window: *window as usize,
                    lookahead: *lookahead as usize,
                    align: *align as usize,
                },
                &mut ChaCha8Rng::seed_from_u64(*seed),
            )),
            BufferRequest::Stats => BufferResponse::Stats(self.stats()),
            BufferRequest::Top { n } => BufferResponse::Top(
                b.ranking()
                    .iter()
                    .take(*n as usize)
                    .map(|i| b.entries()[i].info())
                    .collect(),
            ),
            BufferRequest::Entry { embedding } => BufferResponse::Entry(b.detail(embedding)),
            BufferRequest::Received { sender } => {
                BufferResponse::Received(self.received.get(sender).copied().unwrap_or(0))
            }
            BufferRequest::Ledger { actor, .. } => {
                BufferResponse::Ledger(self.ledger.of_actor(*actor, self.incarnation))
            }
            // Committing changes the buffer and its log: the service does it.
            BufferRequest::Commit { .. } => {
                BufferResponse::Error("commit is handled by the live service only".into())
            }
        }
    }

    /// Answers request bytes with response bytes; undecodable requests get an error answer
    /// (and are counted), never a crash. A ledger request names its actor's host.
    pub fn answer_bytes(&mut self, bytes: &[u8]) -> Vec<u8> {
        let response = match codec::decode::<BufferRequest>(bytes) {
            Ok(request) => {
                if let BufferRequest::Ledger { actor, host } = &request {
                    self.hosts.name(*actor, host);
                }
                self.answer(&request)
            }
            Err(why) => {
                self.reject(why);
                BufferResponse::Error(format!("request rejected: {why}"))
            }
        };
        codec::encode(&response)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::buffer::tests::episode;

    fn frames_message(episode: u64, steps: usize) -> Vec<u8> {
        let mut packer = protocol::FramePacker::new(1, 2);
        for t in 0..steps as u8 {
            packer.push(&[t, t + 1]);
        }
        codec::encode(&EpisodeFrames {
            actor: 0,
            env: 0,
            episode,
            frames: packer.take(),
        })
    }

    #[test]
    fn frames_wait_for_their_episode_and_only_fit_ones_are_kept() {
        let mut core = BufferCore::new(TrajectoryBuffer::new(), BufferConfig::default());
        let mut ep = episode(0, &[(1, 0.0), (2, 0.0), (3, 0.0)]);
        core.accept_frames(&frames_message(0, 3));
        core.accept_frames(&frames_message(1, 2));
        core.accept_frames(b"garbage");
        assert_eq!(core.frames_for(&ep).map(|f| f.len()), Some(3));
        assert!(core.frames_for(&ep).is_none(), "taken once");
        // Episode 1's frames are for 2 steps, the episode has 3: counted, not kept.
        ep.header.episode = 1;
        assert!(core.frames_for(&ep).is_none());
        let rejected = core.stats().rejected;
        assert_eq!(rejected.get("bad_frames"), Some(&1), "{rejected:?}");
        assert_eq!(rejected.get("undecodable"), Some(&1), "{rejected:?}");
        // The oldest go once too many wait.
        for n in 0..=MAX_PENDING_FRAMES as u64 {
            core.accept_frames(&frames_message(10 + n, 3));
        }
        ep.header.episode = 10;
        assert!(core.frames_for(&ep).is_none(), "the oldest was dropped");
        ep.header.episode = 11;
        assert!(core.frames_for(&ep).is_some());
        // The same episode's frames again (a restarted actor's): the newest count.
        core.accept_frames(&frames_message(5, 2));
        core.accept_frames(&frames_message(5, 3));
        ep.header.episode = 5;
        assert_eq!(core.frames_for(&ep).map(|f| f.len()), Some(3));
        // A refused episode's frames do not wait on.
        core.accept_frames(&frames_message(6, 3));
        ep.header.episode = 6;
        core.discard_frames(&ep.header);
        assert!(core.frames_for(&ep).is_none());
    }
}
