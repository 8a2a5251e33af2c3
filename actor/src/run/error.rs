//! Why an actor stops with an error; each message is one line naming the problem and, where
//! there is one, the fix.

use ipc::IpcError;
use std::path::PathBuf;
use std::time::Duration;

/// The outbox file could not be read or written.
#[derive(Debug, thiserror::Error)]
#[error("cannot {action} outbox {}: {source}", path.display())]
pub struct OutboxError {
    /// "read", "open", "cut", "write", "rewrite".
    pub action: &'static str,
    pub path: PathBuf,
    pub source: std::io::Error,
}

#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Outbox(#[from] OutboxError),
    #[error(transparent)]
    Env(#[from] envs::EnvError),
    #[error("env {env}: {source}")]
    Step { env: usize, source: envs::StepError },
    #[error("the learner's weights: {0}")]
    Weights(#[from] policy::PolicyError),
    #[error(
        "the learner's policy expects {expected} features per embedding but env {env} gives {found}: start the learner with the same config"
    )]
    FeatureMismatch {
        expected: usize,
        found: usize,
        env: String,
    },
    #[error(
        "the learner's policy reads observation {expected:?} (channels, height, width) but env {env} gives {found:?}: start the learner with the same config"
    )]
    ObservationMismatch {
        expected: Option<[usize; 3]>,
        found: Option<[usize; 3]>,
        env: String,
    },
    #[error(
        "the learner's policy has a {head:?} head but env {env} takes {space:?}: start the learner with the same config"
    )]
    HeadMismatch {
        head: policy::Head,
        space: envs::ActionSpace,
        env: String,
    },
    #[error(
        "no weights{} from the learner within {timeout:?}: is dtsil-learner running for this run?",
        version.map_or(String::new(), |v| format!(" of version {v}"))
    )]
    NoWeights {
        version: Option<u64>,
        timeout: Duration,
    },
}
