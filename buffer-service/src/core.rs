//! The buffer with its configuration: takes episodes, answers requests, reports statistics.
//! Used both by the live service and by the offline `ingest` command, so both say the same.

use crate::buffer::TrajectoryBuffer;
use crate::ledger::Ledger;
use crate::sampling;
use experiment::config::BufferConfig;
use protocol::{BufferRequest, BufferResponse, DemoMode, Episode, Rejection, Stats, codec};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, HashMap};

/// The most windows one SL request may ask for.
pub const MAX_SL_BATCH: u32 = 4096;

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
            rejected: self
                .rejected
                .iter()
                .map(|(r, n)| (r.name().to_owned(), *n))
                .collect(),
        }
    }

    /// Answers one request.
    pub fn answer(&self, request: &BufferRequest) -> BufferResponse {
        let b = &self.buffer;
        match request {
            BufferRequest::Demo { seed } => BufferResponse::Demo(sampling::sample_demo(
                b,
                &self.config,
                &mut ChaCha8Rng::seed_from_u64(*seed),
            )),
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
            BufferRequest::VisitCounts { embeddings } => {
                BufferResponse::VisitCounts(embeddings.iter().map(|e| b.visit_count(e)).collect())
            }
            BufferRequest::Received { sender } => {
                BufferResponse::Received(self.received.get(sender).copied().unwrap_or(0))
            }
            BufferRequest::Ledger { actor } => {
                BufferResponse::Ledger(self.ledger.of_actor(*actor, self.incarnation))
            }
            // Committing changes the buffer and its log: the service does it.
            BufferRequest::Commit { .. } => {
                BufferResponse::Error("commit is handled by the live service only".into())
            }
        }
    }

    /// Answers request bytes with response bytes; undecodable requests get an error answer
    /// (and are counted), never a crash.
    pub fn answer_bytes(&mut self, bytes: &[u8]) -> Vec<u8> {
        let response = match codec::decode::<BufferRequest>(bytes) {
            Ok(request) => self.answer(&request),
            Err(why) => {
                self.reject(why);
                BufferResponse::Error(format!("request rejected: {why}"))
            }
        };
        codec::encode(&response)
    }
}
