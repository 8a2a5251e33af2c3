//! The typed ends of a run's services: who sends episodes, rollouts and weights, who takes
//! them, who asks the buffer service and who answers. Sends never drop a message silently:
//! they retry while nobody listens and while the receiver's queue is full.

use crate::endpoint::Endpoint;
use crate::qos::{
    BACKPRESSURE_WAIT, BUFFER, EPISODE_QUEUE, EPISODES, FRAME_QUEUE, FRAMES, RETRY_PAUSE,
    ROLLOUT_QUEUE, ROLLOUTS,
};
use crate::{Ipc, IpcError, iox};
use iceoryx2::port::BackpressureAction;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use protocol::{BufferRequest, BufferResponse, Episode, EpisodeFrames, Rollout, Weights, codec};
use std::time::{Duration, Instant};

impl Endpoint {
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
            scratch: Vec::new(),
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
        })
    }

    /// The receiving end of `dtsil/episodes` (the buffer service).
    pub fn episode_receiver(&self) -> Result<Receiver, IpcError> {
        self.receiver(EPISODES, EPISODE_QUEUE)
    }

    /// The sending end of `dtsil/frames` (actors of a pixel env).
    pub fn frames_sender(&self) -> Result<FramesSender<'_>, IpcError> {
        Ok(FramesSender {
            publisher: self.reliable_publisher(FRAMES, FRAME_QUEUE, 1 << 20)?,
        })
    }

    /// The receiving end of `dtsil/frames` (the buffer service).
    pub fn frames_receiver(&self) -> Result<Receiver, IpcError> {
        self.receiver(FRAMES, FRAME_QUEUE)
    }

    /// The sending end of `dtsil/rollouts` (actors).
    pub fn rollout_sender(&self) -> Result<RolloutSender<'_>, IpcError> {
        Ok(RolloutSender {
            publisher: self.reliable_publisher(ROLLOUTS, ROLLOUT_QUEUE, 64 * 1024)?,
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
    /// The encoding buffer, reused from message to message.
    scratch: Vec<u8>,
}

impl ReliablePublisher<'_> {
    /// Encodes `message` (in the reused buffer) and sends it as [`Self::send_bytes`] does.
    fn send<T: serde::Serialize>(
        &mut self,
        message: &T,
        timeout: Duration,
    ) -> Result<(), IpcError> {
        let mut bytes = std::mem::take(&mut self.scratch);
        codec::encode_into(message, &mut bytes);
        let result = self.send_bytes(&bytes, timeout);
        self.scratch = bytes;
        result
    }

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
            if !self.endpoint.sleep_while_running(RETRY_PAUSE) {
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
        self.publisher.send(episode, timeout)?;
        self.delivered();
        Ok(())
    }

    /// Sends raw bytes as one message (also how tests put garbage on the service).
    pub fn send_bytes(&mut self, bytes: &[u8], timeout: Duration) -> Result<(), IpcError> {
        self.publisher.send_bytes(bytes, timeout)?;
        self.delivered();
        Ok(())
    }

    /// Counts a message the buffer service has, and wakes it.
    fn delivered(&mut self) {
        self.sent += 1;
        // A wake-up that finds nobody listening is harmless.
        let _ = self.notifier.notify();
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
                    return Err(IpcError::UnexpectedAnswer {
                        request: "received",
                        answer: format!("{other:?}"),
                    });
                }
            }
            if started.elapsed() >= timeout {
                return Err(endpoint.timeout(EPISODES, started.elapsed()));
            }
            if !endpoint.sleep_while_running(RETRY_PAUSE) {
                return Err(IpcError::Terminated);
            }
        }
    }
}

/// Sends a pixel env's episodes' frames to the buffer service, each before its episode.
pub struct FramesSender<'a> {
    publisher: ReliablePublisher<'a>,
}

impl FramesSender<'_> {
    pub fn send(&mut self, frames: &EpisodeFrames, timeout: Duration) -> Result<(), IpcError> {
        self.publisher.send(frames, timeout)
    }

    /// Sends an encoded message as it came (a bridge relaying another host's).
    pub fn send_bytes(&mut self, bytes: &[u8], timeout: Duration) -> Result<(), IpcError> {
        self.publisher.send_bytes(bytes, timeout)
    }
}

/// Sends an actor's rounds to the learner; never drops one silently.
pub struct RolloutSender<'a> {
    publisher: ReliablePublisher<'a>,
}

impl RolloutSender<'_> {
    pub fn send(&mut self, rollout: &Rollout, timeout: Duration) -> Result<(), IpcError> {
        self.publisher.send(rollout, timeout)
    }

    /// Sends an encoded message as it came (a bridge relaying another host's).
    pub fn send_bytes(&mut self, bytes: &[u8], timeout: Duration) -> Result<(), IpcError> {
        self.publisher.send_bytes(bytes, timeout)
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
        let mut bytes = std::mem::take(&mut self.scratch);
        codec::encode_into(weights, &mut bytes);
        let result = self.publish_bytes(&bytes);
        self.scratch = bytes;
        result
    }

    /// Publishes an encoded weights message as it came (a bridge relaying the hub's).
    pub fn publish_bytes(&mut self, bytes: &[u8]) -> Result<(), IpcError> {
        self.publisher
            .loan_slice_uninit(bytes.len())
            .map_err(iox("loaning a weights sample"))?
            .write_from_slice(bytes)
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
        self.each(|bytes| match codec::decode::<Weights>(bytes) {
            Ok(w) => newest = Some(w),
            Err(why) => tracing::warn!("dropped a weights message: {why}"),
        })?;
        Ok(newest)
    }

    /// The last message published since the last call, undecoded (a bridge relays it).
    pub fn latest_bytes(&self) -> Result<Option<Vec<u8>>, IpcError> {
        let mut newest = None;
        self.each(|bytes| newest = Some(bytes.to_vec()))?;
        Ok(newest)
    }

    fn each(&self, mut take: impl FnMut(&[u8])) -> Result<(), IpcError> {
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(iox("receiving weights"))?
        {
            take(sample.payload());
        }
        Ok(())
    }
}

/// Answers requests on `dtsil/buffer`.
pub struct BufferServer {
    server: Server<Ipc, [u8], (), [u8], ()>,
}

impl BufferServer {
    /// Answers every waiting request with `answer(request bytes)`; returns how many.
    pub fn serve(&self, mut answer: impl FnMut(&[u8]) -> Vec<u8>) -> Result<usize, IpcError> {
        self.serve_some(|request| Some(answer(request)))
    }

    /// As [`Self::serve`], but a request `answer` has no answer for (`None`) goes
    /// unanswered: its client waits as it would for a buffer service that is away.
    pub fn serve_some(
        &self,
        mut answer: impl FnMut(&[u8]) -> Option<Vec<u8>>,
    ) -> Result<usize, IpcError> {
        let mut count = 0;
        while let Some(request) = self.server.receive().map_err(iox("receiving a request"))? {
            count += 1;
            let Some(reply) = answer(request.payload()) else {
                continue;
            };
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
            if !self.endpoint.sleep_while_running(RETRY_PAUSE) {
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
