//! An actor host's bridge: it stands in for the buffer service and the learner on this
//! host. What the actors send goes to the hub; their buffer requests are asked there; the
//! hub's weights are published here.
//!
//! Two requests it answers itself. `Received` (how many episodes this host's bridge has
//! taken from a sender, for its flush): the sample has left the actor's shared memory
//! once the bridge took it, which is what a flush waits for; whether it reached the hub is
//! the ledger's business. And nothing while the hub is unreachable: an unanswered request
//! is what a client sees when the buffer service is away, and actors act on meanwhile.

use crate::error::{BridgeError, zenoh_error};
use crate::{IDLE, Keys, QUERY_TIMEOUT};
use ipc::{Endpoint, Receiver};
use protocol::codec;
use protocol::{BufferRequest, BufferResponse};
use std::collections::HashMap;
use std::time::{Duration, Instant};
use zenoh::pubsub::Publisher;
use zenoh::{Session, Wait};

/// Messages taken off one local queue per turn, so that no service starves the others.
const PER_TURN: usize = 64;
/// How often new local subscribers are looked for.
const WEIGHTS_LOOK: Duration = Duration::from_millis(500);
/// After this long without weights from the hub, the bridge asks for the latest: a put
/// lost on the way (a link cut, a bridge restarted) would otherwise leave the actors
/// waiting for a version that only a learner they starve could supersede.
const WEIGHTS_QUIET: Duration = Duration::from_secs(2);

/// What an actor host's bridge has carried, for its log.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct HostCounts {
    pub episodes: u64,
    pub frames: u64,
    pub rollouts: u64,
    pub requests: u64,
    /// Requests that went unanswered: the hub was unreachable or did not answer in time.
    pub unanswered: u64,
    pub weights: u64,
}

/// Runs an actor host's bridge until a termination signal.
pub fn run_host(
    endpoint: &Endpoint,
    session: &Session,
    keys: &Keys,
) -> Result<HostCounts, BridgeError> {
    let publish = |key: &str| -> Result<Publisher<'static>, BridgeError> {
        session
            .declare_publisher(key.to_owned())
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(zenoh_error("declaring a publisher"))
    };
    let episodes_out = publish(&keys.episodes)?;
    let frames_out = publish(&keys.frames)?;
    let rollouts_out = publish(&keys.rollouts)?;
    let weights_in = session
        .declare_subscriber(keys.weights.clone())
        .wait()
        .map_err(zenoh_error("subscribing to weights"))?;

    let episodes = endpoint.episode_receiver()?;
    let frames = endpoint.frames_receiver()?;
    let rollouts = endpoint.rollout_receiver()?;
    let server = endpoint.buffer_server()?;
    let wakeup = endpoint.buffer_wakeup()?;
    let mut weights_out = endpoint.weights_publisher()?;
    let mut taken: HashMap<u128, u64> = HashMap::new();
    let mut counts = HostCounts::default();
    let mut published: Option<Vec<u8>> = None;
    let mut last_weights = Instant::now() - WEIGHTS_QUIET;
    let mut last_look = Instant::now() - WEIGHTS_LOOK;

    while endpoint.is_running() {
        let mut busy = false;
        // Episodes stay in this host's queue while no hub listens: their actors then feel
        // back-pressure and keep them in their outboxes, rather than lose them in transit.
        if matched(&episodes_out)? {
            busy |= relay(&episodes, &episodes_out, &mut counts.episodes, |sender| {
                *taken.entry(sender).or_default() += 1;
            })? > 0;
        }
        // Frames and rounds are never resent: they go out whoever listens, so that actors
        // never wait for a hub that is away.
        busy |= relay(&frames, &frames_out, &mut counts.frames, |_| {})? > 0;
        busy |= relay(&rollouts, &rollouts_out, &mut counts.rollouts, |_| {})? > 0;
        busy |= server.serve_some(|request| {
            counts.requests += 1;
            let answer = answer(session, keys, &taken, request);
            if answer.is_none() {
                counts.unanswered += 1;
            }
            answer
        })? > 0;
        while let Some(sample) = weights_in
            .try_recv()
            .map_err(zenoh_error("receiving weights"))?
        {
            let bytes = sample.payload().to_bytes().into_owned();
            weights_out.publish_bytes(&bytes)?;
            published = Some(bytes);
            last_weights = Instant::now();
            counts.weights += 1;
            busy = true;
        }
        if last_look.elapsed() >= WEIGHTS_LOOK {
            last_look = Instant::now();
            weights_out.serve_newcomers()?;
        }
        if last_weights.elapsed() >= WEIGHTS_QUIET {
            last_weights = Instant::now();
            if let Some(bytes) = ask(session, &keys.weights, &[])
                && published.as_ref() != Some(&bytes)
            {
                weights_out.publish_bytes(&bytes)?;
                published = Some(bytes);
                counts.weights += 1;
            }
        }
        if !busy {
            wakeup.wait(IDLE)?;
        }
    }
    Ok(counts)
}

fn matched(publisher: &Publisher<'_>) -> Result<bool, BridgeError> {
    Ok(publisher
        .matching_status()
        .wait()
        .map_err(zenoh_error("matching status"))?
        .matching())
}

/// Takes up to [`PER_TURN`] messages off `queue` and puts each on `out`; `note` sees each
/// message's sender.
fn relay(
    queue: &Receiver,
    out: &Publisher<'_>,
    count: &mut u64,
    mut note: impl FnMut(u128),
) -> Result<usize, BridgeError> {
    let mut failed = None;
    let n = queue.drain(PER_TURN, |sender, bytes| {
        note(sender);
        *count += 1;
        if let Err(e) = out.put(bytes.to_vec()).wait() {
            failed = Some(e.to_string());
        }
    })?;
    match failed {
        Some(why) => Err(BridgeError::Zenoh(format!("publishing: {why}"))),
        None => Ok(n),
    }
}

/// The answer to one local buffer request: `Received` from this bridge's own counts,
/// anything else from the hub (`None` while it does not answer).
fn answer(
    session: &Session,
    keys: &Keys,
    taken: &HashMap<u128, u64>,
    request: &[u8],
) -> Option<Vec<u8>> {
    if let Ok(BufferRequest::Received { sender }) = codec::decode::<BufferRequest>(request) {
        let n = taken.get(&sender).copied().unwrap_or(0);
        return Some(codec::encode(&BufferResponse::Received(n)));
    }
    // Anything else, garbage included, is the buffer service's to answer or reject.
    ask(session, &keys.buffer, request)
}

/// Asks `key` with `payload`; the first answer's bytes.
fn ask(session: &Session, key: &str, payload: &[u8]) -> Option<Vec<u8>> {
    let replies = session
        .get(key)
        .payload(payload.to_vec())
        .timeout(QUERY_TIMEOUT)
        .wait()
        .ok()?;
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            return Some(sample.payload().to_bytes().into_owned());
        }
    }
    None
}
