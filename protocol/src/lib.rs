//! What crosses a process boundary in dtsil-rs: the messages, their codec and version, the
//! run id, and the files one process writes for another (the run folder, framed files,
//! metrics). The iceoryx2 services that carry the messages are the `ipc` crate's, so an
//! environment or a config that uses these types links no IPC stack.
//!
//! Every message travels as bytes behind an envelope ([`codec`]) carrying the protocol
//! version, so a process of another version, or garbage, is recognised and rejected.

pub mod codec;
pub mod embedding;
pub mod episode;
pub mod framed;
pub mod frames;
pub mod gymnasium;
pub mod messages;
pub mod metrics;
pub mod rollout;
pub mod run;
pub mod run_folder;

pub use codec::PROTOCOL_VERSION;
pub use embedding::{Embedding, MAX_EMBEDDING_DIM};
pub use episode::{
    Action, CONTINUOUS_DIMS, DEMO_ACTOR, DemoMode, Episode, EpisodeHeader, Rejection, Step,
};
pub use frames::{EpisodeFrames, FramePacker, FrameSequence, PackedFrames};
pub use messages::{
    ActorLedger, Best, BufferRequest, BufferResponse, Demo, EntryDetail, EntryInfo,
    HOST_RATE_WINDOW_S, HostFigures, MAX_HOST_NAME, SitOut, SlWindow, Stats,
};
pub use rollout::{Rollout, RolloutSegment, Weights};
pub use run::RunId;
