//! What the supervisor sees while a run goes on — the buffer's statistics it polls and the
//! learner's metrics it tails — and the one-line progress display made of them.

use protocol::metrics::{Metrics, MetricsTail};
use protocol::{HostFigures, Stats};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// How often the progress line is printed when stderr is a file (a terminal's is redrawn
/// at every poll).
const LINE_PERIOD: Duration = Duration::from_secs(10);

#[derive(Default)]
pub(crate) struct Progress {
    /// The buffer's latest statistics.
    pub(crate) stats: Option<Stats>,
    /// The best return the polls saw, and the env steps and wall seconds of the poll that
    /// first saw it.
    pub(crate) best: Option<f64>,
    pub(crate) steps_to_best: Option<u64>,
    pub(crate) wall_to_best: Option<f64>,
    /// The learner's updates so far (its last metrics line).
    pub(crate) updates: u64,
    /// Seconds of this start at the latest poll.
    pub(crate) wall_s: f64,
    /// Env steps the buffer held when the supervisor first asked (a continued run's).
    pub(crate) steps_at_start: Option<u64>,
    /// The best return in the metrics file so far and the env steps of its first line: the
    /// moment of a best an earlier start of a continued run reached.
    pub(crate) metrics_best: Option<(f64, u64)>,
    /// Restarts of all members so far.
    pub(crate) restarts: u64,
    /// The last metrics error warned about, so a line that stays unreadable warns once.
    pub(crate) metrics_error: Option<String>,
    /// `run.stop_avg_return`, the target the metrics are checked against.
    pub(crate) stop_avg_return: Option<f64>,
    /// The first metrics line at the target. Taken from the learner's line of each update
    /// rather than from a poll, so a sync run stops at the same update whenever the poll
    /// happens to land.
    pub(crate) target: Option<AtTarget>,
    /// `run.hold_steps`: how long the run goes on past the target.
    pub(crate) hold_steps: u64,
    /// The metrics lines after the target's, while it goes on.
    pub(crate) hold: Option<Hold>,
}

/// What the imitation did after the target (`run.hold_steps`): the average return of the
/// last 40 episodes in each learner metrics line after the one that reached it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Hold {
    /// Env steps from the target's line to the last line read.
    pub env_steps: u64,
    /// Lines (updates) read in them.
    pub updates: u64,
    pub mean_avg_return_last40: f64,
    pub min_avg_return_last40: f64,
    /// The share of those lines at or above the target.
    pub at_target: f64,
}

impl Hold {
    fn add(self, env_steps: u64, avg: f64, reached: bool) -> Hold {
        let n = self.updates as f64;
        Hold {
            env_steps,
            updates: self.updates + 1,
            mean_avg_return_last40: (self.mean_avg_return_last40 * n + avg) / (n + 1.0),
            min_avg_return_last40: self.min_avg_return_last40.min(avg),
            at_target: (self.at_target * n + f64::from(u8::from(reached))) / (n + 1.0),
        }
    }
}

/// The metrics line the run's stop at `run.stop_avg_return` was decided on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AtTarget {
    pub(crate) updates: u64,
    pub(crate) env_steps: u64,
    /// The average that reached the target (the final one, a poll later, may be below it).
    pub(crate) avg_return_last40: f64,
}

impl Progress {
    /// Nothing seen yet; the run ends `hold_steps` env steps after the first update whose
    /// metrics reach `stop_avg_return`.
    pub(crate) fn new(stop_avg_return: Option<f64>, hold_steps: u64) -> Self {
        Self {
            stop_avg_return,
            hold_steps,
            ..Self::default()
        }
    }

    /// The target was reached and, with `run.hold_steps`, held on to for that long: the run
    /// ends.
    pub(crate) fn target_done(&self) -> bool {
        self.target.is_some()
            && (self.hold_steps == 0 || self.hold.is_some_and(|h| h.env_steps >= self.hold_steps))
    }

    /// Takes one poll of the buffer's statistics, `wall_s` seconds into this start.
    pub(crate) fn observe(&mut self, stats: Stats, wall_s: f64) {
        self.wall_s = wall_s;
        self.steps_at_start.get_or_insert(stats.steps);
        if let Some(best) = stats.best
            && self.best.is_none_or(|b| best.ret > b)
        {
            self.best = Some(best.ret);
            self.steps_to_best = Some(stats.steps);
            self.wall_to_best = Some(wall_s);
        }
        self.stats = Some(stats);
    }

