//! Durability: an append-only log of accepted episodes (length-prefixed postcard with a
//! CRC32 per record, fsync'd in groups) plus periodic snapshots of the whole buffer, written
//! to a temporary file and renamed. A restart loads the snapshot and replays the log after
//! it; a torn or corrupt tail is reported, saved aside and cut, never silently accepted.

mod error;

pub use error::{PersistError, RecordDamage, SnapshotDamage, StoreError};

use crate::buffer::{BufferState, TrajectoryBuffer};
use crate::ledger::Ledger;
use error::{read_error, write_error};
use protocol::Episode;
use protocol::framed::{self, FrameError};
use serde::{Deserialize, Serialize};
use std::fs::{self, File, OpenOptions};
use std::io::{ErrorKind, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

const LOG_MAGIC: &[u8; 8] = b"DTSILLOG";
const SNAPSHOT_MAGIC: &[u8; 8] = b"DTSILSNP";
/// Version of the log's format (bumped with `protocol::PROTOCOL_VERSION` changes that alter
/// `Episode`).
const LOG_VERSION: u32 = 1;
/// Version of the snapshot's format (bumped when `BufferState` or `Ledger` change); a
/// snapshot of another version is set aside and the buffer rebuilt from the log.
const SNAPSHOT_VERSION: u32 = 3;
const LOG_HEADER_LEN: u64 = 12;
/// A record longer than this is damage, not an episode.
const MAX_RECORD_LEN: u32 = 256 << 20;

pub const LOG_FILE: &str = "episodes.log";
pub const SNAPSHOT_FILE: &str = "snapshot.bin";

/// A torn or corrupt log tail, cut off at a restart.
#[derive(Debug, Clone, PartialEq)]
pub struct LogCut {
    /// Where the intact records end.
    pub at: u64,
    pub bytes: u64,
    pub reason: RecordDamage,
    /// Where the cut bytes were saved, for a look.
    pub saved_to: PathBuf,
}

/// What a restart found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recovery {
    pub snapshot_episodes: u64,
    pub log_episodes: u64,
    pub cut: Option<LogCut>,
    /// Why the snapshot was set aside (as `snapshot.bin.corrupt`) and the whole log replayed.
    pub snapshot_discarded: Option<SnapshotDamage>,
}

/// A snapshot's content.
#[derive(Serialize, Deserialize)]
pub struct Snapshot {
    /// The log length this snapshot includes; records after it are replayed.
    pub log_offset: u64,
    pub state: BufferState,
    pub ledger: Ledger,
}

/// The buffer's files in one directory.
pub struct Store {
    dir: PathBuf,
    log: File,
    log_len: u64,
    synced_len: u64,
    unsynced_records: u64,
}

impl Store {
    /// Opens (or creates) the store in `dir` and restores the buffer it holds, with the
    /// ledger of its episodes (all of them durable).
    pub fn open(dir: &Path) -> Result<(Self, TrajectoryBuffer, Ledger, Recovery), PersistError> {
        fs::create_dir_all(dir).map_err(write_error("create data directory", dir))?;
        let mut recovery = Recovery::default();
        let snapshot_path = dir.join(SNAPSHOT_FILE);
        let snapshot = match read_snapshot(&snapshot_path)? {
            SnapshotFile::Absent => None,
            SnapshotFile::Intact(snapshot) => Some(*snapshot),
            // The log holds every episode: a damaged snapshot is set aside and the buffer
            // rebuilt from the whole log.
            SnapshotFile::Damaged(why) => {
                let aside = framed::set_aside(&snapshot_path).map_err(write_error(
                    "move aside the corrupt snapshot",
                    &snapshot_path,
                ))?;
                tracing::warn!(
                    "snapshot {} is corrupt ({why}): moved to {}, rebuilding the buffer from {LOG_FILE}",
                    snapshot_path.display(),
                    aside.display()
                );
                recovery.snapshot_discarded = Some(why);
                None
            }
        };
        let (log_offset, state, mut ledger) = match snapshot {
            Some(snapshot) => {
                recovery.snapshot_episodes = snapshot.state.episodes_ingested;
                (snapshot.log_offset, snapshot.state, snapshot.ledger)
            }
            None => (LOG_HEADER_LEN, BufferState::default(), Ledger::default()),
        };
        let mut buffer = TrajectoryBuffer::from_state(state);

        let log_path = dir.join(LOG_FILE);
        let mut log = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&log_path)
            .map_err(write_error("open episode log", &log_path))?;
        let mut bytes = Vec::new();
        log.read_to_end(&mut bytes)
            .map_err(read_error("read episode log", &log_path))?;
        if bytes.is_empty() {
            let mut header = LOG_MAGIC.to_vec();
            header.extend_from_slice(&LOG_VERSION.to_le_bytes());
            log.write_all(&header)
                .and_then(|_| log.sync_all())
                .map_err(write_error("write episode log", &log_path))?;
            bytes = header;
        }
        check_log_header(&log_path, &bytes)?;
        if log_offset > bytes.len() as u64 {
            return Err(PersistError::LogShorterThanSnapshot {
                snapshot: snapshot_path,
                log: log_path,
                covers: log_offset,
                len: bytes.len() as u64,
            });
        }

