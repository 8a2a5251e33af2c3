//! An actor's finished episodes that the buffer service does not yet hold durably, in the
//! order they finished. Kept until the buffer's ledger says they are on its disk; sent
//! again, from the first one not durable, whenever a new buffer service has started (it may
//! have died with them queued). With a spool file every episode is written there before it
//! is sent, so a restarted actor sends what its previous run left unconfirmed; a kill -9
//! loses nothing but the episode it was in the middle of. In async runs an episode sent
//! but not ingested [`RESEND_AFTER`] later is sent again too: it was lost on the way (an
//! actor host's bridge killed, its link to the hub cut); the buffer drops a copy it has.
//!
//! Spool file: records of [`protocol::framed`], each the postcard of a [`Spooled`]; rewritten
//! without the confirmed ones now and then.

use super::error::OutboxError;
use protocol::framed;
use protocol::{ActorLedger, Episode};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A spool record longer than this is damage, not an episode.
const MAX_SPOOLED_LEN: u32 = 256 << 20;
/// Confirmed records the spool may carry before it is rewritten without them.
const COMPACT_AFTER: usize = 1024;
/// How long a sent episode may stay out of the buffer's ledger before it is sent again.
/// Far above the few milliseconds an episode takes on one host or across a bridge.
pub const RESEND_AFTER: Duration = Duration::from_secs(30);

/// One finished episode as the buffer will see it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spooled {
    env: u32,
    episode: u64,
    /// The encoded message.
    message: Vec<u8>,
    /// When it last went to the buffer service.
    #[serde(skip)]
    sent_at: Option<Instant>,
}

struct Spool {
    path: PathBuf,
    file: File,
    /// Records in the file that the buffer has confirmed.
    confirmed: usize,
}

pub struct Outbox {
    pending: VecDeque<Spooled>,
    /// How many of `pending`, from the front, went to the buffer service now running.
    sent: usize,
    /// The buffer service they went to.
    incarnation: Option<u64>,
    capacity: usize,
    spool: Option<Spool>,
    /// Sent episodes not ingested this long after are sent again (`None`: only to a new
    /// buffer service; sync runs, whose episodes wait for their round's commit).
    resend_after: Option<Duration>,
}

/// The intact records at the start of a spool file's bytes, where they end, and why the
/// bytes after them are not a record.
pub fn decode_spool(bytes: &[u8]) -> (Vec<Spooled>, usize, Option<String>) {
    let mut records = Vec::new();
    let mut offset = 0;
    while offset < bytes.len() {
        let record =
            framed::split_record(&bytes[offset..], MAX_SPOOLED_LEN).and_then(|(body, used)| {
                postcard::from_bytes::<Spooled>(body)
                    .map(|s| (s, used))
                    .map_err(|e| format!("undecodable record ({e})"))
            });
        match record {
            Ok((spooled, used)) => {
                records.push(spooled);
                offset += used;
            }
            Err(why) => return (records, offset, Some(why)),
        }
    }
    (records, offset, None)
}

