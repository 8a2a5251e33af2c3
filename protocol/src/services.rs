//! The one place that opens iceoryx2 services, each with its quality of service.
//!
//! Services of a run (all under the run's prefix):
//! - `dtsil/episodes` (publish-subscribe of bytes): actors → buffer, one message per episode;
//! - `dtsil/buffer` (request-response of bytes): actors, learner and probe → buffer;
//! - `dtsil/buffer-wake` (event): whoever sends to the buffer wakes it up;
//! - `dtsil/rollouts` (publish-subscribe of bytes): actors → learner, one message per round;
//! - `dtsil/weights` (publish-subscribe of bytes, latest only): learner → actors.
//!
//! QoS is fixed when a service is created and checked when it is opened, so every process
//! must open it with the same numbers: they live here and nowhere else.

use crate::codec;
use crate::episode::{Episode, Rejection};
use crate::messages::{BufferRequest, BufferResponse};
use crate::rollout::{Rollout, Weights};
use crate::run::RunId;
use iceoryx2::port::BackpressureAction;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::fmt;
use std::time::{Duration, Instant};

/// The service kind used for all inter-process traffic.
pub type Ipc = ipc::Service;

type BytesTopic = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], ()>;
type BytesRequests =
    iceoryx2::service::port_factory::request_response::PortFactory<Ipc, [u8], (), [u8], ()>;
type Events = iceoryx2::service::port_factory::event::PortFactory<Ipc>;

/// Actor processes a run may have; the QoS below is sized for them.
pub const MAX_ACTORS: usize = 64;
/// Nodes per service: every actor plus learner, buffer, supervisor and some probes.
const MAX_NODES: usize = MAX_ACTORS + 32;
/// Episodes that may wait in the buffer's queue before senders feel back-pressure.
const EPISODE_QUEUE: usize = 16;
/// How long a send may wait for room in a full queue before giving up for a retry.
const BACKPRESSURE_WAIT: Duration = Duration::from_millis(200);
/// How long a sender waits between attempts when nobody is listening yet.
const RETRY_PAUSE: Duration = Duration::from_millis(5);

const EPISODES: &str = "dtsil/episodes";
const BUFFER: &str = "dtsil/buffer";
const BUFFER_WAKE: &str = "dtsil/buffer-wake";
const ROLLOUTS: &str = "dtsil/rollouts";
const WEIGHTS: &str = "dtsil/weights";
/// Rounds that may wait in the learner's queue before actors feel back-pressure.
const ROLLOUT_QUEUE: usize = 16;

/// Why an inter-process operation failed.
#[derive(Debug, Clone, PartialEq)]
pub enum IpcError {
    /// No process of the run has created this service.
    NoService { run: String, service: &'static str },
    /// Nobody answered or took the message in time.
    Timeout {
        run: String,
        service: &'static str,
        waited: Duration,
    },
    /// A termination signal (Ctrl-C, SIGTERM) arrived while waiting.
    Terminated,
    /// The answer was not a message of this protocol.
    BadAnswer(Rejection),
    /// iceoryx2 itself failed.
    Iceoryx(String),
}

impl fmt::Display for IpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IpcError::NoService { run, service } => write!(
                f,
                "no buffer service is running for run '{run}' (service {service} does not exist): start it with `dtsil-buffer serve --run {run}`"
            ),
            IpcError::Timeout {
                run,
                service,
                waited,
            } => write!(
                f,
                "nobody answered on {service} of run '{run}' within {waited:?}: is `dtsil-buffer serve --run {run}` running?"
            ),
            IpcError::Terminated => write!(f, "stopped by a termination signal"),
            IpcError::BadAnswer(r) => write!(f, "the answer was rejected: {r}"),
            IpcError::Iceoryx(e) => write!(f, "iceoryx2: {e}"),
        }
    }
}

impl std::error::Error for IpcError {}

fn iox<E: fmt::Debug>(what: &str) -> impl FnOnce(E) -> IpcError + '_ {
    move |e| IpcError::Iceoryx(format!("{what}: {e:?}"))
}