    /// Counts the learner's updates, and notes when its best return first rose, from the
    /// lines added to its metrics file since the last call.
    pub(crate) fn read_metrics(&mut self, tail: &mut MetricsTail) {
        let lines = match tail.read_new() {
            Ok(lines) => lines,
            Err(e) => {
                let text = e.to_string();
                if self.metrics_error.as_ref() != Some(&text) {
                    tracing::warn!("{text}");
                    self.metrics_error = Some(text);
                }
                return;
            }
        };
        for m in lines {
            self.updates = m.updates;
            if let (Some(t), Some(avg)) = (self.target, m.avg_return_last40)
                && self.hold_steps > 0
                && m.updates > t.updates
            {
                let reached = self.at_target(&m);
                let empty = Hold {
                    env_steps: 0,
                    updates: 0,
                    mean_avg_return_last40: 0.0,
                    min_avg_return_last40: f64::INFINITY,
                    at_target: 0.0,
                };
                let steps = m.env_steps.saturating_sub(t.env_steps);
                self.hold = Some(self.hold.unwrap_or(empty).add(steps, avg, reached));
            }
            if self.target.is_none()
                && self.at_target(&m)
                && let Some(avg) = m.avg_return_last40
            {
                self.target = Some(AtTarget {
                    updates: m.updates,
                    env_steps: m.env_steps,
                    avg_return_last40: avg,
                });
            }
            if let Some(best) = m.best_return
                && self.metrics_best.is_none_or(|(b, _)| best > b)
            {
                self.metrics_best = Some((best, m.env_steps));
            }
        }
    }

    /// Whether the imitation policy's average return of the last 40 episodes reached
    /// `run.stop_avg_return` in this line (only once imitation is on: exploration's episodes
    /// follow other demonstrations).
    fn at_target(&self, m: &Metrics) -> bool {
        self.stop_avg_return.is_some_and(|t| {
            m.imitation_probability > 0.0 && m.avg_return_last40.is_some_and(|a| a >= t)
        })
    }

    /// Env steps per second of this start.
    pub(crate) fn rate(&self, steps: u64) -> f64 {
        steps.saturating_sub(self.steps_at_start.unwrap_or(0)) as f64 / self.wall_s.max(1e-9)
    }

    /// The progress line; the baselines follow no demonstrations, so theirs has no
    /// imitation probability.
    pub(crate) fn line(&self, imitates: bool) -> String {
        let Some(s) = &self.stats else {
            return "waiting for the buffer service".into();
        };
        let mut line = format!(
            "steps {} ({:.0}/s) | best {} | avg40 {} | distinct {} | updates {}",
            s.steps,
            self.rate(s.steps),
            s.best.map_or("-".into(), |b| format!("{}", b.ret)),
            s.avg_return_last40
                .map_or("-".into(), |a| format!("{a:.2}")),
            s.entries,
            self.updates,
        );
        if let Some(rooms) = s.rooms {
            line.push_str(&format!(" | rooms {rooms}"));
        }
        if imitates {
            line.push_str(&format!(" | imitate p {:.2}", s.imitation_probability));
        }
        if s.hosts.len() > 1 {
            line.push_str(&format!(" | {}", hosts_text(&s.hosts)));
        }
        if self.restarts > 0 {
            line.push_str(&format!(" | restarts {}", self.restarts));
        }
        line
    }
}

