//! The one error type of the crate.

use std::fmt;

use crate::PolicyConfig;

/// Why weights or a checkpoint could not be used.
#[derive(Clone, Debug, PartialEq)]
pub enum PolicyError {
    /// The bytes do not start with the expected magic (not a file of this kind).
    BadMagic {
        /// What kind of file was expected ("weights" or "checkpoint").
        expected: &'static str,
    },
    /// The format version is not the one this build reads.
    UnsupportedVersion {
        /// Version found in the bytes.
        found: u32,
        /// Version this build reads and writes.
        supported: u32,
    },
    /// The bytes end before the structure they describe.
    Truncated {
        /// What was being read when the bytes ran out.
        what: &'static str,
    },
    /// The checksum over the contents does not match (bit rot, a torn write).
    ChecksumMismatch,
    /// The weights are for a network of another shape.
    ConfigMismatch {
        /// The engine's configuration (boxed: the error stays small on every `Result`).
        expected: Box<PolicyConfig>,
        /// The configuration stored in the bytes.
        found: Box<PolicyConfig>,
    },
    /// The stored configuration itself is unusable (zero or unknown sizes).
    InvalidConfig(String),
    /// A tensor's stored shape differs from what the configuration implies, or the contents
    /// are otherwise inconsistent.
    Corrupt(String),
}

impl fmt::Display for PolicyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PolicyError::BadMagic { expected } => {
                write!(f, "not a policy {expected} file (bad magic bytes)")
            }
            PolicyError::UnsupportedVersion { found, supported } => write!(
                f,
                "policy format version {found} is not supported (this build reads versions 1 to {supported})"
            ),
            PolicyError::Truncated { what } => {
                write!(f, "policy bytes truncated while reading {what}")
            }
            PolicyError::ChecksumMismatch => {
                write!(f, "policy bytes are corrupt (checksum mismatch)")
            }
            PolicyError::ConfigMismatch { expected, found } => write!(
                f,
                "policy weights are for another network: expected {expected:?}, found {found:?}"
            ),
            PolicyError::InvalidConfig(why) => write!(f, "invalid policy configuration: {why}"),
            PolicyError::Corrupt(why) => write!(f, "policy bytes are corrupt: {why}"),
        }
    }
}

impl std::error::Error for PolicyError {}
