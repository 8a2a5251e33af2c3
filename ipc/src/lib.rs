//! The one place that opens iceoryx2 services, each with its quality of service: the
//! shared-memory transport of the messages that `protocol` defines. Only the processes of a
//! run link it; an environment or a config never does.
//!
//! Services of a run (all under the run's prefix):
//! - `dtsil/episodes` (publish-subscribe of bytes): actors → buffer, one message per episode;
//! - `dtsil/buffer` (request-response of bytes): actors, learner and probe → buffer;
//! - `dtsil/buffer-wake` (event): whoever sends to the buffer wakes it up;
//! - `dtsil/rollouts` (publish-subscribe of bytes): actors → learner, one message per round;
//! - `dtsil/weights` (publish-subscribe of bytes, latest only): learner → actors.
//!
//! QoS is fixed when a service is created and checked when it is opened, so every process
//! must open it with the same numbers: they live in [`qos`] and nowhere else.
//!
//! - [`endpoint`]: a process joins a run and learns of termination signals;
//! - [`qos`]: the services and their quality of service;
//! - [`ports`]: the typed ends of each service;
//! - [`cleanup`]: what dead processes of a run leave in shared memory.

pub mod cleanup;
pub mod endpoint;
pub mod ports;
pub mod qos;

pub use cleanup::clean_up_run;
pub use endpoint::Endpoint;
pub use ports::{
    BufferClient, BufferServer, EpisodeSender, FramesSender, Receiver, RolloutSender, Wakeup,
    WeightsPublisher, WeightsSubscriber,
};
pub use protocol::run::MAX_ACTORS;

use iceoryx2::prelude::*;
use protocol::{Rejection, RunId};
use std::fmt;
use std::time::Duration;

/// The service kind used for all inter-process traffic.
pub type Ipc = ipc::Service;

/// Why an inter-process operation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IpcError {
    /// No process of the run has created this service.
    #[error(
        "no {} is running for run '{run}' (service {service} does not exist): start it with `{}`",
        qos::owner(service).0,
        qos::owner(service).1.replace("RUN", run)
    )]
    NoService { run: String, service: &'static str },
    /// Nobody answered or took the message in time.
    #[error(
        "nobody answered on {service} of run '{run}' within {waited:?}: is `{}` running?",
        qos::owner(service).1.replace("RUN", run)
    )]
    Timeout {
        run: String,
        service: &'static str,
        waited: Duration,
    },
    /// A termination signal (Ctrl-C, SIGTERM) arrived while waiting.
    #[error("stopped by a termination signal")]
    Terminated,
    /// The answer was not a message of this protocol.
    #[error("the answer was rejected: {0}")]
    BadAnswer(Rejection),
    /// The answer was a message of this protocol, but not one that answers the request.
    #[error("the buffer service answered a {request} request with {answer}")]
    UnexpectedAnswer {
        request: &'static str,
        answer: String,
    },
    /// Processes of the run are alive, so its shared memory is in use.
    #[error("{alive} process(es) of run '{run}' still run: stop them before cleaning up")]
    StillRunning { run: String, alive: usize },
    /// iceoryx2 itself failed.
    #[error("iceoryx2: {0}")]
    Iceoryx(String),
}

pub(crate) fn iox<E: fmt::Debug>(what: &str) -> impl FnOnce(E) -> IpcError + '_ {
    move |e| IpcError::Iceoryx(format!("{what}: {e:?}"))
}

/// Quiets iceoryx2's own log (it reports expected conditions, such as a service that does
/// not exist yet, as errors) unless `DTSIL_IOX_LOG` asks for it.
fn quiet_iceoryx_log() {
    let level = match std::env::var("DTSIL_IOX_LOG").as_deref() {
        Ok("trace") => LogLevel::Trace,
        Ok("debug") => LogLevel::Debug,
        Ok("info") => LogLevel::Info,
        Ok("warn") => LogLevel::Warn,
        Ok("error") => LogLevel::Error,
        _ => LogLevel::Fatal,
    };
    set_log_level(level);
}

/// The iceoryx2 config of a run: the defaults under the run's prefix.
pub(crate) fn run_config(run: &RunId) -> Result<Config, IpcError> {
    quiet_iceoryx_log();
    let mut config = Config::default();
    config.global.prefix = FileName::new(run.prefix().as_bytes()).map_err(iox("run prefix"))?;
    Ok(config)
}
