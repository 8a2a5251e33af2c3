//! What the learner asks the buffer service: its statistics after each update, a sync
//! round's commit, the SL windows of Eq. 3. Sync mode waits for every answer, since a run
//! that must repeat exactly cannot go on without one; async mode asks once per update while
//! the service is away (killed, restarting) and goes on without its answers until it is back.

use experiment::config::DtsilConfig;
use experiment::follow::FollowRules;
use ipc::{BufferClient, IpcError};
use protocol::{BufferRequest, BufferResponse, SlWindow, Stats};
use std::time::{Duration, Instant};

/// How long a request may take in sync mode (and a commit in either).
const IPC_TIMEOUT: Duration = Duration::from_secs(60);
/// Async mode: how long a request may take before the learner goes on without it (SL
/// batches left out, the last statistics reported) until the next update.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);

pub struct BufferRequests<'a> {
    client: BufferClient<'a>,
    sync: bool,
    /// Async mode: since when the buffer service has not answered.
    away_since: Option<Instant>,
    /// When the update in progress started.
    update_started: Instant,
    /// The last statistics the buffer gave.
    last_stats: Stats,
}

impl<'a> BufferRequests<'a> {
    pub fn new(client: BufferClient<'a>, sync: bool) -> Self {
        Self {
            client,
            sync,
            away_since: None,
            update_started: Instant::now(),
            last_stats: Stats::default(),
        }
    }

    /// An update begins: a buffer that was away is asked again, once.
    pub fn start_update(&mut self, at: Instant) {
        self.update_started = at;
    }

    /// The buffer did not answer during the update in progress.
    pub fn away_during_update(&self) -> bool {
        self.away_since.is_some_and(|t| t > self.update_started)
    }

    fn ask(&mut self, request: &BufferRequest) -> Result<BufferResponse, IpcError> {
        self.client.request(request, IPC_TIMEOUT)
    }

    /// The answer, or `None` in async mode while the buffer service is away.
    fn ask_unless_away(
        &mut self,
        request: &BufferRequest,
    ) -> Result<Option<BufferResponse>, IpcError> {
        if self.sync {
            return self.ask(request).map(Some);
        }
        if self.away_during_update() {
            return Ok(None);
        }
        match self.client.request(request, ANSWER_TIMEOUT) {
            Ok(answer) => {
                if let Some(since) = self.away_since.take() {
                    tracing::info!(
                        "the buffer service is back after {:.1} s",
                        since.elapsed().as_secs_f64()
                    );
                }
                Ok(Some(answer))
            }
            Err(IpcError::Terminated) => Err(IpcError::Terminated),
            Err(e) => {
                if self.away_since.is_none() {
                    tracing::warn!(
                        "the buffer service does not answer ({e}): updating without SL batches until it is back"
                    );
                }
                self.away_since = Some(Instant::now());
                Ok(None)
            }
        }
    }

    /// The buffer's statistics (the last ones while it is away).
    pub fn stats(&mut self) -> Result<Stats, IpcError> {
        match self.ask_unless_away(&BufferRequest::Stats)? {
            Some(BufferResponse::Stats(s)) => {
                self.last_stats = s.clone();
                Ok(s)
            }
            None => Ok(self.last_stats.clone()),
            Some(other) => Err(unexpected("stats", &other)),
        }
    }

    /// Sync mode: the buffer ingests the round's episodes before anyone samples from it.
    pub fn commit(&mut self, round: u64) -> Result<(), IpcError> {
        match self.ask(&BufferRequest::Commit { round })? {
            BufferResponse::Committed(_) => Ok(()),
            other => Err(unexpected("commit", &other)),
        }
    }

    /// Eq. 3's windows of buffer trajectories, starting at chunk starts and drawn with
    /// `seed`; `None` when the buffer has none (or is away).
    pub fn sl_windows(
        &mut self,
        seed: u64,
        dtsil: &DtsilConfig,
    ) -> Result<Option<Vec<SlWindow>>, IpcError> {
        let step = FollowRules::of(dtsil).chunk_step() as u32;
        let request = BufferRequest::SlBatch {
            seed,
            batch: dtsil.sl_batch as u32,
            window: step,
            lookahead: dtsil.delta_t as u32,
            align: dtsil.sl_starts.align(step as usize) as u32,
        };
        match self.ask_unless_away(&request)? {
            None => Ok(None),
            Some(BufferResponse::SlBatch(windows)) if windows.is_empty() => Ok(None),
            // Only windows of the shape asked for: a longer one would size the batch.
            Some(BufferResponse::SlBatch(windows)) => Ok(Some(
                windows
                    .into_iter()
                    .filter(|w| w.actions.len() <= step as usize)
                    .take(dtsil.sl_batch)
                    .collect(),
            )),
            Some(other) => Err(unexpected("SL batch", &other)),
        }
    }
}

fn unexpected(request: &'static str, answer: &BufferResponse) -> IpcError {
    IpcError::UnexpectedAnswer {
        request,
        answer: format!("{answer:?}"),
    }
}
