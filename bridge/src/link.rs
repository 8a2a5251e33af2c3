//! The zenoh session of a bridge: the hub listens (zenoh's router mode), an actor host
//! connects to it (a peer that listens on nothing) and keeps reconnecting while the hub
//! is away. Multicast
//! scouting is off: a bridge talks to the one endpoint it is given and to nothing it finds.
//!
//! With credentials, zenoh's user/password authentication guards the link: the hub accepts
//! only peers that present them (its dictionary is written beside the run, readable by its
//! owner only); without them, the hub listens on loopback only.

use crate::error::{BridgeError, zenoh_error};
use std::path::{Path, PathBuf};
use zenoh::{Config, Session, Wait};

/// The user and password every host of a run presents.
#[derive(Clone, PartialEq, Eq)]
pub struct Credentials {
    pub user: String,
    pub password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Credentials {{ user: {:?}, password: <hidden> }}",
            self.user
        )
    }
}

impl Credentials {
    /// `user` with the password on the first line of `password_file`.
    pub fn read(user: &str, password_file: &Path) -> Result<Self, BridgeError> {
        let bad = |why: String| BridgeError::PasswordFile {
            path: password_file.display().to_string(),
            why,
        };
        let text = std::fs::read_to_string(password_file).map_err(|e| bad(e.to_string()))?;
        let password = text.lines().next().unwrap_or("").trim().to_owned();
        if password.is_empty() {
            return Err(bad("its first line is empty".into()));
        }
        if user.is_empty() || user.contains(':') {
            return Err(bad(format!("user {user:?} must be non-empty, without ':'")));
        }
        Ok(Self {
            user: user.to_owned(),
            password,
        })
    }
}

/// How a bridge reaches the run's other hosts.
#[derive(Debug, Clone)]
pub struct Link {
    /// A zenoh endpoint, `tcp/HOST:PORT`.
    pub endpoint: String,
    pub credentials: Option<Credentials>,
}

impl Link {
    /// The hub's session, listening on the endpoint. The credentials' dictionary goes into
    /// `dir`.
    pub fn listen(&self, dir: &Path) -> Result<Session, BridgeError> {
        let host = tcp_host(&self.endpoint)?;
        let mut config = self.base_config("router")?;
        insert(&mut config, "listen/endpoints", &json_list(&self.endpoint))?;
        match &self.credentials {
            Some(credentials) => {
                let dictionary = write_dictionary(dir, credentials)?;
                insert(
                    &mut config,
                    "transport/auth/usrpwd/dictionary_file",
                    &json_string(&dictionary.to_string_lossy()),
                )?;
            }
            None if !is_loopback(host) => {
                return Err(BridgeError::OpenWithoutCredentials {
                    endpoint: self.endpoint.clone(),
                });
            }
            None => {}
        }
        open(config)
    }

    /// An actor host's session, connected to the hub's endpoint; it opens even while the
    /// hub is not up yet and reconnects after the link is cut.
    pub fn connect(&self) -> Result<Session, BridgeError> {
        tcp_host(&self.endpoint)?;
        // A peer (not a client) so that the session opens at once and a connector keeps
        // trying in the background; it listens on nothing.
        let mut config = self.base_config("peer")?;
        insert(&mut config, "listen/endpoints", "[]")?;
        insert(&mut config, "connect/endpoints", &json_list(&self.endpoint))?;
        insert(&mut config, "connect/exit_on_failure", "false")?;
        insert(
            &mut config,
            "connect/retry",
            r#"{"period_init_ms": 100, "period_max_ms": 1000}"#,
        )?;
        if let Some(credentials) = &self.credentials {
            insert(
                &mut config,
                "transport/auth/usrpwd/user",
                &json_string(&credentials.user),
            )?;
            insert(
                &mut config,
                "transport/auth/usrpwd/password",
                &json_string(&credentials.password),
            )?;
        }
        open(config)
    }

