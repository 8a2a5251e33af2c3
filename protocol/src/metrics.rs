//! The learner's metrics: one [`Metrics`] per update, a JSON line appended to the run
//! folder's `metrics.jsonl` by [`MetricsLog`] and read back by [`read_metrics`] (plots,
//! summaries) or [`MetricsTail`] (the supervisor's progress, while the file grows).
//!
//! Floats are `f64` because the line is what users plot: a loss the trainer computed in f32
//! is widened once, here, so every reader sees the same number.

use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// What one learner update reports.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    // --- where the run stands (from the buffer service's statistics after the update)
    /// Updates so far, this one included.
    pub updates: u64,
    /// Env steps of all episodes the buffer has taken.
    pub env_steps: u64,
    /// Seconds since this start of the learner.
    pub wall_s: f64,
    /// Env steps per second since this start of the learner.
    pub env_steps_per_s: f64,
    pub episodes: u64,
    /// Mean return of the last 40 episodes.
    pub avg_return_last40: Option<f64>,
    /// The best return in the buffer, and the length of its trajectory.
    pub best_return: Option<f64>,
    pub best_length: Option<u32>,
    /// Entries of the buffer (Alg. 2's distinct embeddings).
    pub distinct_embeddings: u64,
    /// Fig. 8's rooms found: distinct rooms among the entries, on the domains made of rooms.
    pub rooms_found: Option<u64>,
    pub imitation_success_last40: Option<f64>,
    /// Alg. 3's probability of an imitation demonstration.
    pub imitation_probability: f64,

    // --- the update's losses (means over its training steps)
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    /// Eq. 3, over the steps that had an SL batch.
    pub sl_loss: f64,
    /// `None` when the update had no SL batch.
    pub sl_accuracy: Option<f64>,
    /// The β the update trained with.
    pub beta: f64,
    pub approx_kl: f64,
    /// KL(behaviour ‖ learner) at the update's start: 0 to rounding in sync mode.
    pub behaviour_kl: f64,
    /// PPO+EXP and DTSIL+EXP: the mean count bonus per step.
    pub count_bonus_mean: Option<f64>,
    /// PPO+SIL only.
    pub sil_policy_loss: Option<f64>,
    pub sil_value_loss: Option<f64>,
    /// PPO+SIL: the fraction of replayed steps whose return beat their value.
    pub sil_better_fraction: Option<f64>,
    pub sil_replay_steps: Option<u64>,
    pub clip_fraction: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,

    // --- the update's input and cost
    /// Mean updates between the weights that acted and the learner's.
    pub policy_lag: f64,
    pub segments: u64,
    pub steps_trained: u64,
    pub rollouts_rejected: u64,
    /// The buffer did not answer during this update: no SL, statistics of before.
    pub buffer_away: bool,
    pub update_s: f64,
}

/// Why metrics could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    #[error("cannot open metrics file {}: {source}", path.display())]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write metrics to {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}: not a metrics line: {source}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        source: serde_json::Error,
    },
}

/// Appends one line per update, flushed per line, so a crash loses at most the line being
/// written.
pub struct MetricsLog {
    path: PathBuf,
    out: BufWriter<File>,
}

impl MetricsLog {
    /// Opens `path` for appending (a resumed run continues its file). A last line that a
    /// killed learner left half-written is cut, so every line stays one JSON object.
    pub fn open(path: &Path) -> Result<Self, MetricsError> {
        Self::open_file(path).map(|(log, _)| log)
    }

    /// [`open`](Self::open), also returning the lines already in the file (read once, for
    /// a writer that mirrors them).
    pub fn open_reading(path: &Path) -> Result<(Self, Vec<Metrics>), MetricsError> {
        let (log, bytes) = Self::open_file(path)?;
        let text = std::str::from_utf8(&bytes).map_err(|e| MetricsError::Open {
            path: path.to_owned(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
        })?;
        let lines = parse_lines(text, path, 0)?;
        Ok((log, lines))
    }

    /// The file opened for appending, and its whole lines' bytes.
    fn open_file(path: &Path) -> Result<(Self, Vec<u8>), MetricsError> {
        let (file, bytes) = crate::framed::open_to_append(path, "line", |text| {
            text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1)
        })
        .map_err(|source| MetricsError::Open {
            path: path.to_owned(),
            source,
        })?;
        let log = Self {
            path: path.to_owned(),
            out: BufWriter::new(file),
        };
        Ok((log, bytes))
    }

    pub fn write(&mut self, metrics: &Metrics) -> Result<(), MetricsError> {
        let line = serde_json::to_string(metrics).expect("metrics serialise");
        writeln!(self.out, "{line}")
            .and_then(|_| self.out.flush())
            .map_err(|source| MetricsError::Write {
                path: self.path.clone(),
                source,
            })
    }
}

