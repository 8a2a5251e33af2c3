//! Why the buffer's files could not be used: the errors that stop the service (each naming
//! the file and the fix) and the damage a restart repairs (a log tail cut, a snapshot set
//! aside).

use super::LOG_VERSION;
use crate::buffer::StateError;
use std::io;
use std::path::{Path, PathBuf};

/// Why the buffer's files cannot be used; stops the service. Each message names the file
/// and the fix.
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    #[error("cannot {doing} {}: {source}: check that it exists and this user may read it", path.display())]
    Read {
        doing: &'static str,
        path: PathBuf,
        source: io::Error,
    },
    #[error("cannot {doing} {}: {source}: check that the disk has room and this user may write there", path.display())]
    Write {
        doing: &'static str,
        path: PathBuf,
        source: io::Error,
    },
    #[error("{} is not a dtsil episode log (bad header): point --data-dir at the run's buffer directory, or move the file away to start empty", path.display())]
    NotALog { path: PathBuf },
    #[error("{} has format version {found}, this build reads {LOG_VERSION}: use the dtsil-buffer that wrote it", path.display())]
    LogVersion { path: PathBuf, found: u32 },
    #[error("{} covers {covers} bytes of {} but the log has only {len}: the log was cut by hand; restore it, or move both files away to start empty", snapshot.display(), log.display())]
    LogShorterThanSnapshot {
        snapshot: PathBuf,
        log: PathBuf,
        covers: u64,
        len: u64,
    },
    #[error(
        "cannot encode a snapshot ({0}): the buffer holds a value postcard cannot write, which is a bug of dtsil-buffer"
    )]
    EncodeSnapshot(postcard::Error),
}

/// The error of [`super::Store`]'s operations and of [`super::read_log`].
pub type StoreError = PersistError;

pub(super) fn read_error(
    doing: &'static str,
    path: &Path,
) -> impl FnOnce(io::Error) -> PersistError {
    let path = path.to_owned();
    move |source| PersistError::Read {
        doing,
        path,
        source,
    }
}

pub(super) fn write_error(
    doing: &'static str,
    path: &Path,
) -> impl FnOnce(io::Error) -> PersistError {
    let path = path.to_owned();
    move |source| PersistError::Write {
        doing,
        path,
        source,
    }
}

/// Why the bytes at a position of the log are not a whole, intact record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RecordDamage {
    /// Torn, of an implausible length or failing its checksum, in `protocol::framed`'s words.
    #[error("{0}")]
    Frame(String),
    #[error("undecodable record ({0})")]
    Undecodable(postcard::Error),
}

/// Why a snapshot cannot be used (the log can stand in for it).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SnapshotDamage {
    /// Bad header, other version, torn or failing its checksum, in `protocol::framed`'s words.
    #[error("{0}")]
    Frame(String),
    #[error("undecodable ({0})")]
    Undecodable(postcard::Error),
    /// Intact bytes of a state no buffer could be built on.
    #[error(transparent)]
    Inconsistent(#[from] StateError),
}
