//! `summary.json`: what a run reached and how it ended, read by `dtsil-plot table`, the
//! deploy scripts and the system tests by key.

use crate::members::Member;
use crate::progress::Progress;
use crate::{Plan, SupervisorError};
use protocol::{HostFigures, Stats, run_folder};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Why the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum End {
    #[serde(rename = "step budget")]
    Budget,
    #[serde(rename = "target return")]
    Target,
    #[serde(rename = "interrupt")]
    Interrupted,
    /// An actor host's hub stopped answering for `cluster.hub_timeout_s` (its run ended,
    /// or the link has been cut that long).
    #[serde(rename = "hub stopped answering")]
    HubGone,
}

/// The run's summary. Fields are in name order, so the file lists its keys sorted.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Actor processes.
    pub actors: usize,
    pub algo: &'static str,
    /// At the end: the buffer's last statistics.
    pub avg_return_last40: Option<f64>,
    /// The average the stop at `run.stop_avg_return` was decided on (the final one, read a
    /// poll later, can be below it); none when the run did not stop at the target.
    pub avg_return_last40_at_target: Option<f64>,
    pub best_return: Option<f64>,
    /// Entries of the buffer (Alg. 2's distinct embeddings).
    pub distinct_embeddings: Option<u64>,
    pub ended_by: End,
    pub env: String,
    pub env_steps: u64,
    /// Env steps the buffer held at this start (those of a continued run's earlier starts).
    pub env_steps_at_start: Option<u64>,
    /// Env steps per second of this start.
    pub env_steps_per_s: f64,
    pub episodes: Option<u64>,
    /// With `run.hold_steps`: the average return of the last 40 episodes after the target
    /// (null without it, or when the target was not reached).
    pub hold: Option<crate::progress::Hold>,
    /// Per host, what its actors brought since the buffer service's last start (a run
    /// across hosts names several).
    pub hosts: Option<Vec<HostFigures>>,
    pub imitation_success_last40: Option<f64>,
    /// Messages the buffer dropped, by reason (duplicates: resends after restarts).
    pub rejected: Option<BTreeMap<String, u64>>,
    /// Restarts by member name.
    pub restarts: BTreeMap<String, u64>,
    /// Fig. 8's rooms found, on the domains made of rooms.
    pub rooms_found: Option<u64>,
    pub seed: u64,
    /// Env steps at which the run first had its final best return.
    pub steps_to_best: Option<u64>,
    /// Env steps of the first update whose metrics reached `run.stop_avg_return` (the run
    /// stops within a poll of it); none when it was not reached.
    pub steps_to_target: Option<u64>,
    pub sync: bool,
    /// The learner's updates.
    pub updates: u64,
    /// The first update at `run.stop_avg_return`.
    pub updates_to_target: Option<u64>,
    /// Seconds of this start.
    pub wall_s: f64,
    /// Seconds into this start at which it first had its final best return; none when an
    /// earlier start of a continued run reached it.
    pub wall_s_to_best: Option<f64>,
}

impl Summary {
    /// The summary of a run that ended by `end`, with the buffer's final statistics.
    pub(crate) fn new(
        plan: &Plan,
        end: End,
        p: &Progress,
        stats: Option<&Stats>,
        members: &[Member],
    ) -> Self {
        let env_steps = stats.map_or(0, |s| s.steps);
        let best_return = stats.and_then(|s| s.best.map(|b| b.ret));
        let (steps_to_best, wall_s_to_best) = when_best_reached(p, best_return);
        Self {
            actors: plan.config.actors.count,
            algo: plan.config.run.algo.name(),
            avg_return_last40: stats.and_then(|s| s.avg_return_last40),
            avg_return_last40_at_target: p.target.map(|t| t.avg_return_last40),
            best_return,
            distinct_embeddings: stats.map(|s| s.entries),
            ended_by: end,
            env: plan.config.env.name.clone(),
            env_steps,
            env_steps_at_start: p.steps_at_start,
            env_steps_per_s: p.rate(env_steps),
            episodes: stats.map(|s| s.episodes),
            hold: p.hold,
            hosts: stats.map(|s| s.hosts.clone()),
            imitation_success_last40: stats.and_then(|s| s.imitation_success_last40),
            rejected: stats.map(|s| s.rejected.clone()),
            restarts: members
                .iter()
                .map(|m| (m.role.name(), m.restarts))
                .collect(),
            rooms_found: stats.and_then(|s| s.rooms),
            seed: plan.config.run.seed,
            steps_to_best,
            steps_to_target: p.target.map(|t| t.env_steps),
            sync: plan.config.run.sync,
            updates: p.updates,
            updates_to_target: p.target.map(|t| t.updates),
            wall_s: p.wall_s,
            wall_s_to_best,
        }
    }

