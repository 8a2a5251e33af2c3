//! Which weights an actor acts by: waiting for the learner's, and async mode's bound on how
//! far the actor may run ahead of them.

use super::error::ActorError;
use experiment::config::ExperimentConfig;
use ipc::{Endpoint, WeightsSubscriber};
use protocol::Weights;
use std::time::{Duration, Instant};

/// Async mode's bounded staleness: before round `next_round`, the weights must have seen
/// the updates that all rounds up to `next_round − max_rounds_ahead` of every actor feed
/// (`batch_segments` segments per update, `trained_envs` per round and actor). `None` when
/// no wait is needed yet.
pub fn staleness_bound(config: &ExperimentConfig, next_round: u64) -> Option<u64> {
    let ahead = config.actors.max_rounds_ahead as u64;
    let rounds = next_round.checked_sub(ahead)?;
    let segments = rounds * (config.actors.count * config.actors.trained_envs()) as u64;
    let updates = segments / config.ppo.batch_segments as u64;
    (updates > 0).then_some(updates)
}

/// Waits for weights: any (when `at_least` is None and `timeout` is zero, just looks), or
/// at least version `at_least`, or any of a learner other than `incarnation` (restarted).
/// `None` when a termination signal came first.
pub fn wait_for_weights(
    endpoint: &Endpoint,
    weights: &WeightsSubscriber,
    incarnation: Option<u64>,
    at_least: Option<u64>,
    timeout: Duration,
) -> Result<Option<Weights>, ActorError> {
    let started = Instant::now();
    let mut newest: Option<Weights> = None;
    loop {
        if let Some(w) = weights.latest()? {
            newest = Some(w);
        }
        let enough = match (&newest, at_least) {
            (Some(w), _) if incarnation.is_some_and(|i| i != w.incarnation) => true,
            (Some(w), Some(v)) => w.version >= v,
            (Some(_), None) => true,
            (None, _) => false,
        };
        if enough || (timeout.is_zero() && at_least.is_none()) {
            return Ok(newest);
        }
        if started.elapsed() >= timeout {
            return Err(ActorError::NoWeights {
                version: at_least,
                timeout,
            });
        }
        if !endpoint.sleep_while_running(Duration::from_millis(1)) {
            return Ok(None);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actors_run_at_most_the_allowed_rounds_ahead() {
        let mut config = ExperimentConfig::default();
        config.actors.count = 2;
        config.actors.envs = 16;
        config.ppo.batch_segments = 32;
        config.actors.max_rounds_ahead = 2;
        // One update per round of both actors: round r needs the updates of rounds < r − 1.
        assert_eq!(staleness_bound(&config, 0), None);
        assert_eq!(staleness_bound(&config, 2), None);
        assert_eq!(staleness_bound(&config, 3), Some(1));
        assert_eq!(staleness_bound(&config, 10), Some(8));
        config.actors.count = 1;
        assert_eq!(staleness_bound(&config, 10), Some(4));
        // Only the trained envs' segments feed updates: a quarter of them, a quarter of the
        // updates per round.
        config.actors.count = 2;
        config.actors.envs = 64;
        config.actors.trained_envs = Some(16);
        assert_eq!(staleness_bound(&config, 10), Some(8));
        config.actors.trained_envs = Some(4);
        assert_eq!(staleness_bound(&config, 10), Some(2));
    }
}
