//! TensorBoard's view of a run: every field of every `metrics.jsonl` line as a scalar
//! against env steps, in an event file in the run folder, so `tensorboard --logdir runs/`
//! shows and compares every run while it trains.
//!
//! Hand-written over `prost` and `crc32c` because the crates that write these files either
//! generate their protobuf code with `protoc` at build time (an extra system tool for every
//! build of the learner) or pin an unmaintained protobuf runtime and an old `image`. The
//! format is small: TFRecord framing (length, masked CRC-32C of the length, the record, its
//! masked CRC-32C) around `tensorflow.Event` messages, of which this writes two kinds: the
//! file version first, then one `Summary` of simple values per metrics line.
//!
//! The file mirrors `metrics.jsonl` line for line, across restarts of the learner too: on
//! opening, a record a killed learner left half-written is cut, the summaries already in the
//! file are counted, and the metrics lines past that count are written before the learner
//! goes on. Each line's event is written after its metrics line, so the file never runs
//! ahead of `metrics.jsonl`.

use prost::Message;
use protocol::metrics::Metrics;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// The event file's name starts so; TensorBoard reads the files whose names hold `tfevents`.
pub const EVENTS_PREFIX: &str = "events.out.tfevents.";

/// `tensorflow.Event`, the fields this file uses.
#[derive(Clone, PartialEq, Message)]
struct Event {
    #[prost(double, tag = "1")]
    wall_time: f64,
    #[prost(int64, tag = "2")]
    step: i64,
    #[prost(oneof = "What", tags = "3, 5")]
    what: Option<What>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
enum What {
    #[prost(string, tag = "3")]
    FileVersion(String),
    #[prost(message, tag = "5")]
    Summary(Summary),
}

/// `tensorflow.Summary`.
#[derive(Clone, PartialEq, Message)]
struct Summary {
    #[prost(message, repeated, tag = "1")]
    value: Vec<SummaryValue>,
}

/// `tensorflow.Summary.Value` with its `simple_value` (a member of a oneof, so it is written
/// even when 0: hence `optional`).
#[derive(Clone, PartialEq, Message)]
struct SummaryValue {
    #[prost(string, tag = "1")]
    tag: String,
    #[prost(float, optional, tag = "2")]
    simple_value: Option<f32>,
}

#[derive(Debug, thiserror::Error)]
pub enum TensorboardError {
    #[error("cannot open TensorBoard event file {}: {source}", path.display())]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write TensorBoard event file {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// TFRecord's masked CRC-32C: a CRC of data that holds CRCs is rotated and offset.
fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// One TFRecord: the length, its masked CRC, the record, its masked CRC.
fn frame(record: &[u8]) -> Vec<u8> {
    let len = (record.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(record.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(record);
    out.extend_from_slice(&masked_crc(record).to_le_bytes());
    out
}

/// The whole records at the start of `bytes`, decoded, and the length they take: reading
/// stops at the first record that is cut short or fails its CRC.
fn whole_records(bytes: &[u8]) -> (Vec<Event>, usize) {
    let mut events = Vec::new();
    let mut at = 0;
    while let Some(header) = bytes.get(at..at + 12) {
        let (len, len_crc) = header.split_at(8);
        if masked_crc(len) != u32::from_le_bytes(len_crc.try_into().expect("4 bytes")) {
            break;
        }
        let len = u64::from_le_bytes(len.try_into().expect("8 bytes")) as usize;
        let Some(record) = bytes.get(at + 12..at + 12 + len) else {
            break;
        };
        let Some(crc) = bytes.get(at + 12 + len..at + 16 + len) else {
            break;
        };
        if masked_crc(record) != u32::from_le_bytes(crc.try_into().expect("4 bytes")) {
            break;
        }
        let Ok(event) = Event::decode(record) else {
            break;
        };
        events.push(event);
        at += 16 + len;
    }
    (events, at)
}

/// Every field of a metrics line as TensorBoard scalars: numbers as they are, flags as 0 or
/// 1; fields without a value (`null`) are left out, as TensorBoard has no missing value.
fn scalars(metrics: &Metrics) -> Vec<SummaryValue> {
    let serde_json::Value::Object(fields) = serde_json::to_value(metrics).expect("serialises")
    else {
        unreachable!("metrics serialise as an object")
    };
    fields
        .into_iter()
        .filter_map(|(tag, value)| {
            let value = match value {
                serde_json::Value::Number(n) => n.as_f64()?,
                serde_json::Value::Bool(b) => f64::from(u8::from(b)),
                _ => return None,
            };
            Some(SummaryValue {
                tag,
                simple_value: Some(value as f32),
            })
        })
        .collect()
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The run's event file, kept in step with `metrics.jsonl`.
pub struct TensorboardLog {
    path: PathBuf,
    out: BufWriter<File>,
}

impl TensorboardLog {
    /// Opens the run folder's event file (a new one if it has none) and writes the lines of
    /// `metrics` (the whole of `metrics.jsonl` so far) that it does not hold yet.
    pub fn open(run_dir: &Path, metrics: &[Metrics]) -> Result<Self, TensorboardError> {
        let path = existing_event_file(run_dir).unwrap_or_else(|| {
            run_dir.join(format!(
                "{EVENTS_PREFIX}{:010}.{}.dtsil",
                now() as u64,
                protocol::run::this_host()
            ))
        });
        let open_error = |source| TensorboardError::Open {
            path: path.clone(),
            source,
        };
        let mut events = Vec::new();
        let (file, _) = protocol::framed::open_to_append(&path, "record", |bytes| {
            let whole;
            (events, whole) = whole_records(bytes);
            whole
        })
        .map_err(open_error)?;
        let mut log = Self {
            path,
            out: BufWriter::new(file),
        };
        if events.is_empty() {
            log.write_event(0, What::FileVersion("brain.Event:2".into()))?;
        }
        let held = events
            .iter()
            .filter(|e| matches!(e.what, Some(What::Summary(_))))
            .count();
        if held > metrics.len() {
            tracing::warn!(
                "{} holds {held} summaries, more than the {} metrics lines: left as it is",
                log.path.display(),
                metrics.len()
            );
        }
        for line in metrics.iter().skip(held) {
            log.write(line)?;
        }
        Ok(log)
    }

    /// One metrics line, as one event at its env steps.
    pub fn write(&mut self, metrics: &Metrics) -> Result<(), TensorboardError> {
        let summary = Summary {
            value: scalars(metrics),
        };
        self.write_event(metrics.env_steps as i64, What::Summary(summary))
    }

    fn write_event(&mut self, step: i64, what: What) -> Result<(), TensorboardError> {
        let event = Event {
            wall_time: now(),
            step,
            what: Some(what),
        };
        self.out
            .write_all(&frame(&event.encode_to_vec()))
            .and_then(|_| self.out.flush())
            .map_err(|source| TensorboardError::Write {
                path: self.path.clone(),
                source,
            })
    }
}

/// The run folder's event file: the newest by name when a user has added others.
fn existing_event_file(run_dir: &Path) -> Option<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(run_dir)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(EVENTS_PREFIX))
        })
        .collect();
    files.sort();
    files.pop()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dtsil-tb-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn line(updates: u64) -> Metrics {
        Metrics {
            updates,
            env_steps: 1000 * updates,
            sl_accuracy: updates.is_multiple_of(2).then_some(0.5),
            buffer_away: updates == 3,
            ..Metrics::default()
        }
    }