/// Quiets iceoryx2's own log (it reports expected conditions, such as a service that does
/// not exist yet, as errors) unless `DTSIL_IOX_LOG` asks for it.
fn quiet_iceoryx_log() {
    let level = match std::env::var("DTSIL_IOX_LOG").as_deref() {
        Ok("trace") => LogLevel::Trace,
        Ok("debug") => LogLevel::Debug,
        Ok("info") => LogLevel::Info,
        Ok("warn") => LogLevel::Warn,
        Ok("error") => LogLevel::Error,
        _ => LogLevel::Fatal,
    };
    set_log_level(level);
}

/// The iceoryx2 config of a run: the defaults under the run's prefix.
fn run_config(run: &RunId) -> Result<Config, IpcError> {
    quiet_iceoryx_log();
    let mut config = Config::default();
    config.global.prefix = FileName::new(run.prefix().as_bytes()).map_err(iox("run prefix"))?;
    Ok(config)
}

/// Where iceoryx2 keeps shared memory on Linux.
const SHARED_MEMORY_DIR: &str = "/dev/shm";
/// Where iceoryx2 keeps its node and service files (its default root path).
const ICEORYX_DIR: &str = "/tmp/iceoryx2";

/// Removes the files under `dir` (recursively) whose names start with `prefix`; how many.
fn remove_files_with_prefix(dir: &std::path::Path, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            removed += remove_files_with_prefix(&path, prefix);
        } else if entry.file_name().to_string_lossy().starts_with(prefix)
            && std::fs::remove_file(&path).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// iceoryx2 makes each run's global management segment readable and writable by every user
/// (mode 0666); a run's shared memory is its user's alone, so that segment is narrowed to
/// its owner (the processes of a run all run as that user). Its other files already are.
fn restrict_to_owner(run: &RunId) {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir(SHARED_MEMORY_DIR) else {
        return;
    };
    let prefix = run.prefix();
    for entry in entries.flatten() {
        if !entry
            .file_name()
            .to_string_lossy()
            .starts_with(prefix.as_str())
        {
            continue;
        }
        let Ok(meta) = entry.metadata() else {
            continue;
        };
        let mode = meta.permissions().mode();
        if mode & 0o077 != 0 {
            let owner_only = std::fs::Permissions::from_mode(mode & 0o700);
            if let Err(e) = std::fs::set_permissions(entry.path(), owner_only) {
                tracing::warn!(
                    "cannot make {} private to its owner: {e}",
                    entry.path().display()
                );
            }
        }
    }
}

/// Removes what a run left in shared memory once none of its processes runs any more: the
/// resources of processes that died (kill -9) and the run's global management segment.
/// Returns how many dead processes' resources were removed.
pub fn clean_up_run(run: &RunId) -> Result<usize, IpcError> {
    let config = run_config(run)?;
    let mut alive = 0;
    let mut dead = Vec::new();
    Node::<Ipc>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(view) => dead.push(view),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(iox("listing the run's processes"))?;
    if alive > 0 {
        return Err(IpcError::Iceoryx(format!(
            "{alive} process(es) of run '{run}' still run: stop them before cleaning up"
        )));
    }
    let removed = dead.len();
    for view in dead {
        // One that cannot be taken apart (killed while it was made) goes with the litter
        // below.
        if let Err(e) = view.try_remove_stale_resources() {
            tracing::debug!("removing a dead process's resources: {e:?}");
        }
    }
    // SAFETY: no process of this run is alive (checked above), and no other run shares
    // the prefix, so nobody can be using the segment.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) }
        .map_err(iox("removing the run's management segment"))?;
    // A process killed while it created its node leaves a node iceoryx2 cannot classify
    // (neither alive nor dead) and so does not remove; with no process of the run left,
    // everything under the run's prefix is the run's litter.
    let prefix = run.prefix();
    let litter = [SHARED_MEMORY_DIR, ICEORYX_DIR]
        .iter()
        .map(|d| remove_files_with_prefix(std::path::Path::new(d), &prefix))
        .sum::<usize>();
    if litter > 0 {
        tracing::warn!("removed {litter} files a process of run '{run}' left half-made");
    }
    Ok(removed)
}

/// One process's membership in a run: an iceoryx2 node under the run's prefix.
pub struct Endpoint {
    node: Node<Ipc>,
    run: RunId,
}

impl Endpoint {
    /// Joins run `run` as `role` (used as the node name, visible in iceoryx2 tools).
    pub fn join(run: &RunId, role: &str) -> Result<Self, IpcError> {
        let config = run_config(run)?;
        let name = NodeName::new(role).map_err(iox("node name"))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Ipc>()
            .map_err(iox("creating the node"))?;
        restrict_to_owner(run);
        Ok(Self {
            node,
            run: run.clone(),
        })
    }

