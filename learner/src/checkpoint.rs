//! Learner checkpoints: the trainer (model and optimiser), the counters and the β schedule.
//! Random draws of the learner derive from (run seed, update), so no RNG state is needed.
//!
//! File: `DTSILLRN`, format version (u32), CRC32 of the body (u32), body length (u64),
//! body = postcard of [`LearnerState`]. Written to a temporary file and renamed.

use crate::schedule::BetaSchedule;
use serde::{Deserialize, Serialize};
use std::fs;
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8; 8] = b"DTSILLRN";
const FORMAT_VERSION: u32 = 1;
const HEADER_LEN: usize = 24;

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
}

pub fn save(path: &Path, state: &LearnerState) -> Result<(), String> {
    let body =
        postcard::to_stdvec(state).map_err(|e| format!("cannot encode a checkpoint: {e}"))?;
    let mut bytes = MAGIC.to_vec();
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    bytes.extend_from_slice(&(body.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&body);
    let tmp = path.with_extension("tmp");
    let write = || -> std::io::Result<()> {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(&bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    };
    write().map_err(|e| format!("cannot write checkpoint {}: {e}", path.display()))
}

pub fn load(path: &Path) -> Result<LearnerState, String> {
    let corrupt = |why: &str| {
        format!(
            "checkpoint {} is corrupt ({why}): resume from another checkpoint or start without --resume",
            path.display()
        )
    };
    let bytes = fs::read(path).map_err(|e| {
        format!(
            "cannot read checkpoint {}: {e} (give the checkpoint.bin of a run folder to --resume)",
            path.display()
        )
    })?;
    if bytes.len() < HEADER_LEN || &bytes[..8] != MAGIC {
        return Err(corrupt("not a dtsil learner checkpoint"));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(corrupt(&format!(
            "format version {version}, expected {FORMAT_VERSION}"
        )));
    }
    let crc = u32::from_le_bytes(bytes[12..16].try_into().expect("4 bytes"));
    let len = u64::from_le_bytes(bytes[16..24].try_into().expect("8 bytes"));
    let body = &bytes[HEADER_LEN..];
    if body.len() as u64 != len {
        return Err(corrupt("truncated"));
    }
    if crc32fast::hash(body) != crc {
        return Err(corrupt("checksum mismatch"));
    }
    postcard::from_bytes(body).map_err(|_| corrupt("undecodable"))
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
        let e = load(&path).unwrap_err();
        assert!(e.contains("corrupt") && e.contains("checksum"), "{e}");
        fs::write(&path, b"hello").unwrap();
        assert!(
            load(&path)
                .unwrap_err()
                .contains("not a dtsil learner checkpoint")
        );
        assert!(
            load(&dir.join("missing.bin"))
                .unwrap_err()
                .contains("cannot read checkpoint")
        );
        fs::remove_dir_all(&dir).unwrap();
    }
}
