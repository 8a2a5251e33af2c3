//! The services of a run and their quality of service: queue depths, history, how many
//! nodes, publishers and subscribers each takes. Every process opens a service through
//! these functions, so all of them open it with the same numbers.

use crate::endpoint::Endpoint;
use crate::{Ipc, IpcError, iox};
use iceoryx2::prelude::*;
use protocol::run::MAX_ACTORS;
use std::time::Duration;

pub(crate) type BytesTopic =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], ()>;
pub(crate) type BytesRequests =
    iceoryx2::service::port_factory::request_response::PortFactory<Ipc, [u8], (), [u8], ()>;
pub(crate) type Events = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

/// Nodes per service: every actor plus learner, buffer, supervisor and some probes.
pub(crate) const MAX_NODES: usize = MAX_ACTORS + 32;
/// Episodes that may wait in the buffer's queue before senders feel back-pressure.
pub(crate) const EPISODE_QUEUE: usize = 16;
/// How long a send may wait for room in a full queue before giving up for a retry.
pub(crate) const BACKPRESSURE_WAIT: Duration = Duration::from_millis(200);
/// How long a sender waits between attempts when nobody is listening yet.
pub(crate) const RETRY_PAUSE: Duration = Duration::from_millis(5);

pub(crate) const EPISODES: &str = "dtsil/episodes";
/// A pixel env's episodes' frames, beside their episodes (see [`protocol::EpisodeFrames`]).
pub(crate) const FRAMES: &str = "dtsil/frames";
/// Episodes' frames that may wait for the buffer service (each up to a few MB).
pub(crate) const FRAME_QUEUE: usize = 8;
pub(crate) const BUFFER: &str = "dtsil/buffer";
pub(crate) const BUFFER_WAKE: &str = "dtsil/buffer-wake";
pub(crate) const ROLLOUTS: &str = "dtsil/rollouts";
pub(crate) const WEIGHTS: &str = "dtsil/weights";
/// Rounds that may wait in the learner's queue before actors feel back-pressure.
pub(crate) const ROLLOUT_QUEUE: usize = 16;

/// The process that creates `service` and how to start it (`RUN` stands for the run id):
/// what an error tells the user to check.
pub(crate) fn owner(service: &str) -> (&'static str, &'static str) {
    match service {
        ROLLOUTS | WEIGHTS => ("learner", "dtsil-learner --run RUN"),
        _ => ("buffer service", "dtsil-buffer serve --run RUN"),
    }
}

impl Endpoint {
    pub(crate) fn name(service: &str) -> Result<ServiceName, IpcError> {
        ServiceName::new(service).map_err(iox("service name"))
    }

    /// A many-to-one queue that never drops: senders feel back-pressure when it is full.
    pub(crate) fn queue(
        &self,
        service: &'static str,
        depth: usize,
    ) -> Result<BytesTopic, IpcError> {
        self.node()
            .service_builder(&Self::name(service)?)
            .publish_subscribe::<[u8]>()
            .max_publishers(MAX_NODES)
            .max_subscribers(2)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(depth)
            .subscriber_max_borrowed_samples(depth)
            .history_size(0)
            .enable_safe_overflow(false)
            .open_or_create()
            .map_err(iox(service))
    }

    /// The latest weights for every actor: a late subscriber gets the newest at once, a
    /// slow one skips to the newest.
    pub(crate) fn weights(&self) -> Result<BytesTopic, IpcError> {
        self.node()
            .service_builder(&Self::name(WEIGHTS)?)
            .publish_subscribe::<[u8]>()
            .max_publishers(2)
            .max_subscribers(MAX_ACTORS + 8)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(1)
            .subscriber_max_borrowed_samples(1)
            .history_size(1)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(iox(WEIGHTS))
    }

    pub(crate) fn buffer(&self, create: bool) -> Result<BytesRequests, IpcError> {
        let builder = self
            .node()
            .service_builder(&Self::name(BUFFER)?)
            .request_response::<[u8], [u8]>()
            .max_clients(2 * MAX_NODES)
            .max_servers(2)
            .max_nodes(MAX_NODES)
            .max_active_requests_per_client(4)
            .max_response_buffer_size(2)
            .enable_safe_overflow_for_requests(false)
            .enable_safe_overflow_for_responses(false);
        if create {
            builder
                .open_or_create()
                .map_err(iox("opening dtsil/buffer"))
        } else {
            builder.open().map_err(|_| self.no_service(BUFFER))
        }
    }

    pub(crate) fn wake(&self) -> Result<Events, IpcError> {
        self.node()
            .service_builder(&Self::name(BUFFER_WAKE)?)
            .event()
            .max_notifiers(2 * MAX_NODES)
            .max_listeners(2)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(iox("opening dtsil/buffer-wake"))
    }
}
