//! Which episodes of each actor the buffer holds: no finished episode lost, none counted
//! twice. Each (actor, env) numbers its episodes 0, 1, 2, …; the buffer takes them in that
//! order, drops one it already has (an actor's resend after a restart), turns away one that
//! comes before an earlier one (lost on the way: the actor's outbox sends both again, in
//! order) and tells actors how far their episodes are ingested and how far durable, so an
//! actor can forget what is on disk and resend the rest.

use protocol::{ActorLedger, EpisodeHeader, Rejection};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How long an (actor, env) may keep sending episodes past a missing one before the buffer
/// gives the missing ones up and takes the later ones: long past the outbox's resend (30 s),
/// so only episodes no actor holds any more (an outbox lost with its host) are given up.
pub const GAP_GIVE_UP: Duration = Duration::from_secs(300);

#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ledger {
    /// (actor, env) → episodes ingested (the next episode number expected).
    ingested: BTreeMap<(u32, u32), u64>,
    /// (actor, env) → episodes fsync'd to the log; not in snapshots (everything a snapshot
    /// covers is durable).
    #[serde(skip)]
    durable: BTreeMap<(u32, u32), u64>,
    /// (actor, env) → the next episode expected and since when later ones have come
    /// instead.
    #[serde(skip)]
    waiting: BTreeMap<(u32, u32), (u64, Instant)>,
}

impl Ledger {
    /// Whether an episode with this header is taken at `now`: not one the buffer has, and
    /// the next one of its (actor, env) — or, once its predecessors have been missing for
    /// [`GAP_GIVE_UP`], any later one (the gap is logged and skipped).
    pub fn admit(&mut self, header: &EpisodeHeader, now: Instant) -> Result<(), Rejection> {
        if self.has(header) {
            return Err(Rejection::Duplicate);
        }
        let slot = (header.actor, header.env);
        let next = self.ingested.get(&slot).copied().unwrap_or(0);
        if header.episode == next {
            self.waiting.remove(&slot);
            return Ok(());
        }
        let since = match self.waiting.get(&slot) {
            Some(&(expected, since)) if expected == next => since,
            _ => {
                self.waiting.insert(slot, (next, now));
                now
            }
        };
        if now.duration_since(since) < GAP_GIVE_UP {
            return Err(Rejection::OutOfOrder);
        }
        tracing::warn!(
            "actor {}'s env {}: episodes {next}…{} missing for {} s, given up",
            header.actor,
            header.env,
            header.episode - 1,
            GAP_GIVE_UP.as_secs()
        );
        self.waiting.remove(&slot);
        Ok(())
    }

    /// True if an episode with this header is already in the buffer.
    pub fn has(&self, header: &EpisodeHeader) -> bool {
        self.ingested
            .get(&(header.actor, header.env))
            .is_some_and(|&n| header.episode < n)
    }

    /// Notes an ingested episode. A gap (episodes an actor never finished, such as the one
    /// it was in when it was killed) is skipped over.
    pub fn note(&mut self, header: &EpisodeHeader) {
        let next = self.ingested.entry((header.actor, header.env)).or_default();
        *next = (*next).max(header.episode + 1);
    }

    /// Everything noted so far is on disk now.
    pub fn mark_durable(&mut self) {
        self.durable.clone_from(&self.ingested);
    }

    /// What actor `actor` is told.
    pub fn of_actor(&self, actor: u32, incarnation: u64) -> ActorLedger {
        let envs = |map: &BTreeMap<(u32, u32), u64>| {
            map.range((actor, 0)..=(actor, u32::MAX))
                .map(|(&(_, env), &n)| (env, n))
                .collect()
        };
        ActorLedger {
            incarnation,
            ingested: envs(&self.ingested),
            durable: envs(&self.durable),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(actor: u32, env: u32, episode: u64) -> EpisodeHeader {
        EpisodeHeader {
            actor,
            env,
            episode,
            ..EpisodeHeader::default()
        }
    }

    #[test]
    fn episodes_are_taken_in_order_and_a_gap_only_after_the_give_up() {
        let t0 = Instant::now();
        let mut ledger = Ledger::default();
        let admit = |l: &mut Ledger, episode, secs| {
            let h = header(1, 0, episode);
            let verdict = l.admit(&h, t0 + Duration::from_secs(secs));
            if verdict.is_ok() {
                l.note(&h);
            }
            verdict
        };
        assert_eq!(admit(&mut ledger, 0, 0), Ok(()));
        assert_eq!(admit(&mut ledger, 0, 0), Err(Rejection::Duplicate));
        // Episode 1 lost on the way: 2 and 3 wait for it, then all come in order.
        assert_eq!(admit(&mut ledger, 2, 1), Err(Rejection::OutOfOrder));
        assert_eq!(admit(&mut ledger, 3, 2), Err(Rejection::OutOfOrder));
        assert_eq!(admit(&mut ledger, 1, 31), Ok(()));
        assert_eq!(admit(&mut ledger, 2, 32), Ok(()));
        assert_eq!(admit(&mut ledger, 3, 33), Ok(()));
        // Episodes 4 and 5 never come: 6 is turned away until they have been missing for
        // GAP_GIVE_UP, counted from the first that came instead of them.
        let give_up = GAP_GIVE_UP.as_secs();
        assert_eq!(admit(&mut ledger, 6, 100), Err(Rejection::OutOfOrder));
        assert_eq!(
            admit(&mut ledger, 6, 99 + give_up),
            Err(Rejection::OutOfOrder)
        );
        assert_eq!(admit(&mut ledger, 6, 100 + give_up), Ok(()));
        assert_eq!(admit(&mut ledger, 7, 101 + give_up), Ok(()));
        assert_eq!(
            admit(&mut ledger, 5, 102 + give_up),
            Err(Rejection::Duplicate)
        );
        // Another env's episodes wait on nothing of this one's.
        assert_eq!(ledger.admit(&header(1, 1, 0), t0), Ok(()));
    }

    #[test]
    fn duplicates_are_known_and_gaps_skipped() {
        let mut ledger = Ledger::default();
        assert!(!ledger.has(&header(1, 0, 0)));
        ledger.note(&header(1, 0, 0));
        ledger.note(&header(1, 0, 1));
        assert!(ledger.has(&header(1, 0, 0)) && ledger.has(&header(1, 0, 1)));
        assert!(!ledger.has(&header(1, 0, 2)));
        // Other envs and actors count on their own.
        assert!(!ledger.has(&header(1, 1, 0)) && !ledger.has(&header(0, 0, 0)));
        ledger.note(&header(1, 0, 5));
        assert!(ledger.has(&header(1, 0, 3)) && !ledger.has(&header(1, 0, 6)));
    }

    #[test]
    fn an_actor_sees_its_own_envs_and_what_is_durable() {
        let mut ledger = Ledger::default();
        ledger.note(&header(0, 3, 0));
        ledger.note(&header(1, 0, 0));
        ledger.note(&header(1, 2, 4));
        ledger.note(&header(2, 0, 9));
        assert_eq!(ledger.of_actor(1, 7).durable, BTreeMap::new());
        ledger.mark_durable();
        ledger.note(&header(1, 2, 5));
        let view = ledger.of_actor(1, 7);
        assert_eq!(view.incarnation, 7);
        assert_eq!(view.ingested, BTreeMap::from([(0, 1), (2, 6)]));
        assert_eq!(view.durable, BTreeMap::from([(0, 1), (2, 5)]));
        assert_eq!(
            ledger.of_actor(5, 7),
            ActorLedger {
                incarnation: 7,
                ..ActorLedger::default()
            }
        );
    }
}