/// Each host of a run across hosts, as the progress line shows it: `hub 2 actors 850/s`.
fn hosts_text(hosts: &[HostFigures]) -> String {
    hosts
        .iter()
        .map(|h| {
            format!(
                "{} {} actor{} {:.0}/s",
                h.host,
                h.actors.len(),
                if h.actors.len() == 1 { "" } else { "s" },
                h.steps_per_s
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The progress line on stderr: redrawn in place on a terminal, a plain line now and then
/// on a file.
pub(crate) struct Display {
    tty: bool,
    last_line: Instant,
}

impl Display {
    pub(crate) fn new() -> Self {
        Self {
            tty: std::io::stderr().is_terminal(),
            last_line: Instant::now(),
        }
    }

    pub(crate) fn show(&mut self, line: &str) {
        if self.tty {
            eprint!("\r\x1b[2K{line}");
        } else if self.last_line.elapsed() >= LINE_PERIOD {
            eprintln!("{line}");
            self.last_line = Instant::now();
        }
    }

    /// Ends a redrawn line, so what follows starts on a line of its own.
    pub(crate) fn finish(&self) {
        if self.tty {
            eprintln!();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::metrics::MetricsLog;

    #[test]
    fn updates_and_the_first_moment_of_each_best_come_from_the_metrics() {
        let dir = std::env::temp_dir().join(format!("dtsil-progress-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("metrics.jsonl");
        let mut log = MetricsLog::open(&path).unwrap();
        let line = |updates, env_steps, best_return| Metrics {
            updates,
            env_steps,
            best_return,
            ..Metrics::default()
        };
        log.write(&line(1, 1_000, None)).unwrap();
        log.write(&line(2, 2_000, Some(3.0))).unwrap();
        log.write(&line(3, 3_000, Some(3.0))).unwrap();
        let mut tail = MetricsTail::new(&path);
        let mut p = Progress::default();
        p.read_metrics(&mut tail);
        assert_eq!((p.updates, p.metrics_best), (3, Some((3.0, 2_000))));
        log.write(&line(4, 4_000, Some(5.0))).unwrap();
        p.read_metrics(&mut tail);
        assert_eq!((p.updates, p.metrics_best), (4, Some((5.0, 4_000))));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_target_is_the_first_imitating_update_at_the_average() {
        let dir = std::env::temp_dir().join(format!("dtsil-target-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("metrics.jsonl");
        let mut log = MetricsLog::open(&path).unwrap();
        let line = |updates, avg, imitation_probability| Metrics {
            updates,
            env_steps: updates * 1_000,
            avg_return_last40: Some(avg),
            imitation_probability,
            ..Metrics::default()
        };
        // Exploring at the average does not count; imitating below it neither.
        log.write(&line(1, 8.0, 0.0)).unwrap();
        log.write(&line(2, 7.0, 1.0)).unwrap();
        let mut tail = MetricsTail::new(&path);
        let mut p = Progress::new(Some(7.5), 0);
        p.read_metrics(&mut tail);
        assert_eq!(p.target, None);
        log.write(&line(3, 7.5, 1.0)).unwrap();
        log.write(&line(4, 7.9, 1.0)).unwrap();
        p.read_metrics(&mut tail);
        assert_eq!(
            p.target,
            Some(AtTarget {
                updates: 3,
                env_steps: 3_000,
                avg_return_last40: 7.5
            })
        );
        assert!(p.target_done(), "no hold: the run ends at the target");
        let mut without = Progress::new(None, 0);
        without.read_metrics(&mut MetricsTail::new(&path));
        assert_eq!(without.target, None);
        assert!(!without.target_done());
        // Held for 2,500 env steps past update 3's: the lines after it count, from 3,000 on.
        let mut held = Progress::new(Some(7.5), 2_500);
        let mut tail = MetricsTail::new(&path);
        held.read_metrics(&mut tail);
        assert!(held.target.is_some() && !held.target_done());
        log.write(&line(5, 6.0, 1.0)).unwrap();
        held.read_metrics(&mut tail);
        assert!(!held.target_done(), "2,000 of 2,500 env steps");
        log.write(&line(6, 8.1, 1.0)).unwrap();
        held.read_metrics(&mut tail);
        assert!(held.target_done());
        let hold = held.hold.unwrap();
        assert_eq!((hold.env_steps, hold.updates), (3_000, 3));
        assert!((hold.mean_avg_return_last40 - (7.9 + 6.0 + 8.1) / 3.0).abs() < 1e-9);
        assert_eq!(hold.min_avg_return_last40, 6.0);
        assert!((hold.at_target - 2.0 / 3.0).abs() < 1e-9);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_line_names_each_host_only_when_there_are_several() {
        let host = |name: &str, actors: Vec<u32>, rate| HostFigures {
            host: name.into(),
            actors,
            env_steps: 1_000,
            steps_per_s: rate,
        };
        let mut p = Progress::default();
        let mut stats = Stats {
            hosts: vec![host("hub", vec![0, 1], 850.4)],
            ..Stats::default()
        };
        p.observe(stats.clone(), 1.0);
        assert!(!p.line(true).contains("hub"), "{}", p.line(true));
        stats.hosts.push(host("east", vec![2], 0.0));
        p.observe(stats, 2.0);
        let line = p.line(true);
        assert!(
            line.ends_with("| hub 2 actors 850/s, east 1 actor 0/s"),
            "{line}"
        );
    }

    #[test]
    fn the_line_counts_rooms_only_on_domains_made_of_rooms() {
        let mut p = Progress::default();
        p.observe(Stats::default(), 1.0);
        assert!(!p.line(false).contains("rooms"), "{}", p.line(false));
        p.observe(
            Stats {
                entries: 900,
                rooms: Some(7),
                ..Stats::default()
            },
            2.0,
        );
        let line = p.line(false);
        assert!(
            line.contains("| distinct 900 | updates 0 | rooms 7"),
            "{line}"
        );
    }
}
