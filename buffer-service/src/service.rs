//! The live buffer service: episodes in over iceoryx2, Alg. 2 on each, every accepted one
//! logged durably; demo, SL, stats and entry requests answered in between.

use crate::core::BufferCore;
use crate::persist::{PersistError, Store};
use envs::Domain;
use experiment::config::BufferConfig;
use ipc::{Endpoint, IpcError};
use protocol::{BufferRequest, BufferResponse, Episode, RunId, codec};
use std::path::Path;
use std::time::{Duration, Instant};

/// Episodes taken per turn before pending requests are answered, so demo latency stays
/// low while many actors stream.
const EPISODES_PER_TURN: usize = 64;
/// The longest sleep between two looks at the queues (wake-ups usually come sooner).
const IDLE_WAIT: Duration = Duration::from_millis(10);
const PROGRESS_EVERY: Duration = Duration::from_secs(30);

/// Why the service stopped before a termination signal asked it to.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Persist(#[from] PersistError),
}

/// Runs the service of `run` on the data in `data_dir` until a termination signal; `env`
/// names what the embeddings are in its statistics.
pub fn serve(
    run: &RunId,
    config: BufferConfig,
    env: Box<dyn Domain>,
    data_dir: &Path,
) -> Result<(), ServiceError> {
    let (mut store, buffer, ledger, recovery) = Store::open(data_dir)?;
    let mut core = BufferCore::new(buffer, config);
    core.know_env(env);
    core.ledger = ledger;
    core.incarnation = protocol::run::incarnation();
    tracing::info!(
        "restored {} episodes ({} from the snapshot, {} from the log), {} entries, from {}",
        core.buffer.episodes_ingested(),
        recovery.snapshot_episodes,
        recovery.log_episodes,
        core.buffer.len(),
        data_dir.display()
    );
    if let Some(cut) = &recovery.cut {
        tracing::warn!(
            "cut {} bytes of damaged log tail ({})",
            cut.bytes,
            cut.reason
        );
    }

    let endpoint = Endpoint::join(run, "buffer")?;
    let episodes = endpoint.episode_receiver()?;
    let frames = endpoint.frames_receiver()?;
    let requests = endpoint.buffer_server()?;
    let wakeup = endpoint.buffer_wakeup()?;
    tracing::info!("buffer service of run '{run}' is up");

    let fsync_interval = Duration::from_millis(core.config.fsync_interval_ms);
    let snapshot_interval = Duration::from_secs(core.config.snapshot_interval_s);
    let mut last_sync = Instant::now();
    let mut last_snapshot = Instant::now();
    let mut last_progress = Instant::now();
    let mut snapshot_due = false;
    let mut store_error = None;

    while endpoint.is_running() {
        let wait = if store.unsynced() > 0 {
            fsync_interval
                .saturating_sub(last_sync.elapsed())
                .min(IDLE_WAIT)
        } else {
            IDLE_WAIT
        };
        wakeup.wait(wait)?;
        loop {
            let mut taken = 0;
            let mut frames_error = None;
            episodes.drain(EPISODES_PER_TURN, |sender, bytes| {
                // An actor sends an episode's frames before the episode: whatever frames
                // have come are taken before each episode.
                if let Err(e) = frames.drain(usize::MAX, |_, f| core.accept_frames(f)) {
                    frames_error.get_or_insert(e);
                }
                taken += 1;
                core.note_received(sender);
                if let Err(e) = accept(&mut core, &mut store, bytes) {
                    store_error.get_or_insert(e);
                }
            })?;
            if let Some(e) = store_error.take() {
                return Err(e.into());
            }
            if let Some(e) = frames_error {
                return Err(e.into());
            }
            snapshot_due |= taken > 0;
            requests.serve(|bytes| match codec::decode::<BufferRequest>(bytes) {
                Ok(BufferRequest::Commit { round }) => {
                    let answer = match commit(&mut core, &mut store, round) {
                        Ok(n) => BufferResponse::Committed(n),
                        Err(e) => {
                            let answer = BufferResponse::Error(e.to_string());
                            store_error.get_or_insert(e);
                            answer
                        }
                    };
                    codec::encode(&answer)
                }
                _ => core.answer_bytes(bytes),
            })?;
            if let Some(e) = store_error.take() {
                return Err(e.into());
            }
            if taken < EPISODES_PER_TURN {
                break;
            }
        }
        if store.unsynced() > 0 && last_sync.elapsed() >= fsync_interval {
            store.sync()?;
            core.unsynced = 0;
            core.ledger.mark_durable();
            last_sync = Instant::now();
        }
        if snapshot_due && last_snapshot.elapsed() >= snapshot_interval {
            store.snapshot(&core.buffer, &core.ledger)?;
            core.ledger.mark_durable();
            last_snapshot = Instant::now();
            snapshot_due = false;
        }
        if last_progress.elapsed() >= PROGRESS_EVERY {
            let s = core.stats();
            tracing::info!(
                "{} episodes, {} steps, {} entries, best return {}, {} rejected",
                s.episodes,
                s.steps,
                s.entries,
                s.best.map_or("-".into(), |b| b.ret.to_string()),
                core.rejected_total()
            );
            last_progress = Instant::now();
        }
    }
    store.snapshot(&core.buffer, &core.ledger)?;
    tracing::info!(
        "stopped; {} episodes held durably in {}",
        core.buffer.episodes_ingested(),
        data_dir.display()
    );
    Ok(())
}

/// Takes one message off the episode service: rejected (and counted) unless it decodes,
/// has this protocol's version, passes the checks, is not in the buffer already and is the
/// next of its (actor, env); logged before it changes the buffer.
fn accept(core: &mut BufferCore, store: &mut Store, bytes: &[u8]) -> Result<(), PersistError> {
    let episode = match codec::decode::<Episode>(bytes) {
        Ok(ep) => ep,
        Err(why) => {
            core.reject(why);
            return Ok(());
        }
    };
    // A sync round's episodes are held and then taken in order at its commit, so only the
    // ones already in the buffer are turned away here.
    let checked = core
        .check(&episode)
        .and_then(|()| match episode.header.round {
            None => core.ledger.admit(&episode.header, Instant::now()),
            Some(_) if core.ledger.has(&episode.header) => Err(protocol::Rejection::Duplicate),
            Some(_) => Ok(()),
        });
    if let Err(why) = checked {
        core.discard_frames(&episode.header);
        core.reject(why);
        return Ok(());
    }
    if episode.header.round.is_some() {
        core.hold(episode, codec::body(bytes));
        return Ok(());
    }
    ingest(core, store, &episode, codec::body(bytes))
}

/// Logs an accepted episode, then applies Alg. 2 to it.
fn ingest(
    core: &mut BufferCore,
    store: &mut Store,
    episode: &Episode,
    body: &[u8],
) -> Result<(), PersistError> {
    store.append(body)?;
    let frames = core.frames_for(episode);
    core.buffer.update_with_frames(episode, frames);
    core.ledger.note(&episode.header);
    let steps = episode.steps.len() as u64;
    core.hosts
        .count(episode.header.actor, steps, Instant::now());
    core.unsynced = store.unsynced();
    Ok(())
}

/// Sync mode: ingests the held-back episodes of rounds ≤ `round`; returns how many.
fn commit(core: &mut BufferCore, store: &mut Store, round: u64) -> Result<u64, PersistError> {
    let due = core.take_committed(round);
    for (episode, body) in &due {
        ingest(core, store, episode, body)?;
    }
    Ok(due.len() as u64)
}
