//! The hub's bridge: what the actor hosts publish goes onto this host's services, as if
//! their actors were local; their buffer requests are asked here; the learner's weights go
//! out to them, and the latest is kept for a host that connects later.

use crate::error::{BridgeError, zenoh_error};
use crate::{IDLE, Keys, QUERY_TIMEOUT, RELAY_TIMEOUT};
use ipc::{Endpoint, IpcError};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

/// What the hub's bridge has carried, for its log.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct HubCounts {
    pub episodes: u64,
    pub frames: u64,
    pub rollouts: u64,
    pub requests: u64,
    pub weights: u64,
    /// Messages this host's receiver did not take in time (sent again by their actors).
    pub dropped: u64,
}

/// Runs the hub's bridge until a termination signal.
pub fn run_hub(
    endpoint: &Endpoint,
    session: &Session,
    keys: &Keys,
) -> Result<HubCounts, BridgeError> {
    let subscribe = |key: &str| -> Result<Subscriber<FifoChannelHandler<Sample>>, BridgeError> {
        session
            .declare_subscriber(key.to_owned())
            .wait()
            .map_err(zenoh_error("subscribing"))
    };
    let episodes = subscribe(&keys.episodes)?;
    let frames = subscribe(&keys.frames)?;
    let rollouts = subscribe(&keys.rollouts)?;
    let requests = session
        .declare_queryable(keys.buffer.clone())
        .wait()
        .map_err(zenoh_error("declaring the buffer queryable"))?;
    let latest_weights = session
        .declare_queryable(keys.weights.clone())
        .wait()
        .map_err(zenoh_error("declaring the weights queryable"))?;
    let weights_out = session
        .declare_publisher(keys.weights.clone())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(zenoh_error("declaring the weights publisher"))?;

    let mut episode_sender = endpoint.episode_sender()?;
    let mut frames_sender = endpoint.frames_sender()?;
    let mut rollout_sender = endpoint.rollout_sender()?;
    let mut buffer = endpoint.buffer_client(false)?;
    let weights_in = endpoint.weights_subscriber()?;
    let mut last_weights: Option<Vec<u8>> = None;
    let mut counts = HubCounts::default();

    while endpoint.is_running() {
        let mut busy = false;
        busy |= relay(
            &episodes,
            &mut counts.episodes,
            &mut counts.dropped,
            |bytes| episode_sender.send_bytes(bytes, RELAY_TIMEOUT),
        )?;
        busy |= relay(&frames, &mut counts.frames, &mut counts.dropped, |bytes| {
            frames_sender.send_bytes(bytes, RELAY_TIMEOUT)
        })?;
        busy |= relay(
            &rollouts,
            &mut counts.rollouts,
            &mut counts.dropped,
            |bytes| rollout_sender.send_bytes(bytes, RELAY_TIMEOUT),
        )?;
        while let Some(query) = requests
            .try_recv()
            .map_err(zenoh_error("receiving a query"))?
        {
            busy = true;
            counts.requests += 1;
            let Some(payload) = query.payload() else {
                continue;
            };
            let request = payload.to_bytes();
            match buffer.request_bytes(&request, QUERY_TIMEOUT) {
                Ok(answer) => reply(&query, answer)?,
                Err(IpcError::Terminated) => return Err(IpcError::Terminated.into()),
                // The buffer service is away: the remote client waits as a local one would.
                Err(e) => tracing::debug!("a relayed buffer request went unanswered: {e}"),
            }
        }
        if let Some(bytes) = weights_in.latest_bytes()? {
            weights_out
                .put(bytes.clone())
                .wait()
                .map_err(zenoh_error("publishing weights"))?;
            last_weights = Some(bytes);
            counts.weights += 1;
            busy = true;
        }
        while let Some(query) = latest_weights
            .try_recv()
            .map_err(zenoh_error("receiving a query"))?
        {
            if let Some(bytes) = &last_weights {
                reply(&query, bytes.clone())?;
            }
        }
        if !busy && !endpoint.sleep_while_running(IDLE) {
            break;
        }
    }
    Ok(counts)
}

/// Sends each sample waiting on `subscriber` on to this host's process with `send`; true if
/// there was one. A message the process does not take in time is dropped and counted (its
/// actor's outbox sends it again).
fn relay(
    subscriber: &Subscriber<FifoChannelHandler<Sample>>,
    relayed: &mut u64,
    dropped: &mut u64,
    mut send: impl FnMut(&[u8]) -> Result<(), IpcError>,
) -> Result<bool, BridgeError> {
    let mut any = false;
    while let Some(sample) = try_recv(subscriber)? {
        match send(&sample.payload().to_bytes()) {
            Ok(()) => {}
            Err(IpcError::Terminated) => return Err(IpcError::Terminated.into()),
            Err(e) => {
                *dropped += 1;
                tracing::warn!("a relayed message was dropped: {e}");
            }
        }
        *relayed += 1;
        any = true;
    }
    Ok(any)
}

fn try_recv(
    subscriber: &Subscriber<FifoChannelHandler<Sample>>,
) -> Result<Option<Sample>, BridgeError> {
    subscriber.try_recv().map_err(zenoh_error("receiving"))
}

fn reply(query: &zenoh::query::Query, bytes: Vec<u8>) -> Result<(), BridgeError> {
    query
        .reply(query.key_expr().clone(), bytes)
        .wait()
        .map_err(zenoh_error("replying"))
}
