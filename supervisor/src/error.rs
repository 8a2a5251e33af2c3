//! Why a run could not start or had to stop: each message is one line that names the file,
//! binary or process at fault and, where there is one, the fix.

use std::path::PathBuf;
use std::process::ExitStatus;

#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// The config file or an override is wrong (the message names the key).
    #[error(transparent)]
    Config(#[from] experiment::config::ConfigError),
    /// No valid run id follows from the run folder's name.
    #[error("{0}: name the run with --run")]
    RunId(String),
    /// The effective config cannot be written as TOML for the members.
    #[error("cannot write the effective config as TOML: {0}")]
    ConfigText(#[from] toml::ser::Error),
    /// The effective config, written for the members, does not read back as itself.
    #[error("the effective config does not read back as written: {0}")]
    ConfigRoundTrip(String),
    /// The env cannot be made from the config (unknown name, malformed map).
    #[error("the config's env cannot be made: {0}")]
    Env(#[source] envs::EnvError),
    /// The user's demonstrations could not be replayed or sent; the run is stopped.
    #[error("the demonstrations of --demos: {why}")]
    Demos { why: String },
    #[error("cannot find the folder of this executable, where the member binaries are: {0}")]
    BinDir(std::io::Error),
    /// This host's actor ids do not fit in the run's actors.
    #[error(
        "actors {first} … {} on this host do not fit in the run's actors.count = {total}: set --actors to the run's total across hosts, --first-actor and --host-actors to this host's part",
        (first + count).saturating_sub(1)
    )]
    HostActors {
        first: usize,
        count: usize,
        total: usize,
    },
    /// The config's `learner.device` cannot be used (the learner said why).
    #[error("{why}")]
    Device { why: String },
    /// A member binary is not next to `dtsil-run`.
    #[error(
        "{} is missing or not executable: build the binaries with `cargo build --release --workspace --bins`",
        path.display()
    )]
    MissingBinary { path: PathBuf },
    /// The run folder's checkpoint and the one before it are both damaged.
    #[error(
        "checkpoint {} is corrupt ({why}), and so is the one before it: move both away to start this run folder afresh, or continue another run folder",
        path.display()
    )]
    CorruptCheckpoint { path: PathBuf, why: String },
    #[error("cannot create run folder {}: {source}; pass a writable folder with --run-dir", path.display())]
    CreateRunFolder {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot start {}: {source}", path.display())]
    Start {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The supervisor's own connection to the run's shared memory.
    #[error(transparent)]
    Ipc(#[from] ipc::IpcError),
    #[error("cannot tell whether {name} still runs: {source}")]
    Wait {
        name: String,
        source: std::io::Error,
    },
    /// A member of a sync run died: a restart would break the run's reproducibility.
    #[error(
        "{name} exited ({status}): {last} (see {}); sync runs are not restarted",
        log.display()
    )]
    DiedInSyncRun {
        name: String,
        status: ExitStatus,
        last: String,
        log: PathBuf,
    },
    /// A member died too often within the crash window.
    #[error(
        "{name} exited {deaths} times within {window_s}s, last ({status}): {last} (see {}); the run is stopped",
        log.display()
    )]
    KeepsDying {
        name: String,
        deaths: usize,
        window_s: u64,
        status: ExitStatus,
        last: String,
        log: PathBuf,
    },
}