    fn base_config(&self, mode: &str) -> Result<Config, BridgeError> {
        let mut config = Config::default();
        insert(&mut config, "mode", &json_string(mode))?;
        insert(&mut config, "scouting/multicast/enabled", "false")?;
        insert(&mut config, "scouting/gossip/enabled", "false")?;
        // The bridge's own answers to its own queries and the hub's two ends are on one
        // session; nothing else of zenoh's is used.
        insert(&mut config, "adminspace/enabled", "false")?;
        Ok(config)
    }
}

fn open(config: Config) -> Result<Session, BridgeError> {
    zenoh::open(config)
        .wait()
        .map_err(zenoh_error("opening the session"))
}

fn insert(config: &mut Config, key: &str, json5: &str) -> Result<(), BridgeError> {
    config
        .insert_json5(key, json5)
        .map_err(|e| BridgeError::Zenoh(format!("config {key} = {json5}: {e}")))
}

fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_owned()).to_string()
}

fn json_list(s: &str) -> String {
    serde_json::json!([s]).to_string()
}

/// The host of a `tcp/HOST:PORT` endpoint.
fn tcp_host(endpoint: &str) -> Result<&str, BridgeError> {
    let bad = |why: &str| BridgeError::BadEndpoint {
        endpoint: endpoint.to_owned(),
        why: why.to_owned(),
    };
    let address = endpoint
        .strip_prefix("tcp/")
        .ok_or_else(|| bad("only tcp/ endpoints are built in"))?;
    let (host, port) = address
        .rsplit_once(':')
        .ok_or_else(|| bad("it has no :PORT"))?;
    port.parse::<u16>()
        .map_err(|_| bad("its port is not a number from 0 to 65535"))?;
    if host.is_empty() {
        return Err(bad("it has no host"));
    }
    Ok(host)
}

fn is_loopback(host: &str) -> bool {
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// zenoh's user/password dictionary (`user:password` lines), readable by its owner only.
fn write_dictionary(dir: &Path, credentials: &Credentials) -> Result<PathBuf, BridgeError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let path = dir.join("bridge-credentials");
    let io = |action| {
        let path = path.display().to_string();
        move |source| BridgeError::Io {
            action,
            path,
            source,
        }
    };
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .truncate(true)
        .mode(0o600)
        .open(&path)
        .map_err(io("create"))?;
    writeln!(file, "{}:{}", credentials.user, credentials.password).map_err(io("write"))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked_before_zenoh_sees_them() {
        assert_eq!(tcp_host("tcp/127.0.0.1:7447").unwrap(), "127.0.0.1");
        assert_eq!(tcp_host("tcp/[::1]:7447").unwrap(), "[::1]");
        assert!(tcp_host("udp/127.0.0.1:7447").is_err());
        assert!(tcp_host("tcp/127.0.0.1").is_err());
        assert!(tcp_host("tcp/127.0.0.1:99999").is_err());
        assert!(tcp_host("tcp/:7447").is_err());
    }

    #[test]
    fn only_loopback_is_open_without_credentials() {
        for host in ["127.0.0.1", "127.3.2.1", "localhost", "[::1]"] {
            assert!(is_loopback(host), "{host}");
        }
        for host in ["0.0.0.0", "10.1.2.3", "hub.example", "[::]"] {
            assert!(!is_loopback(host), "{host}");
        }
        let open = Link {
            endpoint: "tcp/0.0.0.0:7447".into(),
            credentials: None,
        };
        let dir = std::env::temp_dir();
        assert!(matches!(
            open.listen(&dir),
            Err(BridgeError::OpenWithoutCredentials { .. })
        ));
    }

    #[test]
    fn a_password_file_needs_a_password() {
        let dir = std::env::temp_dir().join(format!("bridge-pw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("pw");
        std::fs::write(&file, "s3cret\nignored\n").unwrap();
        let credentials = Credentials::read("dtsil", &file).unwrap();
        assert_eq!(credentials.password, "s3cret");
        assert!(!format!("{credentials:?}").contains("s3cret"));
        assert!(Credentials::read("a:b", &file).is_err());
        std::fs::write(&file, "\n").unwrap();
        assert!(Credentials::read("dtsil", &file).is_err());
        assert!(Credentials::read("dtsil", &dir.join("missing")).is_err());
        std::fs::remove_dir_all(dir).unwrap();
    }
}
