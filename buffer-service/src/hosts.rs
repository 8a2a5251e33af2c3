//! Where a run's env steps come from: the host each actor names when it checks in (its
//! ledger request, once a round) and the env steps of its episodes ingested since this start
//! of the service, totalled and as a rate over the last [`HOST_RATE_WINDOW_S`] seconds.

use protocol::{HOST_RATE_WINDOW_S, HostFigures, MAX_HOST_NAME};
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

/// The most actors tracked; check-ins of further actors are not counted, so garbage that
/// happens to decode cannot grow the table without bound.
pub const MAX_ACTORS: usize = 4096;

#[derive(Default)]
struct ActorTally {
    host: String,
    env_steps: u64,
    /// (when, env steps) of the episodes ingested within the window.
    recent: VecDeque<(Instant, u64)>,
    first_episode: Option<Instant>,
}

#[derive(Default)]
pub struct HostTally {
    actors: BTreeMap<u32, ActorTally>,
}

impl HostTally {
    /// Actor `actor` checked in from `host` (cut to [`MAX_HOST_NAME`] bytes: names come off
    /// the wire).
    pub fn name(&mut self, actor: u32, host: &str) {
        if !self.actors.contains_key(&actor) && self.actors.len() >= MAX_ACTORS {
            return;
        }
        let mut host = host.to_owned();
        if host.len() > MAX_HOST_NAME {
            let cut = (0..=MAX_HOST_NAME)
                .rev()
                .find(|&i| host.is_char_boundary(i))
                .unwrap_or(0);
            host.truncate(cut);
        }
        self.actors.entry(actor).or_default().host = host;
    }

    /// An episode of `env_steps` steps of actor `actor` was ingested at `now`; an actor that
    /// has not checked in yet (a user's demonstrations) is not counted.
    pub fn count(&mut self, actor: u32, env_steps: u64, now: Instant) {
        let Some(a) = self.actors.get_mut(&actor) else {
            return;
        };
        a.env_steps += env_steps;
        a.first_episode.get_or_insert(now);
        a.recent.push_back((now, env_steps));
        while a
            .recent
            .front()
            .is_some_and(|&(t, _)| now.duration_since(t) > window())
        {
            a.recent.pop_front();
        }
    }

    /// Per host, by name, at `now`.
    pub fn figures(&self, now: Instant) -> Vec<HostFigures> {
        let mut hosts: BTreeMap<&str, (HostFigures, Option<Instant>)> = BTreeMap::new();
        for (&id, a) in &self.actors {
            let (h, first) = hosts.entry(&a.host).or_insert_with(|| {
                let figures = HostFigures {
                    host: a.host.clone(),
                    ..HostFigures::default()
                };
                (figures, None)
            });
            h.actors.push(id);
            h.env_steps += a.env_steps;
            h.steps_per_s += a
                .recent
                .iter()
                .filter(|&&(t, _)| now.duration_since(t) <= window())
                .map(|&(_, n)| n as f64)
                .sum::<f64>();
            if let Some(t) = a.first_episode {
                *first = Some(first.map_or(t, |f| f.min(t)));
            }
        }
        hosts
            .into_values()
            .map(|(mut h, first)| {
                let span = first.map_or(HOST_RATE_WINDOW_S, |t| {
                    now.duration_since(t).as_secs_f64().min(HOST_RATE_WINDOW_S)
                });
                h.steps_per_s /= span.max(1.0);
                h
            })
            .collect()
    }
}

fn window() -> Duration {
    Duration::from_secs_f64(HOST_RATE_WINDOW_S)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_group_actors_by_host_and_rate_only_the_window() {
        let start = Instant::now();
        let at = |s: u64| start + Duration::from_secs(s);
        let mut tally = HostTally::default();
        tally.name(0, "hub");
        tally.name(1, "east");
        tally.name(2, "east");
        // Demonstrations come from an actor that never checks in: not any host's.
        tally.count(999_999, 500, at(0));
        for s in 0..60 {
            tally.count(0, 100, at(s));
            tally.count(1, 50, at(s));
            if s < 20 {
                tally.count(2, 50, at(s));
            }
        }
        let figures = tally.figures(at(59));
        let names: Vec<&str> = figures.iter().map(|h| h.host.as_str()).collect();
        assert_eq!(names, ["east", "hub"]);
        let (east, hub) = (&figures[0], &figures[1]);
        assert_eq!(east.actors, [1, 2]);
        assert_eq!(east.env_steps, 60 * 50 + 20 * 50);
        assert_eq!(hub.env_steps, 6000);
        // The last 30 s: actor 2 stopped at 20 s, so east brings 50/s, the hub 100/s.
        assert!(
            (hub.steps_per_s - 31.0 * 100.0 / 30.0).abs() < 1e-9,
            "{hub:?}"
        );
        assert!(
            (east.steps_per_s - 31.0 * 50.0 / 30.0).abs() < 1e-9,
            "{east:?}"
        );
        // A host cut off for longer than the window brings nothing.
        let later = tally.figures(at(100));
        assert!(later.iter().all(|h| h.steps_per_s == 0.0), "{later:?}");
        assert_eq!(later[1].env_steps, 6000, "the totals stay");
    }

    #[test]
    fn a_young_host_is_rated_over_its_own_time_and_names_are_bounded() {
        let start = Instant::now();
        let mut tally = HostTally::default();
        tally.name(0, &"é".repeat(100));
        tally.count(0, 100, start);
        tally.count(0, 100, start + Duration::from_secs(10));
        let f = tally.figures(start + Duration::from_secs(10));
        assert!((f[0].steps_per_s - 20.0).abs() < 1e-9, "{f:?}");
        assert!(f[0].host.len() <= MAX_HOST_NAME && !f[0].host.is_empty());
        for actor in 1..2 * MAX_ACTORS as u32 {
            tally.name(actor, "x");
        }
        let actors: usize = tally.figures(start).iter().map(|h| h.actors.len()).sum();
        assert_eq!(actors, MAX_ACTORS);
    }
}