/// Every line of a metrics file. An unterminated last line is skipped: the learner appends
/// while it trains, so a reader of a live run may catch one half-written.
pub fn read_metrics(path: &Path) -> Result<Vec<Metrics>, MetricsError> {
    let text = std::fs::read_to_string(path).map_err(|source| MetricsError::Open {
        path: path.to_owned(),
        source,
    })?;
    let whole = text.rfind('\n').map_or(0, |i| i + 1);
    parse_lines(&text[..whole], path, 0)
}

fn parse_lines(text: &str, path: &Path, first_line: usize) -> Result<Vec<Metrics>, MetricsError> {
    text.lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty())
        .map(|(i, line)| {
            serde_json::from_str(line).map_err(|source| MetricsError::Parse {
                path: path.to_owned(),
                line: first_line + i + 1,
                source,
            })
        })
        .collect()
}

/// Reads a growing metrics file piece by piece: each call returns the whole lines that
/// arrived since the last one.
pub struct MetricsTail {
    path: PathBuf,
    offset: u64,
    lines: usize,
}

impl MetricsTail {
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_owned(),
            offset: 0,
            lines: 0,
        }
    }

    /// The new whole lines; none while the file does not exist yet. A line that is not
    /// metrics is skipped with a warning naming it, so one bad line does not hide the rest.
    pub fn read_new(&mut self) -> Result<Vec<Metrics>, MetricsError> {
        let error = |source| MetricsError::Open {
            path: self.path.clone(),
            source,
        };
        let mut file = match File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(error(e)),
        };
        file.seek(SeekFrom::Start(self.offset)).map_err(error)?;
        let mut text = String::new();
        file.read_to_string(&mut text).map_err(error)?;
        let whole = text.rfind('\n').map_or(0, |i| i + 1);
        let mut metrics = Vec::new();
        for line in text[..whole].lines() {
            self.lines += 1;
            if line.trim().is_empty() {
                continue;
            }
            match serde_json::from_str(line) {
                Ok(m) => metrics.push(m),
                Err(source) => tracing::warn!(
                    "{}",
                    MetricsError::Parse {
                        path: self.path.clone(),
                        line: self.lines,
                        source,
                    }
                ),
            }
        }
        self.offset += whole as u64;
        Ok(metrics)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dtsil-metrics-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("metrics.jsonl")
    }

    #[test]
    fn a_half_written_last_line_is_cut_before_appending() {
        let path = scratch("cut");
        let first = Metrics {
            updates: 1,
            ..Metrics::default()
        };
        let line = serde_json::to_string(&first).unwrap();
        std::fs::write(&path, format!("{line}\n{{\"upda")).unwrap();
        let (mut log, before) = MetricsLog::open_reading(&path).unwrap();
        assert_eq!(
            before,
            vec![first.clone()],
            "the whole line, not the cut one"
        );
        let second = Metrics {
            updates: 2,
            sl_accuracy: Some(0.5),
            ..Metrics::default()
        };
        log.write(&second).unwrap();
        assert_eq!(read_metrics(&path).unwrap(), vec![first, second]);
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn a_tail_returns_each_whole_line_once() {
        let path = scratch("tail");
        let mut tail = MetricsTail::new(&path);
        assert!(tail.read_new().unwrap().is_empty(), "no file yet");
        let mut log = MetricsLog::open(&path).unwrap();
        let line = |updates| Metrics {
            updates,
            ..Metrics::default()
        };
        log.write(&line(1)).unwrap();
        log.write(&line(2)).unwrap();
        assert_eq!(tail.read_new().unwrap(), vec![line(1), line(2)]);
        // A line still being written is left for the next call; a bad line is skipped.
        let mut file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        file.write_all(b"not metrics\n{\"updates\":3").unwrap();
        assert!(tail.read_new().unwrap().is_empty());
        drop(file);
        log.write(&line(4)).unwrap();
        let rest = tail.read_new().unwrap();
        assert_eq!(
            rest.len(),
            0,
            "the torn line and the next form one bad line"
        );
        log.write(&line(5)).unwrap();
        assert_eq!(tail.read_new().unwrap(), vec![line(5)]);
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn a_line_that_is_not_metrics_names_its_file_and_line() {
        let path = scratch("bad");
        let good = serde_json::to_string(&Metrics::default()).unwrap();
        std::fs::write(&path, format!("{good}\n{{\"updates\": \"many\"}}\n")).unwrap();
        let error = read_metrics(&path).unwrap_err().to_string();
        assert!(error.contains("metrics.jsonl:2:"), "{error}");
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }
}