        let (offset, damage) = for_each_record(&bytes, log_offset as usize, |episode| {
            buffer.update(&episode);
            ledger.note(&episode.header);
            recovery.log_episodes += 1;
        });
        if let Some(reason) = damage {
            let cut = &bytes[offset..];
            let cut_path = dir.join(format!("{LOG_FILE}.cut-at-{offset}"));
            fs::write(&cut_path, cut)
                .map_err(write_error("save the cut log tail to", &cut_path))?;
            log.set_len(offset as u64)
                .and_then(|_| log.sync_all())
                .map_err(write_error("cut the log tail of", &log_path))?;
            tracing::warn!(
                "episode log {}: {reason} at byte {offset}; cut {} bytes (saved to {})",
                log_path.display(),
                cut.len(),
                cut_path.display()
            );
            recovery.cut = Some(LogCut {
                at: offset as u64,
                bytes: cut.len() as u64,
                reason,
                saved_to: cut_path,
            });
        }
        log.seek(SeekFrom::End(0))
            .map_err(read_error("seek in episode log", &log_path))?;
        // What the log holds may still be in the page cache of a process that died.
        log.sync_data().map_err(write_error("fsync", &log_path))?;
        ledger.mark_durable();
        let store = Self {
            dir: dir.to_owned(),
            log,
            log_len: offset as u64,
            synced_len: offset as u64,
            unsynced_records: 0,
        };
        Ok((store, buffer, ledger, recovery))
    }

    /// Appends one accepted episode, given as its postcard encoding. Durable after `sync`.
    pub fn append(&mut self, episode_postcard: &[u8]) -> Result<(), PersistError> {
        let record = framed::record(episode_postcard);
        self.log
            .write_all(&record)
            .map_err(write_error("append to", &self.dir.join(LOG_FILE)))?;
        self.log_len += record.len() as u64;
        self.unsynced_records += 1;
        Ok(())
    }

    /// Records appended since the last sync.
    pub fn unsynced(&self) -> u64 {
        self.unsynced_records
    }

    /// Makes every appended record durable (one fsync for the whole group).
    pub fn sync(&mut self) -> Result<(), PersistError> {
        if self.synced_len != self.log_len {
            self.log
                .sync_data()
                .map_err(write_error("fsync", &self.dir.join(LOG_FILE)))?;
            self.synced_len = self.log_len;
            self.unsynced_records = 0;
        }
        Ok(())
    }

    /// Writes a snapshot of `buffer` and its `ledger` (which must hold exactly the logged
    /// episodes).
    pub fn snapshot(
        &mut self,
        buffer: &TrajectoryBuffer,
        ledger: &Ledger,
    ) -> Result<(), PersistError> {
        self.sync()?;
        // Serialised from a borrow: the same bytes as `Snapshot`, without copying the state.
        #[derive(Serialize)]
        struct SnapshotRef<'a> {
            log_offset: u64,
            state: &'a BufferState,
            ledger: &'a Ledger,
        }
        let body = postcard::to_stdvec(&SnapshotRef {
            log_offset: self.log_len,
            state: buffer.state(),
            ledger,
        })
        .map_err(PersistError::EncodeSnapshot)?;
        let path = self.dir.join(SNAPSHOT_FILE);
        framed::write(&path, SNAPSHOT_MAGIC, SNAPSHOT_VERSION, &body)
            .map_err(write_error("write snapshot", &path))
    }
}

fn check_log_header(path: &Path, bytes: &[u8]) -> Result<(), PersistError> {
    if bytes.len() < LOG_HEADER_LEN as usize || &bytes[..8] != LOG_MAGIC {
        return Err(PersistError::NotALog {
            path: path.to_owned(),
        });
    }
    let found = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if found != LOG_VERSION {
        return Err(PersistError::LogVersion {
            path: path.to_owned(),
            found,
        });
    }
    Ok(())
}

/// Hands every intact record from `offset` on to `take`; returns where the intact records
/// end and, if they end before the bytes do, why.
fn for_each_record(
    bytes: &[u8],
    mut offset: usize,
    mut take: impl FnMut(Episode),
) -> (usize, Option<RecordDamage>) {
    while offset < bytes.len() {
        match decode_record(&bytes[offset..]) {
            Ok((episode, used)) => {
                take(episode);
                offset += used;
            }
            Err(reason) => return (offset, Some(reason)),
        }
    }
    (offset, None)
}

