//! Learner checkpoints: the trainer (model and optimiser), the counters, the β schedule and
//! the EXP variants' visit counts.
//! Random draws of the learner derive from (run seed, update), so no RNG state is needed.
//!
//! File: a [`protocol::framed`] file under `DTSILLRN` whose body is the postcard of
//! [`LearnerState`].

use crate::count_bonus::VisitCounts;
use crate::error::StateFileError;
use crate::schedule::BetaSchedule;
use protocol::framed::{self, FrameError};
use protocol::run_folder::previous;
use serde::{Deserialize, Serialize};
use std::fs;
use std::path::Path;

use protocol::run_folder::{CHECKPOINT_MAGIC as MAGIC, CHECKPOINT_VERSION as FORMAT_VERSION};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// `policy::Trainer::checkpoint()`.
    pub trainer: Vec<u8>,
    pub updates: u64,
    /// Sync mode: the next round to train on.
    pub round: u64,
    pub beta: BetaSchedule,
    /// Env steps trained on so far.
    pub steps_trained: u64,
    /// N(e) of the count bonus (empty unless the algo has one).
    pub visits: VisitCounts,
}

const KIND: &str = "checkpoint";
const FIX_READ: &str = " (give the checkpoint.bin of a run folder to --resume)";
const FIX_CORRUPT: &str = ": resume from another checkpoint or start without --resume";

/// Writes `state` to `path` atomically; the checkpoint it replaces, if intact, becomes
/// [`previous`], the fallback of [`load`].
pub fn save(path: &Path, state: &LearnerState) -> Result<(), StateFileError> {
    let body = postcard::to_stdvec(state).expect("a learner state serialises");
    let write_error = |path: &Path| {
        let path = path.to_owned();
        move |source| StateFileError::Write {
            kind: KIND,
            path,
            source,
        }
    };
    if read(path).is_ok() {
        fs::rename(path, previous(path)).map_err(write_error(&previous(path)))?;
    }
    framed::write(path, MAGIC, FORMAT_VERSION, &body).map_err(write_error(path))
}

/// Reads the checkpoint at `path`; when it is missing or damaged but its [`previous`] one is
/// intact, that one (with a warning).
pub fn load(path: &Path) -> Result<LearnerState, StateFileError> {
    let error = match read(path) {
        Ok(state) => return Ok(state),
        Err(error) => error,
    };
    let fallback = previous(path);
    match read(&fallback) {
        Ok(state) => {
            tracing::warn!(
                "{error}; resuming from the previous checkpoint {} (update {})",
                fallback.display(),
                state.updates
            );
            Ok(state)
        }
        Err(_) => Err(error),
    }
}

fn read(path: &Path) -> Result<LearnerState, StateFileError> {
    let corrupt = |why: &str| StateFileError::Corrupt {
        kind: KIND,
        path: path.to_owned(),
        why: why.to_owned(),
        fix: FIX_CORRUPT,
    };
    let body = framed::read(path, MAGIC, FORMAT_VERSION).map_err(|e| match e {
        FrameError::Io(source) => StateFileError::Read {
            kind: KIND,
            path: path.to_owned(),
            source,
            fix: FIX_READ,
        },
        FrameError::Damaged(why) if why == "bad header" => {
            corrupt("not a dtsil learner checkpoint")
        }
        FrameError::Damaged(why) => corrupt(&why),
    })?;
    decode(&body).map_err(|why| corrupt(&why))
}

/// A checkpoint from the body of its file.
pub fn decode(body: &[u8]) -> Result<LearnerState, String> {
    postcard::from_bytes(body).map_err(|_| "undecodable".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> LearnerState {
        LearnerState {
            trainer: vec![1, 2, 3],
            updates: 7,
            round: 3,
            beta: BetaSchedule {
                start: 10.0,
                end: 1.0,
                threshold: 0.85,
                switched: true,
            },
            steps_trained: 1234,
            visits: VisitCounts::default(),
        }
    }

    #[test]
    fn round_trips_and_detects_damage() {
        let dir = std::env::temp_dir().join(format!("dtsil-ckpt-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("checkpoint.bin");
        save(&path, &state()).unwrap();
        assert_eq!(load(&path).unwrap(), state());
        let mut bytes = fs::read(&path).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        fs::write(&path, &bytes).unwrap();
        let e = load(&path).unwrap_err().to_string();
        assert!(e.contains("corrupt") && e.contains("checksum"), "{e}");
        fs::write(&path, b"hello").unwrap();
        assert!(
            load(&path)
                .unwrap_err()
                .to_string()
                .contains("not a dtsil learner checkpoint")
        );
        assert!(
            load(&dir.join("missing.bin"))
                .unwrap_err()
                .to_string()
                .contains("cannot read checkpoint")
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_damaged_checkpoint_falls_back_to_the_previous_one() {
        let dir = std::env::temp_dir().join(format!("dtsil-ckpt-prev-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("checkpoint.bin");
        let (first, second) = (
            state(),
            LearnerState {
                updates: 8,
                ..state()
            },
        );
        save(&path, &first).unwrap();
        assert!(!previous(&path).exists(), "nothing to keep yet");
        save(&path, &second).unwrap();
        assert_eq!(load(&path).unwrap(), second);
        // Truncated (a crash of a copy, a full disk elsewhere): the previous one is used.
        let bytes = fs::read(&path).unwrap();
        fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        assert_eq!(load(&path).unwrap(), first);
        // A damaged file is never kept as the fallback.
        save(&path, &second).unwrap();
        assert_eq!(load(&previous(&path)).unwrap(), first);
        fs::remove_file(&path).unwrap();
        assert_eq!(load(&path).unwrap(), first, "a missing checkpoint too");
        fs::remove_file(previous(&path)).unwrap();
        assert!(
            load(&path)
                .unwrap_err()
                .to_string()
                .contains("cannot read checkpoint")
        );
        fs::remove_dir_all(&dir).unwrap();
    }
}
