//! Why the learner stops with an error; each message is one line naming the problem and,
//! where there is one, the fix.

use ipc::IpcError;
use policy::{PolicyConfig, PolicyError};
use protocol::metrics::MetricsError;
use std::path::PathBuf;

/// A file the learner keeps next to its checkpoint could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum StateFileError {
    #[error("cannot read {kind} {}: {source}{fix}", path.display())]
    Read {
        kind: &'static str,
        path: PathBuf,
        source: std::io::Error,
        fix: &'static str,
    },
    #[error("{kind} {} is corrupt ({why}){fix}", path.display())]
    Corrupt {
        kind: &'static str,
        path: PathBuf,
        why: String,
        fix: &'static str,
    },
    #[error("cannot write {kind} {}: {source}", path.display())]
    Write {
        kind: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
}

impl StateFileError {
    /// The same error with another fix: the one for a tool that reads the file rather than
    /// resumes from it.
    pub fn with_fix(self, new: &'static str) -> Self {
        match self {
            StateFileError::Read {
                kind, path, source, ..
            } => StateFileError::Read {
                kind,
                path,
                source,
                fix: new,
            },
            StateFileError::Corrupt {
                kind, path, why, ..
            } => StateFileError::Corrupt {
                kind,
                path,
                why,
                fix: new,
            },
            write @ StateFileError::Write { .. } => write,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    #[error(transparent)]
    Tensorboard(#[from] crate::tensorboard::TensorboardError),
    #[error(transparent)]
    Env(#[from] envs::EnvError),
    #[error(transparent)]
    Device(#[from] policy::DeviceError),
    #[error(transparent)]
    StateFile(#[from] StateFileError),
    #[error("checkpoint {}: {source}", path.display())]
    Policy { path: PathBuf, source: PolicyError },
    #[error(
        "checkpoint {} holds a policy for another env or config ({found:?}, this config needs {needed:?})",
        path.display()
    )]
    CheckpointMismatch {
        path: PathBuf,
        // Boxed: the error stays small on every `Result`.
        found: Box<PolicyConfig>,
        needed: Box<PolicyConfig>,
    },
    #[error("cannot create run folder {}: {source}", path.display())]
    RunFolder {
        path: PathBuf,
        source: std::io::Error,
    },
}
