//! Which episodes of each actor the buffer holds: no finished episode lost, none counted
//! twice. Each (actor, env) numbers its episodes 0, 1, 2, …; the buffer takes them in that
//! order, drops one it already has (an actor's resend after a restart) and tells actors how
//! far their episodes are ingested and how far durable, so an actor can forget what is on
//! disk and resend the rest.

use protocol::{ActorLedger, EpisodeHeader};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ledger {
    /// (actor, env) → episodes ingested (the next episode number expected).
    ingested: BTreeMap<(u32, u32), u64>,
    /// (actor, env) → episodes fsync'd to the log; not in snapshots (everything a snapshot
    /// covers is durable).
    #[serde(skip)]
    durable: BTreeMap<(u32, u32), u64>,
}

impl Ledger {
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
