//! An actor's connection to the buffer service: demonstrations in, finished episodes out
//! through the [`Outbox`], and the ledger that confirms them.
//!
//! Async mode keeps acting while the buffer service is away (killed, restarting): episodes
//! wait in the outbox (the actor waits only when it is full), an episode starts with the
//! slot's last demonstration, and a short look at the ledger every round notices when the
//! service is back. Sync mode is patient instead: a buffer that does not answer in time is
//! an error, since a run that must repeat exactly cannot act on a stale demonstration.

use super::error::ActorError;
use super::outbox::Outbox;
use ipc::{BufferClient, Endpoint, EpisodeSender, IpcError};
use protocol::{
    ActorLedger, BufferRequest, BufferResponse, Demo, Embedding, Episode, SitOut, codec,
};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How long a request or a send may take while the buffer service answers.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);
/// How long a look at the ledger waits while the buffer service is away (once a round: the
/// longest an away buffer slows acting, and enough for a live one on a loaded machine).
const AWAY_TIMEOUT: Duration = Duration::from_secs(1);
/// Per env, the number of its next episode.
pub type NextEpisodes = BTreeMap<u32, u64>;

/// What a demonstration request came back with.
#[derive(Debug)]
pub enum DemoReply {
    /// Alg. 3 drew this demonstration.
    Drawn(Demo),
    /// The buffer holds no trajectory yet: the episode follows none.
    Empty,
    /// The buffer service is away: the caller falls back on the slot's last one.
    Away,
    /// Alg. 3 drew imitation of the kind the env sits out: it acts no episode this time.
    SitOut,
}

/// Whether the actor goes on, after a wait that a termination signal may have cut short.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// How often a waiting actor says why it waits.
const WAIT_REPORT_EVERY: Duration = Duration::from_secs(10);

pub struct BufferLink<'a> {
    endpoint: &'a Endpoint,
    episodes: EpisodeSender<'a>,
    client: BufferClient<'a>,
    outbox: Outbox,
    actor: u32,
    /// The host the actor runs on, named in every ledger request.
    host: String,
    /// Sync mode: every request waits up to `patient`, and a timeout is an error.
    patient: Option<Duration>,
    /// Since when the buffer service has not answered.
    away_since: Option<Instant>,
}

impl<'a> BufferLink<'a> {
    /// Connects actor `actor` of host `host` and waits for the buffer's first ledger (as
    /// long as it takes); returns the link and, per env, the number of the env's next
    /// episode: past both what the buffer holds and what the outbox kept from a previous run.
    pub fn connect(
        endpoint: &'a Endpoint,
        actor: u32,
        host: &str,
        outbox: Outbox,
        patient: Option<Duration>,
    ) -> Result<Option<(Self, NextEpisodes)>, ActorError> {
        let mut link = Self {
            endpoint,
            episodes: endpoint.episode_sender()?,
            client: endpoint.buffer_client(false)?,
            outbox,
            actor,
            host: host.to_owned(),
            patient,
            away_since: None,
        };
        let started = Instant::now();
        let mut reported = Instant::now();
        let ledger = loop {
            match link.ledger(ANSWER_TIMEOUT) {
                Ok(ledger) => break ledger,
                Err(IpcError::Terminated) => return Ok(None),
                Err(e) if patient.is_some_and(|p| started.elapsed() >= p) => {
                    return Err(e.into());
                }
                Err(e) => {
                    if reported.elapsed() >= WAIT_REPORT_EVERY {
                        tracing::warn!("waiting for the buffer service: {e}");
                        reported = Instant::now();
                    }
                    if !endpoint.sleep_while_running(AWAY_TIMEOUT) {
                        return Ok(None);
                    }
                }
            }
        };
        let mut next = ledger.ingested.clone();
        for (env, n) in link.outbox.next_episodes() {
            let e = next.entry(env).or_default();
            *e = (*e).max(n);
        }
        if !link.outbox.is_empty() {
            tracing::info!(
                "actor {actor}: {} episodes of an earlier run wait for the buffer's confirmation",
                link.outbox.len()
            );
        }
        link.confirm(&ledger)?;
        Ok(Some((link, next)))
    }

    fn ledger(&mut self, timeout: Duration) -> Result<ActorLedger, IpcError> {
        match self.client.request(
            &BufferRequest::Ledger {
                actor: self.actor,
                host: self.host.clone(),
            },
            timeout,
        )? {
            BufferResponse::Ledger(ledger) => Ok(ledger),
            other => Err(IpcError::UnexpectedAnswer {
                request: "ledger",
                answer: format!("{other:?}"),
            }),
        }
    }