/// Reads the episodes of the log in `dir` without changing anything (up to `limit`); a
/// damaged tail is reported as a warning and left alone.
pub fn read_log(dir: &Path, limit: usize) -> Result<Vec<Episode>, PersistError> {
    let mut episodes = Vec::new();
    for_each_logged(dir, |ep| {
        if episodes.len() < limit {
            episodes.push(ep);
        }
    })?;
    Ok(episodes)
}

/// Hands each episode of the log in `dir` to `take`, in the order the buffer took them,
/// without keeping them; a damaged tail is reported as a warning and left alone.
pub fn for_each_logged(dir: &Path, take: impl FnMut(Episode)) -> Result<(), PersistError> {
    let path = dir.join(LOG_FILE);
    let bytes = fs::read(&path).map_err(read_error("read episode log", &path))?;
    check_log_header(&path, &bytes)?;
    let (_, damage) = for_each_record(&bytes, LOG_HEADER_LEN as usize, take);
    if let Some(reason) = damage {
        tracing::warn!(
            "episode log {}: {reason}; read the records before it",
            path.display()
        );
    }
    Ok(())
}

/// One log record: (episode, bytes used), or why the bytes are not a whole, intact record.
pub fn decode_record(bytes: &[u8]) -> Result<(Episode, usize), RecordDamage> {
    let (body, used) = framed::split_record(bytes, MAX_RECORD_LEN).map_err(RecordDamage::Frame)?;
    let episode: Episode = postcard::from_bytes(body).map_err(RecordDamage::Undecodable)?;
    Ok((episode, used))
}

/// What the snapshot file of a store holds.
enum SnapshotFile {
    Absent,
    Intact(Box<Snapshot>),
    Damaged(SnapshotDamage),
}

/// The snapshot at `path`; an error only if the file is there but cannot be read at all.
fn read_snapshot(path: &Path) -> Result<SnapshotFile, PersistError> {
    let body = match framed::read(path, SNAPSHOT_MAGIC, SNAPSHOT_VERSION) {
        Ok(body) => body,
        Err(FrameError::Io(e)) if e.kind() == ErrorKind::NotFound => {
            return Ok(SnapshotFile::Absent);
        }
        Err(FrameError::Io(e)) => return Err(read_error("read snapshot", path)(e)),
        Err(FrameError::Damaged(why)) => {
            return Ok(SnapshotFile::Damaged(SnapshotDamage::Frame(why)));
        }
    };
    Ok(match decode_snapshot(&body) {
        Ok(snapshot) => SnapshotFile::Intact(Box::new(snapshot)),
        Err(why) => SnapshotFile::Damaged(why),
    })
}

