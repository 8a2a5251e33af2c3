//! The run id: every iceoryx2 service of one run shares a prefix made from it, so two runs on
//! one machine never see each other.

use std::fmt;
use std::str::FromStr;

/// Actor processes a run may have (the shared-memory services are sized for them).
pub const MAX_ACTORS: usize = 64;

/// The longest run id accepted (the prefix becomes part of shared-memory file names).
pub const MAX_RUN_ID_LEN: usize = 48;

/// A validated run id: 1 to 48 characters of `A-Z a-z 0-9 _ -`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct RunId(String);

impl RunId {
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 `global.prefix` of this run's services and shared-memory files.
    pub fn prefix(&self) -> String {
        format!("dtsil_{}_", self.0)
    }
}

impl FromStr for RunId {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let ok_char = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
        if s.is_empty() || s.len() > MAX_RUN_ID_LEN || !s.chars().all(ok_char) {
            return Err(format!(
                "run id {s:?} is not valid: use 1 to {MAX_RUN_ID_LEN} characters of A-Z, a-z, 0-9, '_' and '-'"
            ));
        }
        Ok(RunId(s.to_owned()))
    }
}

/// This machine's host name (the kernel's), the default name an actor gives its host in the
/// per-host figures; "localhost" where the kernel does not say.
pub fn this_host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|name| name.trim().to_owned())
        .filter(|name| !name.is_empty())
        .unwrap_or_else(|| "localhost".to_owned())
}

impl fmt::Display for RunId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// A number that differs between two starts of a service (the clock in nanoseconds and
/// the process id), so those who talk to it can tell it restarted.
pub fn incarnation() -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    nanos ^ (u64::from(std::process::id()) << 40)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validates_and_prefixes() {
        let run: RunId = "kdt-seed_3".parse().unwrap();
        assert_eq!(run.prefix(), "dtsil_kdt-seed_3_");
        assert!("".parse::<RunId>().is_err());
        assert!("a/b".parse::<RunId>().is_err());
        assert!("x".repeat(49).parse::<RunId>().is_err());
    }
}