    fn timeout(&self) -> Duration {
        match (self.patient, self.away_since) {
            (Some(p), _) => p,
            (None, None) => ANSWER_TIMEOUT,
            (None, Some(_)) => AWAY_TIMEOUT,
        }
    }

    /// Notes a failed request: an error when patient, else the buffer is away. A request
    /// cut short by a termination signal is neither: the actor's loop is about to stop.
    fn away(&mut self, error: IpcError) -> Result<(), ActorError> {
        if error == IpcError::Terminated {
            return Ok(());
        }
        if self.patient.is_some() {
            return Err(error.into());
        }
        if self.away_since.is_none() {
            tracing::warn!(
                "the buffer service does not answer ({error}); acting on, {} episodes kept",
                self.outbox.len()
            );
            self.away_since = Some(Instant::now());
        }
        Ok(())
    }

    fn confirm(&mut self, ledger: &ActorLedger) -> Result<(), ActorError> {
        if let Some(since) = self.away_since.take() {
            tracing::info!(
                "the buffer service is back after {:.1} s; {} episodes to confirm",
                since.elapsed().as_secs_f64(),
                self.outbox.len()
            );
        }
        self.outbox.confirm(ledger)?;
        self.send_unsent()
    }

    /// Sends what the running buffer service has not had yet, in order; stops at the first
    /// message it does not take.
    fn send_unsent(&mut self) -> Result<(), ActorError> {
        if self.away_since.is_some() {
            return Ok(());
        }
        let timeout = self.timeout();
        while let Some(message) = self.outbox.next_unsent() {
            if let Err(e) = self.episodes.send_bytes(message, timeout) {
                return self.away(e);
            }
            self.outbox.mark_sent();
        }
        Ok(())
    }

    /// Alg. 3 through the buffer service: a demonstration drawn with `seed` for an episode
    /// that starts at `start`, of an env that sits out the imitation draws `sit_out` names.
    pub fn demo(
        &mut self,
        seed: u64,
        start: Embedding,
        sit_out: SitOut,
    ) -> Result<DemoReply, ActorError> {
        if self.away_since.is_some() {
            return Ok(DemoReply::Away);
        }
        let request = BufferRequest::Demo {
            seed,
            start: Some(start),
            sit_out,
        };
        match self.client.request(&request, self.timeout()) {
            Ok(BufferResponse::Demo(Some(demo))) => Ok(DemoReply::Drawn(demo)),
            Ok(BufferResponse::Demo(None)) => Ok(DemoReply::Empty),
            Ok(BufferResponse::SitOut) => Ok(DemoReply::SitOut),
            Ok(other) => Err(IpcError::UnexpectedAnswer {
                request: "demo",
                answer: format!("{other:?}"),
            }
            .into()),
            Err(e) => self.away(e).map(|()| DemoReply::Away),
        }
    }

    /// Hands a finished episode over: kept in the outbox, sent when the buffer takes it.
    /// Waits while the outbox is full, unless a termination signal comes meanwhile.
    pub fn finish(&mut self, episode: &Episode) -> Result<Flow, ActorError> {
        self.outbox.push(episode, codec::encode(episode))?;
        self.send_unsent()?;
        let mut reported: Option<Instant> = None;
        while self.outbox.is_full() {
            if reported.is_none_or(|t| t.elapsed() >= WAIT_REPORT_EVERY) {
                tracing::warn!(
                    "{} episodes wait for the buffer service: the actor waits for it",
                    self.outbox.len()
                );
                reported = Some(Instant::now());
            }
            self.check_in()?;
            if self.outbox.is_full() && !self.endpoint.sleep_while_running(AWAY_TIMEOUT) {
                return Ok(Flow::Stop);
            }
        }
        Ok(Flow::Continue)
    }

    /// A look at the ledger (once a round): forgets what is durable, resends to a restarted
    /// service, notices a service that is back.
    pub fn check_in(&mut self) -> Result<(), ActorError> {
        let timeout = self.timeout();
        match self.ledger(timeout) {
            Ok(ledger) => self.confirm(&ledger),
            Err(e) => self.away(e),
        }
    }

    /// Sync mode: waits until the buffer has taken every episode sent (it must have them
    /// before the learner commits the round).
    pub fn flush(&mut self, timeout: Duration) -> Result<(), ActorError> {
        Ok(self.episodes.flush(timeout)?)
    }

    /// At the end: waits up to `timeout` for the buffer to confirm every episode (what is
    /// left stays in the spool for the next start). Returns how many are unconfirmed.
    pub fn drain(&mut self, timeout: Duration) -> usize {
        let started = Instant::now();
        while !self.outbox.is_empty() && started.elapsed() < timeout {
            if self.check_in().is_err() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.outbox.len()
    }
}
