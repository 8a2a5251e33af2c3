//! The messages of dtsil-rs and the one place that opens its iceoryx2 services.
//!
//! Every message travels as bytes behind an envelope ([`codec`]) carrying the protocol
//! version, so a process of another version, or garbage, is recognised and rejected.

pub mod codec;
pub mod embedding;
pub mod episode;
pub mod framed;
pub mod messages;
pub mod metrics;
pub mod rollout;
pub mod run;
pub mod run_folder;
pub mod services;

pub use codec::PROTOCOL_VERSION;
pub use embedding::{Embedding, MAX_EMBEDDING_DIM};
pub use episode::{Action, DemoMode, Episode, EpisodeHeader, Rejection, Step};
pub use messages::{
    ActorLedger, Best, BufferRequest, BufferResponse, Demo, EntryDetail, EntryInfo, SlWindow, Stats,
};
pub use rollout::{Rollout, RolloutSegment, Weights};
pub use run::RunId;
pub use services::{Endpoint, IpcError};