    /// Joins a run that must already have live processes (the probe: looking must not
    /// create anything, not even the run's shared-memory management segment).
    pub fn join_existing(run: &RunId, role: &str) -> Result<Self, IpcError> {
        let config = run_config(run)?;
        let mut alive = 0;
        // Listing reads the node directory and creates nothing.
        let _ = Node::<Ipc>::list(&config, |state| {
            if matches!(state, NodeState::Alive(_)) {
                alive += 1;
            }
            CallbackProgression::Continue
        });
        if alive == 0 {
            return Err(IpcError::NoService {
                run: run.to_string(),
                service: BUFFER,
            });
        }
        Self::join(run, role)
    }

    pub fn run(&self) -> &RunId {
        &self.run
    }

    /// Sleeps up to `period`; false once a termination signal has arrived.
    pub fn keep_running(&self, period: Duration) -> bool {
        self.node.wait(period).is_ok()
    }

    fn name(service: &str) -> Result<ServiceName, IpcError> {
        ServiceName::new(service).map_err(iox("service name"))
    }

    /// A many-to-one queue that never drops: senders feel back-pressure when it is full.
    fn queue(&self, service: &'static str, depth: usize) -> Result<BytesTopic, IpcError> {
        self.node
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
    fn weights(&self) -> Result<BytesTopic, IpcError> {
        self.node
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

    fn buffer(&self, create: bool) -> Result<BytesRequests, IpcError> {
        let builder = self
            .node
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

    fn wake(&self) -> Result<Events, IpcError> {
        self.node
            .service_builder(&Self::name(BUFFER_WAKE)?)
            .event()
            .max_notifiers(2 * MAX_NODES)
            .max_listeners(2)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(iox("opening dtsil/buffer-wake"))
    }

    fn no_service(&self, service: &'static str) -> IpcError {
        IpcError::NoService {
            run: self.run.to_string(),
            service,
        }
    }

    fn timeout(&self, service: &'static str, waited: Duration) -> IpcError {
        IpcError::Timeout {
            run: self.run.to_string(),
            service,
            waited,
        }
    }

    /// A publisher on a queue that retries until its message is taken (see
    /// [`ReliablePublisher::send_bytes`]).
    fn reliable_publisher(
        &self,
        service: &'static str,
        depth: usize,
        initial_len: usize,
    ) -> Result<ReliablePublisher<'_>, IpcError> {
        let publisher = self
            .queue(service, depth)?
            .publisher_builder()
            .initial_max_slice_len(initial_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(|info: &iceoryx2::port::BackpressureInfo| {
                if info.elapsed_time > BACKPRESSURE_WAIT {
                    BackpressureAction::DiscardDataAndFail
                } else {
                    BackpressureAction::Retry
                }
            })
            .create()
            .map_err(iox("creating a publisher"))?;
        Ok(ReliablePublisher {
            endpoint: self,
            publisher,
            service,
        })
    }

    fn receiver(&self, service: &'static str, depth: usize) -> Result<Receiver, IpcError> {
        let subscriber = self
            .queue(service, depth)?
            .subscriber_builder()
            .buffer_size(depth)
            .create()
            .map_err(iox("creating a subscriber"))?;
        Ok(Receiver { subscriber })
    }

    /// The sending end of `dtsil/episodes` (actors, tools).
    pub fn episode_sender(&self) -> Result<EpisodeSender<'_>, IpcError> {
        Ok(EpisodeSender {
            publisher: self.reliable_publisher(EPISODES, EPISODE_QUEUE, 64 * 1024)?,
            notifier: self.wake_notifier()?,
            client: self.buffer_client(false)?,
            sent: 0,
            scratch: Vec::new(),
        })
    }

    /// The receiving end of `dtsil/episodes` (the buffer service).
    pub fn episode_receiver(&self) -> Result<Receiver, IpcError> {
        self.receiver(EPISODES, EPISODE_QUEUE)
    }

    /// The sending end of `dtsil/rollouts` (actors).
    pub fn rollout_sender(&self) -> Result<RolloutSender<'_>, IpcError> {
        Ok(RolloutSender {
            publisher: self.reliable_publisher(ROLLOUTS, ROLLOUT_QUEUE, 64 * 1024)?,
            scratch: Vec::new(),
        })
    }

    /// The receiving end of `dtsil/rollouts` (the learner).
    pub fn rollout_receiver(&self) -> Result<Receiver, IpcError> {
        self.receiver(ROLLOUTS, ROLLOUT_QUEUE)
    }

    /// The learner's end of `dtsil/weights`.
    pub fn weights_publisher(&self) -> Result<WeightsPublisher, IpcError> {
        let publisher = self
            .weights()?
            .publisher_builder()
            .initial_max_slice_len(1 << 20)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .create()
            .map_err(iox("creating the weights publisher"))?;
        Ok(WeightsPublisher {
            publisher,
            scratch: Vec::new(),
        })
    }

    /// An actor's end of `dtsil/weights`.
    pub fn weights_subscriber(&self) -> Result<WeightsSubscriber, IpcError> {
        let subscriber = self
            .weights()?
            .subscriber_builder()
            .buffer_size(1)
            .history_request(1)
            .create()
            .map_err(iox("creating the weights subscriber"))?;
        Ok(WeightsSubscriber { subscriber })
    }

    /// The answering end of `dtsil/buffer` (the buffer service).
    pub fn buffer_server(&self) -> Result<BufferServer, IpcError> {
        let server = self
            .buffer(true)?
            .server_builder()
            .initial_max_slice_len(64 * 1024)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(iox("creating the buffer server"))?;
        Ok(BufferServer { server })
    }

    /// The asking end of `dtsil/buffer`. With `require_running` the service must exist
    /// already (the probe: it never creates anything).
    pub fn buffer_client(&self, require_running: bool) -> Result<BufferClient<'_>, IpcError> {
        let client = self
            .buffer(!require_running)?
            .client_builder()
            .initial_max_slice_len(4 * 1024)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(iox("creating the buffer client"))?;
        let notifier = self.wake_notifier()?;
        Ok(BufferClient {
            endpoint: self,
            client,
            notifier,
            scratch: Vec::new(),
        })
    }

