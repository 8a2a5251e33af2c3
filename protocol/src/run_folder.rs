//! The names inside a run folder, which every process of a run (and a restart of it) must
//! agree on: the supervisor writes `config.toml` and reads what the others write, the
//! learner keeps its checkpoint and metrics, the buffer service its log and snapshot, and
//! `dtsil-plot` reads them all back.

use std::path::{Path, PathBuf};

/// The effective config (file plus overrides) every member reads.
pub const CONFIG_FILE: &str = "config.toml";
/// What `dtsil-run` reports at the end.
pub const SUMMARY_FILE: &str = "summary.json";
/// One JSON line per learner update.
pub const METRICS_FILE: &str = "metrics.jsonl";
/// The learner's latest checkpoint (the one before it is [`previous`]).
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";
/// The buffer service's episode log and snapshots.
pub const BUFFER_DIR: &str = "buffer";
/// The learning curves `dtsil-run` draws at the end.
pub const CURVES_FILE: &str = "curves.png";

/// The learner checkpoint's framing ([`crate::framed`]): what a supervisor checks before it
/// resumes a run from it.
pub const CHECKPOINT_MAGIC: &[u8; 8] = b"DTSILLRN";
pub const CHECKPOINT_VERSION: u32 = 2;

/// The previous checkpoint, kept next to `path` as `<path>.prev`.
pub fn previous(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_owned();
    name.push(".prev");
    path.with_file_name(name)
}