/// A snapshot from the body of its file: decoded, and its state checked (a state that
/// passed the checksum but not [`BufferState::check`] is damage too).
pub fn decode_snapshot(body: &[u8]) -> Result<Snapshot, SnapshotDamage> {
    let snapshot: Snapshot = postcard::from_bytes(body).map_err(SnapshotDamage::Undecodable)?;
    snapshot.state.check()?;
    Ok(snapshot)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::buffer::tests::episode;
    use std::collections::BTreeMap;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dtsil-store-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        dir
    }

    fn append(store: &mut Store, buffer: &mut TrajectoryBuffer, ep: &Episode) {
        store.append(&postcard::to_stdvec(ep).unwrap()).unwrap();
        buffer.update(ep);
    }

    #[test]
    fn restores_snapshot_plus_log_tail() {
        let dir = temp_dir("restore");
        let (mut store, mut buffer, _, _) = Store::open(&dir).unwrap();
        append(&mut store, &mut buffer, &episode(0, &[(1, 0.0), (2, 1.0)]));
        store.snapshot(&buffer, &Ledger::default()).unwrap();
        append(&mut store, &mut buffer, &episode(0, &[(2, 0.0), (3, 5.0)]));
        store.sync().unwrap();
        drop(store);
        let (_, restored, _, recovery) = Store::open(&dir).unwrap();
        assert_eq!(recovery.snapshot_episodes, 1);
        assert_eq!(recovery.log_episodes, 1);
        assert_eq!(restored.state(), buffer.state());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_ledger_comes_back_from_snapshot_and_log_and_is_durable() {
        let dir = temp_dir("ledger");
        let (mut store, mut buffer, mut ledger, _) = Store::open(&dir).unwrap();
        let numbered = |actor, env, n, x| {
            let mut ep = episode(0, &[(x, 0.0)]);
            ep.header.actor = actor;
            ep.header.env = env;
            ep.header.episode = n;
            ep
        };
        for ep in [numbered(0, 0, 0, 1), numbered(0, 1, 0, 2)] {
            append(&mut store, &mut buffer, &ep);
            ledger.note(&ep.header);
        }
        store.snapshot(&buffer, &ledger).unwrap();
        for ep in [numbered(0, 0, 1, 3), numbered(1, 0, 0, 4)] {
            append(&mut store, &mut buffer, &ep);
            ledger.note(&ep.header);
        }
        drop(store);
        let (_, _, restored, recovery) = Store::open(&dir).unwrap();
        assert_eq!((recovery.snapshot_episodes, recovery.log_episodes), (2, 2));
        let view = restored.of_actor(0, 1);
        assert_eq!(view.ingested, BTreeMap::from([(0, 2), (1, 1)]));
        assert_eq!(view.durable, view.ingested);
        assert_eq!(restored.of_actor(1, 1).durable, BTreeMap::from([(0, 1)]));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn cuts_a_torn_tail_and_keeps_it_aside() {
        let dir = temp_dir("torn");
        let (mut store, mut buffer, _, _) = Store::open(&dir).unwrap();
        append(&mut store, &mut buffer, &episode(0, &[(1, 0.0)]));
        append(&mut store, &mut buffer, &episode(0, &[(2, 0.0)]));
        store.sync().unwrap();
        drop(store);
        let log = dir.join(LOG_FILE);
        let len = fs::metadata(&log).unwrap().len();
        OpenOptions::new()
            .write(true)
            .open(&log)
            .unwrap()
            .set_len(len - 3)
            .unwrap();
        let (_, restored, _, recovery) = Store::open(&dir).unwrap();
        assert_eq!(restored.episodes_ingested(), 1);
        let cut = recovery.cut.unwrap();
        assert!(
            matches!(&cut.reason, RecordDamage::Frame(why) if why.starts_with("torn record")),
            "{}",
            cut.reason
        );
        assert_eq!(cut.at + cut.bytes, len - 3);
        assert_eq!(fs::read(&cut.saved_to).unwrap().len() as u64, cut.bytes);
        // The cut is permanent: the next start finds a clean log.
        let (_, again, _, recovery) = Store::open(&dir).unwrap();
        assert_eq!(again.episodes_ingested(), 1);
        assert_eq!(recovery.cut, None);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_corrupt_snapshot_is_set_aside_and_the_log_rebuilds_the_buffer() {
        let dir = temp_dir("corrupt");
        let (mut store, mut buffer, _, _) = Store::open(&dir).unwrap();
        append(&mut store, &mut buffer, &episode(0, &[(1, 0.0), (2, 1.0)]));
        store.snapshot(&buffer, &Ledger::default()).unwrap();
        append(&mut store, &mut buffer, &episode(0, &[(2, 0.0), (3, 5.0)]));
        store.sync().unwrap();
        drop(store);
        let snap = dir.join(SNAPSHOT_FILE);
        let mut bytes = fs::read(&snap).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0xff;
        fs::write(&snap, bytes).unwrap();
        let (_, restored, _, recovery) = Store::open(&dir).unwrap();
        assert_eq!(restored.state(), buffer.state());
        assert_eq!(recovery.log_episodes, 2);
        assert_eq!(
            recovery.snapshot_discarded,
            Some(SnapshotDamage::Frame("checksum mismatch".into()))
        );
        assert!(!snap.exists() && dir.join("snapshot.bin.corrupt").exists());
        fs::write(dir.join(LOG_FILE), b"not a log at all").unwrap();
        let err = Store::open(&dir).err().unwrap();
        assert!(matches!(err, PersistError::NotALog { .. }), "{err}");
        assert!(err.to_string().contains("not a dtsil episode log"), "{err}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_log_shorter_than_its_snapshot_stops_the_start() {
        let dir = temp_dir("short");
        let (mut store, mut buffer, _, _) = Store::open(&dir).unwrap();
        append(&mut store, &mut buffer, &episode(0, &[(1, 0.0)]));
        store.snapshot(&buffer, &Ledger::default()).unwrap();
        drop(store);
        let log = dir.join(LOG_FILE);
        OpenOptions::new()
            .write(true)
            .open(&log)
            .unwrap()
            .set_len(LOG_HEADER_LEN)
            .unwrap();
        let err = Store::open(&dir).err().unwrap();
        assert!(
            matches!(
                err,
                PersistError::LogShorterThanSnapshot {
                    len: LOG_HEADER_LEN,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("restore it"), "{err}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn reading_a_missing_log_names_the_file() {
        let dir = temp_dir("missing");
        let err = read_log(&dir, 10).unwrap_err();
        assert!(matches!(&err, PersistError::Read { path, .. } if *path == dir.join(LOG_FILE)));
        assert_eq!(err.to_string().lines().count(), 1);
        assert!(err.to_string().contains("episodes.log"), "{err}");
    }
}