    fn wake_notifier(&self) -> Result<Notifier<Ipc>, IpcError> {
        self.wake()?
            .notifier_builder()
            .create()
            .map_err(iox("creating the wake notifier"))
    }

    /// What the buffer service sleeps on between messages.
    pub fn buffer_wakeup(&self) -> Result<Wakeup, IpcError> {
        let listener = self
            .wake()?
            .listener_builder()
            .create()
            .map_err(iox("creating the wake listener"))?;
        Ok(Wakeup { listener })
    }
}

/// A publisher whose messages are never dropped silently: it resends while nobody is
/// connected and while the receiver's queue stays full.
struct ReliablePublisher<'a> {
    endpoint: &'a Endpoint,
    publisher: Publisher<Ipc, [u8], ()>,
    service: &'static str,
}

impl ReliablePublisher<'_> {
    /// Sends `bytes` as one message, retrying until a receiver has it or `timeout` passed.
    fn send_bytes(&self, bytes: &[u8], timeout: Duration) -> Result<(), IpcError> {
        let started = Instant::now();
        loop {
            let sample = self
                .publisher
                .loan_slice_uninit(bytes.len())
                .map_err(iox("loaning a sample"))?
                .write_from_slice(bytes);
            match sample.send() {
                // Zero receivers: the receiver has not connected yet, so the message went
                // nowhere; send it again rather than lose it.
                Ok(0) => {}
                Ok(_) => return Ok(()),
                Err(iceoryx2::port::SendError::UnableToDeliver) => {}
                Err(e) => {
                    return Err(IpcError::Iceoryx(format!(
                        "sending on {}: {e:?}",
                        self.service
                    )));
                }
            }
            if started.elapsed() >= timeout {
                return Err(self.endpoint.timeout(self.service, started.elapsed()));
            }
            if !self.endpoint.keep_running(RETRY_PAUSE) {
                return Err(IpcError::Terminated);
            }
        }
    }

    fn id(&self) -> u128 {
        self.publisher.id().value()
    }
}

/// Sends episodes to the buffer service; never drops one silently.
pub struct EpisodeSender<'a> {
    publisher: ReliablePublisher<'a>,
    notifier: Notifier<Ipc>,
    /// Asks the buffer how much of what was sent it has taken (see [`Self::flush`]).
    client: BufferClient<'a>,
    sent: u64,
    scratch: Vec<u8>,
}