    /// Pretty-printed JSON, as in the file.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a summary serialises")
    }

    /// Writes `summary.json` into `run_dir`.
    pub(crate) fn write(&self, run_dir: &Path) -> Result<(), SupervisorError> {
        let path = run_dir.join(run_folder::SUMMARY_FILE);
        std::fs::write(&path, format!("{}\n", self.to_json()))
            .map_err(|source| SupervisorError::Write { path, source })
    }
}

/// Env steps and wall seconds (of this start) at which the run first had its final best
/// return `best`. Both the supervisor's polls and the learner's metrics see a new best a
/// little after it happened, so the earlier of the two counts; a best that an earlier start
/// of a continued run reached has steps from the metrics and no wall time of this start.
fn when_best_reached(p: &Progress, best: Option<f64>) -> (Option<u64>, Option<f64>) {
    let from_metrics = p
        .metrics_best
        .filter(|&(b, _)| best.is_some_and(|best| b >= best))
        .map(|(_, steps)| steps);
    let steps = match (p.steps_to_best, from_metrics) {
        (Some(polled), Some(logged)) => Some(polled.min(logged)),
        (polled, logged) => polled.or(logged),
    };
    let before_this_start = steps
        .zip(p.steps_at_start)
        .is_some_and(|(steps, start)| steps < start);
    (steps, p.wall_to_best.filter(|_| !before_this_start))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_of_an_earlier_start_keeps_its_moment() {
        // A fresh run: the poll saw the best at 5,000, the metrics at 6,144.
        let fresh = Progress {
            steps_at_start: Some(100),
            steps_to_best: Some(5_000),
            wall_to_best: Some(4.0),
            metrics_best: Some((8.0, 6_144)),
            ..Progress::default()
        };
        assert_eq!(
            when_best_reached(&fresh, Some(8.0)),
            (Some(5_000), Some(4.0))
        );
        // Continued at 2M with the best from 500k: the first poll sees it at once.
        let continued = Progress {
            steps_at_start: Some(2_000_000),
            steps_to_best: Some(2_000_000),
            wall_to_best: Some(1.0),
            metrics_best: Some((800.0, 500_000)),
            ..Progress::default()
        };
        assert_eq!(
            when_best_reached(&continued, Some(800.0)),
            (Some(500_000), None)
        );
        // A better return found after the continuation: this start's moment.
        let improved = Progress {
            steps_to_best: Some(2_400_000),
            wall_to_best: Some(300.0),
            metrics_best: Some((1_100.0, 2_401_024)),
            ..continued
        };
        assert_eq!(
            when_best_reached(&improved, Some(1_100.0)),
            (Some(2_400_000), Some(300.0))
        );
        // Metrics behind the final best (its line not written yet): the poll alone.
        assert_eq!(
            when_best_reached(&improved, Some(1_200.0)),
            (Some(2_400_000), Some(300.0))
        );
    }

    #[test]
    fn the_summary_has_the_keys_its_readers_look_up() {
        let summary = Summary {
            actors: 2,
            algo: "dtsil",
            avg_return_last40: None,
            avg_return_last40_at_target: None,
            best_return: Some(8.0),
            distinct_embeddings: Some(40),
            ended_by: End::Interrupted,
            env: "key-door-treasure".into(),
            env_steps: 3_000,
            env_steps_at_start: Some(0),
            env_steps_per_s: 1_500.0,
            episodes: Some(30),
            hold: None,
            hosts: Some(Vec::new()),
            imitation_success_last40: None,
            rejected: Some(BTreeMap::new()),
            restarts: BTreeMap::from([("learner".to_owned(), 1)]),
            rooms_found: Some(3),
            seed: 0,
            steps_to_best: Some(2_000),
            steps_to_target: None,
            sync: false,
            updates: 3,
            updates_to_target: None,
            wall_s: 2.0,
            wall_s_to_best: None,
        };
        let text = summary.to_json();
        // The top-level keys in the order the file has them.
        let keys: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix("  \""))
            .filter_map(|l| l.split_once('"').map(|(key, _)| key))
            .collect();
        assert_eq!(
            keys,
            [
                "actors",
                "algo",
                "avg_return_last40",
                "avg_return_last40_at_target",
                "best_return",
                "distinct_embeddings",
                "ended_by",
                "env",
                "env_steps",
                "env_steps_at_start",
                "env_steps_per_s",
                "episodes",
                "hold",
                "hosts",
                "imitation_success_last40",
                "rejected",
                "restarts",
                "rooms_found",
                "seed",
                "steps_to_best",
                "steps_to_target",
                "sync",
                "updates",
                "updates_to_target",
                "wall_s",
                "wall_s_to_best",
            ]
        );
        let value: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(value["ended_by"], "interrupt");
        assert_eq!(value["restarts"]["learner"], 1);
        assert!(value["wall_s_to_best"].is_null());
    }
}
