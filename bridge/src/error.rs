//! Why a bridge stopped.

use ipc::IpcError;

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The endpoint is not one zenoh can listen on or connect to.
    #[error(
        "endpoint {endpoint:?} is not valid: {why} (write it as tcp/HOST:PORT, e.g. tcp/127.0.0.1:7447)"
    )]
    BadEndpoint { endpoint: String, why: String },
    /// Listening beyond this host without credentials would let anyone feed the run.
    #[error(
        "refusing to listen on {endpoint} without credentials: anyone who reaches it could publish episodes and read weights; set cluster.user and cluster.password_file in the run config, or listen on 127.0.0.1"
    )]
    OpenWithoutCredentials { endpoint: String },
    /// The password file could not be read or is empty.
    #[error(
        "password file {path}: {why} (cluster.password_file: a file whose first line is the password)"
    )]
    PasswordFile { path: String, why: String },
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("{action} {path}: {source}")]
    Io {
        action: &'static str,
        path: String,
        source: std::io::Error,
    },
}

pub(crate) fn zenoh_error<E: std::fmt::Display>(
    what: &'static str,
) -> impl FnOnce(E) -> BridgeError {
    move |e| BridgeError::Zenoh(format!("{what}: {e}"))
}