impl EpisodeSender<'_> {
    /// This sender's id, as the buffer sees it on every message.
    pub fn id(&self) -> u128 {
        self.publisher.id()
    }

    /// Messages sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Sends `episode`, retrying until the buffer service has taken it or `timeout` passed.
    pub fn send(&mut self, episode: &Episode, timeout: Duration) -> Result<(), IpcError> {
        let mut bytes = std::mem::take(&mut self.scratch);
        codec::encode_into(episode, &mut bytes);
        let result = self.send_bytes(&bytes, timeout);
        self.scratch = bytes;
        result
    }

    /// Sends raw bytes as one message (also how tests put garbage on the service).
    pub fn send_bytes(&mut self, bytes: &[u8], timeout: Duration) -> Result<(), IpcError> {
        self.publisher.send_bytes(bytes, timeout)?;
        self.sent += 1;
        // A wake-up that finds nobody listening is harmless.
        let _ = self.notifier.notify();
        Ok(())
    }

    /// Waits until the buffer has taken every message sent. A sample lives in the sender's
    /// shared memory until the receiver takes it, so a process must flush before it exits
    /// or its last messages die with it.
    pub fn flush(&mut self, timeout: Duration) -> Result<(), IpcError> {
        let started = Instant::now();
        let endpoint = self.publisher.endpoint;
        let request = BufferRequest::Received { sender: self.id() };
        loop {
            let left = timeout.saturating_sub(started.elapsed());
            match self.client.request(&request, left)? {
                BufferResponse::Received(n) if n >= self.sent => return Ok(()),
                BufferResponse::Received(_) => {}
                other => {
                    return Err(IpcError::Iceoryx(format!(
                        "unexpected answer to a flush: {other:?}"
                    )));
                }
            }
            if started.elapsed() >= timeout {
                return Err(endpoint.timeout(EPISODES, started.elapsed()));
            }
            if !endpoint.keep_running(RETRY_PAUSE) {
                return Err(IpcError::Terminated);
            }
        }
    }
}

/// Sends an actor's rounds to the learner; never drops one silently.
pub struct RolloutSender<'a> {
    publisher: ReliablePublisher<'a>,
    scratch: Vec<u8>,
}

impl RolloutSender<'_> {
    pub fn send(&mut self, rollout: &Rollout, timeout: Duration) -> Result<(), IpcError> {
        let mut bytes = std::mem::take(&mut self.scratch);
        codec::encode_into(rollout, &mut bytes);
        let result = self.publisher.send_bytes(&bytes, timeout);
        self.scratch = bytes;
        result
    }
}

/// Takes messages off a queue (`dtsil/episodes`, `dtsil/rollouts`).
pub struct Receiver {
    subscriber: Subscriber<Ipc, [u8], ()>,
}

impl Receiver {
    /// Hands up to `max` waiting messages (sender id, bytes) to `take`; returns how many.
    pub fn drain(&self, max: usize, mut take: impl FnMut(u128, &[u8])) -> Result<usize, IpcError> {
        let mut count = 0;
        while count < max
            && let Some(sample) = self.subscriber.receive().map_err(iox("receiving"))?
        {
            take(sample.header().publisher_id().value(), sample.payload());
            count += 1;
        }
        Ok(count)
    }
}

/// Publishes the learner's weights; only the newest matters.
pub struct WeightsPublisher {
    publisher: Publisher<Ipc, [u8], ()>,
    scratch: Vec<u8>,
}

impl WeightsPublisher {
    /// Hands the newest weights to subscribers that connected since the last send: iceoryx2
    /// delivers a publisher's history only when the publisher looks for new connections, so
    /// a learner waiting for rollouts must look now and then or new actors wait forever.
    pub fn serve_newcomers(&self) -> Result<(), IpcError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(iox("connecting new weights subscribers"))
    }

    pub fn publish(&mut self, weights: &Weights) -> Result<(), IpcError> {
        codec::encode_into(weights, &mut self.scratch);
        self.publisher
            .loan_slice_uninit(self.scratch.len())
            .map_err(iox("loaning a weights sample"))?
            .write_from_slice(&self.scratch)
            .send()
            .map_err(iox("publishing weights"))?;
        Ok(())
    }
}