    fn summaries(dir: &Path) -> Vec<(i64, Vec<SummaryValue>)> {
        let path = existing_event_file(dir).unwrap();
        let (events, _) = whole_records(&std::fs::read(path).unwrap());
        events
            .into_iter()
            .filter_map(|e| match e.what {
                Some(What::Summary(s)) => Some((e.step, s.value)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_masked_crc_is_tensorflows() {
        // CRC-32C("123456789") is 0xE3069283 (RFC 3720); masked as TFRecord masks it.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(
            masked_crc(b"123456789"),
            0xe306_9283u32.rotate_right(15).wrapping_add(0xa282_ead8)
        );
    }

    #[test]
    fn each_line_is_one_event_at_its_env_steps_with_every_field_that_has_a_value() {
        let dir = scratch("fields");
        let mut log = TensorboardLog::open(&dir, &[]).unwrap();
        log.write(&line(2)).unwrap();
        log.write(&line(3)).unwrap();
        let events = summaries(&dir);
        assert_eq!(events.iter().map(|e| e.0).collect::<Vec<_>>(), [2000, 3000]);
        let tag = |i: usize, t: &str| {
            events[i]
                .1
                .iter()
                .find(|v| v.tag == t)
                .and_then(|v| v.simple_value)
        };
        assert_eq!(tag(0, "updates"), Some(2.0));
        assert_eq!(tag(0, "sl_accuracy"), Some(0.5));
        assert_eq!(tag(1, "sl_accuracy"), None, "a null is left out");
        assert_eq!(tag(0, "buffer_away"), Some(0.0));
        assert_eq!(tag(1, "buffer_away"), Some(1.0));
        assert_eq!(tag(1, "policy_loss"), Some(0.0), "a zero is written");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_reopened_file_catches_up_with_the_metrics_and_cuts_a_torn_record() {
        let dir = scratch("reopen");
        let lines: Vec<Metrics> = (1..=5).map(line).collect();
        let mut log = TensorboardLog::open(&dir, &lines[..2]).unwrap();
        log.write(&lines[2]).unwrap();
        drop(log);
        // A learner killed while writing the fourth line's event.
        let path = existing_event_file(&dir).unwrap();
        let mut torn = frame(&Event::default().encode_to_vec());
        torn.truncate(torn.len() - 3);
        std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap()
            .write_all(&torn)
            .unwrap();
        let mut log = TensorboardLog::open(&dir, &lines[..4]).unwrap();
        log.write(&lines[4]).unwrap();
        let steps: Vec<i64> = summaries(&dir).iter().map(|e| e.0).collect();
        assert_eq!(steps, [1000, 2000, 3000, 4000, 5000]);
        let (events, whole) = whole_records(&std::fs::read(&path).unwrap());
        assert_eq!(whole, std::fs::metadata(&path).unwrap().len() as usize);
        assert_eq!(events.len(), 6, "one file version and five summaries");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