/// An IO failure on the outbox file at `path` while doing `action`.
fn io_error(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> OutboxError {
    let path = path.to_owned();
    move |source| OutboxError {
        action,
        path,
        source,
    }
}

impl Outbox {
    /// An outbox of up to `capacity` episodes; with `spool`, the episodes a previous run of
    /// this actor left there are pending again (a torn last record is cut).
    pub fn open(spool: Option<&Path>, capacity: usize) -> Result<Self, OutboxError> {
        let mut outbox = Self {
            pending: VecDeque::new(),
            sent: 0,
            incarnation: None,
            capacity: capacity.max(1),
            spool: None,
            resend_after: None,
        };
        let Some(path) = spool else {
            return Ok(outbox);
        };
        let bytes = match fs::read(path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(io_error("read", path)(e)),
        };
        let (records, offset, damage) = decode_spool(&bytes);
        if let Some(why) = damage {
            // The actor died while writing: that episode was never finished.
            tracing::warn!(
                "outbox {}: {why} at byte {offset}; cut {} bytes",
                path.display(),
                bytes.len() - offset
            );
        }
        outbox.pending.extend(records);
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io_error("open", path))?;
        file.set_len(offset as u64).map_err(io_error("cut", path))?;
        outbox.spool = Some(Spool {
            path: path.to_owned(),
            file,
            confirmed: 0,
        });
        Ok(outbox)
    }

    /// Sends again what is still not ingested `after` it was sent (see [`RESEND_AFTER`]).
    pub fn resending_after(mut self, after: Option<Duration>) -> Self {
        self.resend_after = after;
        self
    }

    /// Episodes waiting for the buffer's confirmation.
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// No room for another episode: the actor waits for the buffer.
    pub fn is_full(&self) -> bool {
        self.pending.len() >= self.capacity
    }

    /// The (env, episode) of every pending episode, oldest first.
    pub fn pending(&self) -> impl Iterator<Item = (u32, u64)> + '_ {
        self.pending.iter().map(|s| (s.env, s.episode))
    }

    /// Per env, the number after the last pending episode.
    pub fn next_episodes(&self) -> BTreeMap<u32, u64> {
        let mut next = BTreeMap::new();
        for s in &self.pending {
            let n: &mut u64 = next.entry(s.env).or_default();
            *n = (*n).max(s.episode + 1);
        }
        next
    }

    /// Keeps `episode` (encoded as `message`) until the buffer confirms it.
    pub fn push(&mut self, episode: &Episode, message: Vec<u8>) -> Result<(), OutboxError> {
        let spooled = Spooled {
            env: episode.header.env,
            episode: episode.header.episode,
            message,
            sent_at: None,
        };
        if let Some(spool) = &mut self.spool {
            let body = postcard::to_stdvec(&spooled).expect("an outbox record serialises");
            spool
                .file
                .write_all(&framed::record(&body))
                .map_err(io_error("write", &spool.path))?;
        }
        self.pending.push_back(spooled);
        Ok(())
    }

    /// Forgets what `ledger` says is durable; after a restart of the buffer service (a new
    /// incarnation), everything left is to be sent again.
    pub fn confirm(&mut self, ledger: &ActorLedger) -> Result<(), OutboxError> {
        if self.incarnation != Some(ledger.incarnation) {
            self.incarnation = Some(ledger.incarnation);
            self.sent = 0;
        }
        let durable = |s: &Spooled| s.episode < ledger.durable.get(&s.env).copied().unwrap_or(0);
        let before = self.pending.len();
        // Envs are confirmed independently; what is durable is dropped wherever it sits.
        let mut kept = VecDeque::with_capacity(before);
        let mut sent = self.sent;
        for (i, s) in std::mem::take(&mut self.pending).into_iter().enumerate() {
            if durable(&s) {
                if i < self.sent {
                    sent -= 1;
                }
            } else {
                kept.push_back(s);
            }
        }
        self.pending = kept;
        self.sent = sent;
        self.resend_lost(ledger);
        let confirmed = before - self.pending.len();
        if let Some(spool) = &mut self.spool {
            spool.confirmed += confirmed;
            if spool.confirmed >= COMPACT_AFTER {
                self.compact()?;
            }
        }
        Ok(())
    }

    /// Goes back to the first episode sent long enough ago that the ledger should show it
    /// ingested and does not: everything from there is sent again.
    fn resend_lost(&mut self, ledger: &ActorLedger) {
        let Some(after) = self.resend_after else {
            return;
        };
        let ingested = |s: &Spooled| s.episode < ledger.ingested.get(&s.env).copied().unwrap_or(0);
        let lost = self
            .pending
            .iter()
            .take(self.sent)
            .position(|s| !ingested(s) && s.sent_at.is_some_and(|t| t.elapsed() >= after));
        if let Some(first) = lost {
            let s = &self.pending[first];
            tracing::warn!(
                "env {}'s episode {} was sent {:?} ago and is not in the buffer: sending {} episodes again",
                s.env,
                s.episode,
                s.sent_at.map(|t| t.elapsed()).unwrap_or_default(),
                self.sent - first
            );
            self.sent = first;
        }
    }

    /// The first message not yet sent to the buffer service now running.
    pub fn next_unsent(&self) -> Option<&[u8]> {
        self.pending.get(self.sent).map(|s| s.message.as_slice())
    }

    /// The next unsent message went out.
    pub fn mark_sent(&mut self) {
        if let Some(s) = self.pending.get_mut(self.sent) {
            s.sent_at = Some(Instant::now());
        }
        self.sent = (self.sent + 1).min(self.pending.len());
    }

    /// Rewrites the spool with the pending episodes only (a temporary file renamed over it:
    /// a crash meanwhile leaves the old spool, whose extra records the buffer drops as
    /// duplicates).
    fn compact(&mut self) -> Result<(), OutboxError> {
        let Some(spool) = &mut self.spool else {
            return Ok(());
        };
        let mut bytes = Vec::new();
        for s in &self.pending {
            let body = postcard::to_stdvec(s).expect("an outbox record serialises");
            bytes.extend_from_slice(&framed::record(&body));
        }
        let tmp = spool.path.with_extension("tmp");
        fs::write(&tmp, &bytes)
            .and_then(|()| fs::rename(&tmp, &spool.path))
            .map_err(io_error("rewrite", &spool.path))?;
        spool.file = OpenOptions::new()
            .append(true)
            .open(&spool.path)
            .map_err(io_error("open", &spool.path))?;
        spool.confirmed = 0;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::EpisodeHeader;

    fn episode(env: u32, n: u64) -> Episode {
        Episode {
            header: EpisodeHeader {
                env,
                episode: n,
                ..EpisodeHeader::default()
            },
            start: protocol::Embedding::new(&[0]).unwrap(),
            steps: Vec::new(),
        }
    }

    fn ledger(incarnation: u64, durable: &[(u32, u64)]) -> ActorLedger {
        ActorLedger {
            incarnation,
            ingested: durable.iter().copied().collect(),
            durable: durable.iter().copied().collect(),
        }
    }

    fn unsent(outbox: &Outbox) -> Vec<Vec<u8>> {
        outbox
            .pending
            .iter()
            .skip(outbox.sent)
            .map(|s| s.message.clone())
            .collect()
    }

    fn temp_path(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dtsil-outbox-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir.join("actor-0.outbox")
    }

    #[test]
    fn sends_again_what_was_lost_on_the_way_in_async_runs_only() {
        for resend in [Some(Duration::ZERO), None] {
            let mut outbox = Outbox::open(None, 8).unwrap().resending_after(resend);
            for n in 0..3 {
                outbox.push(&episode(0, n), vec![n as u8]).unwrap();
            }
            outbox.confirm(&ledger(1, &[])).unwrap();
            for _ in 0..3 {
                outbox.mark_sent();
            }
            // Episode 0 arrived and is on disk, 1 arrived, 2 was lost in transit.
            let mut seen = ledger(1, &[(0, 1)]);
            seen.ingested.insert(0, 2);
            outbox.confirm(&seen).unwrap();
            let expected: &[&[u8]] = if resend.is_some() { &[&[2]] } else { &[] };
            assert_eq!(unsent(&outbox), expected, "resend after {resend:?}");
        }
        // Not yet due: nothing goes again.
        let mut outbox = Outbox::open(None, 8)
            .unwrap()
            .resending_after(Some(RESEND_AFTER));
        outbox.push(&episode(0, 0), vec![0]).unwrap();
        outbox.confirm(&ledger(1, &[])).unwrap();
        outbox.mark_sent();
        outbox.confirm(&ledger(1, &[])).unwrap();
        assert!(unsent(&outbox).is_empty());
    }

    #[test]
    fn sends_in_order_forgets_what_is_durable_and_resends_to_a_new_buffer() {
        let mut outbox = Outbox::open(None, 3).unwrap();
        for (env, n) in [(0, 0), (1, 0), (0, 1)] {
            outbox
                .push(&episode(env, n), vec![env as u8, n as u8])
                .unwrap();
        }
        assert!(outbox.is_full());
        outbox.confirm(&ledger(1, &[])).unwrap();
        assert_eq!(unsent(&outbox), [[0, 0], [1, 0], [0, 1]]);
        outbox.mark_sent();
        outbox.mark_sent();
        assert_eq!(unsent(&outbox), [[0, 1]]);
        // Env 1's episode 0 is on disk; env 0's are not.
        outbox.confirm(&ledger(1, &[(1, 1)])).unwrap();
        assert_eq!(outbox.len(), 2);
        assert_eq!(unsent(&outbox), [[0, 1]]);
        assert_eq!(outbox.next_episodes(), BTreeMap::from([(0, 2)]));
        // A new buffer service: what it has not confirmed goes out again, in order.
        outbox.confirm(&ledger(2, &[(0, 1)])).unwrap();
        assert_eq!(unsent(&outbox), [[0, 1]]);
        outbox.mark_sent();
        outbox.confirm(&ledger(2, &[(0, 2), (1, 1)])).unwrap();
        assert!(outbox.is_empty() && unsent(&outbox).is_empty());
    }

    #[test]
    fn a_restarted_actor_finds_its_unconfirmed_episodes_in_the_spool() {
        let path = temp_path("spool");
        let mut outbox = Outbox::open(Some(&path), 100).unwrap();
        for n in 0..4 {
            outbox.push(&episode(0, n), vec![n as u8; 10]).unwrap();
        }
        outbox.confirm(&ledger(1, &[(0, 2)])).unwrap();
        drop(outbox);
        // Killed while writing a fifth: its torn record is cut.
        let mut file = OpenOptions::new().append(true).open(&path).unwrap();
        file.write_all(&framed::record(b"half a record")[..9])
            .unwrap();
        let mut again = Outbox::open(Some(&path), 100).unwrap();
        assert_eq!(again.next_episodes(), BTreeMap::from([(0, 4)]));
        // Not compacted yet, so the confirmed two are back too; the ledger drops them.
        again.confirm(&ledger(1, &[(0, 2)])).unwrap();
        assert_eq!(unsent(&again), [vec![2u8; 10], vec![3u8; 10]]);
        again.push(&episode(0, 4), vec![4; 10]).unwrap();
        drop(again);
        let third = Outbox::open(Some(&path), 100).unwrap();
        assert_eq!(third.len(), 5);
        fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn the_spool_is_rewritten_without_what_is_confirmed() {
        let path = temp_path("compact");
        let mut outbox = Outbox::open(Some(&path), 2 * COMPACT_AFTER).unwrap();
        for n in 0..(COMPACT_AFTER as u64 + 1) {
            outbox.push(&episode(0, n), vec![1; 4]).unwrap();
        }
        let full = fs::metadata(&path).unwrap().len();
        outbox
            .confirm(&ledger(1, &[(0, COMPACT_AFTER as u64)]))
            .unwrap();
        assert_eq!(outbox.len(), 1);
        let compacted = fs::metadata(&path).unwrap().len();
        assert!(compacted * 1000 < full, "{compacted} of {full} bytes");
        outbox
            .push(&episode(0, COMPACT_AFTER as u64 + 1), vec![2; 4])
            .unwrap();
        drop(outbox);
        let again = Outbox::open(Some(&path), 10).unwrap();
        assert_eq!(
            again.next_episodes(),
            BTreeMap::from([(0, COMPACT_AFTER as u64 + 2)])
        );
        assert_eq!(again.len(), 2);
        fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }
}