/// An actor's view of the learner's weights.
pub struct WeightsSubscriber {
    subscriber: Subscriber<Ipc, [u8], ()>,
}

impl WeightsSubscriber {
    /// The last weights published since the last call, if any; garbage is skipped. (A
    /// restarted learner's versions may be lower than the ones before: the last is newest.)
    pub fn latest(&self) -> Result<Option<Weights>, IpcError> {
        let mut newest: Option<Weights> = None;
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(iox("receiving weights"))?
        {
            match codec::decode::<Weights>(sample.payload()) {
                Ok(w) => newest = Some(w),
                Err(why) => tracing::warn!("dropped a weights message: {why}"),
            }
        }
        Ok(newest)
    }
}

/// Answers requests on `dtsil/buffer`.
pub struct BufferServer {
    server: Server<Ipc, [u8], (), [u8], ()>,
}

impl BufferServer {
    /// Answers every waiting request with `answer(request bytes)`; returns how many.
    pub fn serve(&self, mut answer: impl FnMut(&[u8]) -> Vec<u8>) -> Result<usize, IpcError> {
        let mut count = 0;
        while let Some(request) = self.server.receive().map_err(iox("receiving a request"))? {
            let reply = answer(request.payload());
            count += 1;
            // A client that went away meanwhile is not the server's problem.
            if let Ok(response) = request.loan_slice_uninit(reply.len()) {
                let _ = response.write_from_slice(&reply).send();
            }
        }
        Ok(count)
    }
}

/// Asks the buffer service.
pub struct BufferClient<'a> {
    endpoint: &'a Endpoint,
    client: Client<Ipc, [u8], (), [u8], ()>,
    notifier: Notifier<Ipc>,
    scratch: Vec<u8>,
}

impl BufferClient<'_> {
    /// Sends `request` and waits up to `timeout` for the answer.
    pub fn request(
        &mut self,
        request: &BufferRequest,
        timeout: Duration,
    ) -> Result<BufferResponse, IpcError> {
        let mut bytes = std::mem::take(&mut self.scratch);
        codec::encode_into(request, &mut bytes);
        let result = self.request_bytes(&bytes, timeout);
        self.scratch = bytes;
        codec::decode(&result?).map_err(IpcError::BadAnswer)
    }

    /// Sends raw request bytes and returns the raw answer.
    pub fn request_bytes(&mut self, bytes: &[u8], timeout: Duration) -> Result<Vec<u8>, IpcError> {
        let started = Instant::now();
        loop {
            let pending = self
                .client
                .loan_slice_uninit(bytes.len())
                .map_err(iox("loaning a request"))?
                .write_from_slice(bytes)
                .send()
                .map_err(iox("sending a request"))?;
            let _ = self.notifier.notify();
            // Spin briefly (answers usually take microseconds), then back off.
            let mut spins = 0u32;
            while pending.number_of_server_connections() > 0 {
                if let Some(response) = pending.receive().map_err(iox("receiving an answer"))? {
                    return Ok(response.payload().to_vec());
                }
                if started.elapsed() >= timeout {
                    return Err(self.endpoint.timeout(BUFFER, started.elapsed()));
                }
                spins += 1;
                if spins < 200 {
                    std::hint::spin_loop();
                } else if spins < 2000 {
                    std::thread::yield_now();
                } else {
                    std::thread::sleep(Duration::from_micros(100));
                }
            }
            // No server connected (not started yet, or restarting): ask again.
            if started.elapsed() >= timeout {
                return Err(self.endpoint.timeout(BUFFER, started.elapsed()));
            }
            if !self.endpoint.keep_running(RETRY_PAUSE) {
                return Err(IpcError::Terminated);
            }
        }
    }
}

/// Sleeps until someone sent to the buffer, or a timeout.
pub struct Wakeup {
    listener: Listener<Ipc>,
}

impl Wakeup {
    /// Waits up to `timeout` for a wake-up; true if one came. A signal ends the wait
    /// early (the caller's `keep_running` then tells whether to stop).
    pub fn wait(&self, timeout: Duration) -> Result<bool, IpcError> {
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(woken) => Ok(woken > 0),
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(IpcError::Iceoryx(format!("waiting for a wake-up: {e:?}"))),
        }
    }
}
