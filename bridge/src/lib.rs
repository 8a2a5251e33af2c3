//! A host's iceoryx2 services carried to and from the run's other hosts over zenoh.
//!
//! iceoryx2 is host-local: actors, buffer service and learner share one host's shared
//! memory. A bridge on each host carries that host's services across: the hub's bridge
//! (the host with the buffer service and the learner) and one bridge on each actor host.
//! Every process keeps talking iceoryx2 on its own host and cannot tell a remote peer from
//! a local one. The messages travel as the same bytes, so the same decoders (protocol
//! version, checksums) guard both paths; a bridge decodes nothing but the buffer requests
//! it answers itself.
//!
//! | iceoryx2 service (one host) | zenoh key (`dtsil/<run>/…`) | direction |
//! |---|---|---|
//! | `dtsil/episodes` | `episodes` | actor hosts → hub |
//! | `dtsil/frames` | `frames` | actor hosts → hub |
//! | `dtsil/rollouts` | `rollouts` | actor hosts → hub |
//! | `dtsil/buffer` (request–response) | `buffer` (query) | actor hosts → hub → back |
//! | `dtsil/weights` (latest only) | `weights` (put, and a query for the latest) | hub → actor hosts |
//!
//! Nothing is guaranteed in transit: an episode lost on the way (a bridge killed, a link
//! cut) is sent again by its actor's outbox, since the buffer's ledger does not show it
//! ingested; the buffer drops the copies it already has. See `docs/design.md` §17.
//!
//! - [`keys`]: the run's zenoh key expressions;
//! - [`link`]: the zenoh session of a hub or an actor host (endpoints, credentials);
//! - [`hub`]: the hub's side;
//! - [`host`]: an actor host's side.

pub mod error;
pub mod host;
pub mod hub;
pub mod keys;
pub mod link;

pub use error::BridgeError;
pub use keys::Keys;
pub use link::{Credentials, Link};

use std::time::Duration;

/// How long a relayed message may wait for the receiving process on this host (the
/// buffer service or learner restarting): after that it is dropped, and the outbox of
/// the actor that sent it sends it again.
pub(crate) const RELAY_TIMEOUT: Duration = Duration::from_secs(1);
/// How long a relayed buffer request may wait for the hub's answer: less than the actors'
/// own 2 s, so that an unanswered one goes unanswered before its client gives up.
pub(crate) const QUERY_TIMEOUT: Duration = Duration::from_millis(1500);
/// The pause of a bridge's loop when nothing came in.
pub(crate) const IDLE: Duration = Duration::from_millis(1);
