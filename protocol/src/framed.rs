//! Files that must survive crashes and reveal damage.
//!
//! Whole files (buffer snapshots, learner checkpoints): `MAGIC` (8 bytes), format version
//! (u32), CRC32 of the body (u32), body length (u64), body. Written to a temporary file,
//! fsync'd and renamed, so a crash leaves the old file or the new one, never half of one.
//!
//! Records of append-only files (the buffer's episode log, an actor's outbox): body length
//! (u32), CRC32 of the body (u32), body; a crash while appending leaves a torn last record,
//! found and cut when the file is read.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

const HEADER_LEN: usize = 24;

/// Writes `body` framed under `magic` and `version` to `path`, atomically.
pub fn write(path: &Path, magic: &[u8; 8], version: u32, body: &[u8]) -> std::io::Result<()> {
    let mut bytes = Vec::with_capacity(HEADER_LEN + body.len());
    bytes.extend_from_slice(magic);
    bytes.extend_from_slice(&version.to_le_bytes());
    bytes.extend_from_slice(&crc32fast::hash(body).to_le_bytes());
    bytes.extend_from_slice(&(body.len() as u64).to_le_bytes());
    bytes.extend_from_slice(body);
    let mut tmp_name = path.file_name().unwrap_or_default().to_owned();
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    let written = fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(&bytes)?;
        f.sync_all()
    });
    if let Err(e) = written.and_then(|()| fs::rename(&tmp, path)) {
        // A full disk leaves the old file as it was and no half-written one next to it.
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    // The rename itself must reach the disk too.
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::File::open(dir)?.sync_all()?;
    }
    Ok(())
}

/// Opens `path` for appending (created if missing) after cutting what a writer killed
/// half-way through its last item left: `whole` says how many of the file's first bytes are
/// whole items. Returns the file and those bytes; `item` names an item in the warning
/// ("line", "record").
pub fn open_to_append(
    path: &Path,
    item: &str,
    whole: impl FnOnce(&[u8]) -> usize,
) -> std::io::Result<(fs::File, Vec<u8>)> {
    let mut bytes = match fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e),
    };
    let file = fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    let whole = whole(&bytes);
    if whole < bytes.len() {
        tracing::warn!(
            "{}: cut a half-written last {item} ({} bytes)",
            path.display(),
            bytes.len() - whole
        );
        file.set_len(whole as u64)?;
        bytes.truncate(whole);
    }
    Ok((file, bytes))
}

/// One record of an append-only file.
pub fn record(body: &[u8]) -> Vec<u8> {
    let mut record = Vec::with_capacity(body.len() + 8);
    record.extend_from_slice(&(body.len() as u32).to_le_bytes());
    record.extend_from_slice(&crc32fast::hash(body).to_le_bytes());
    record.extend_from_slice(body);
    record
}

/// The first record of `bytes`: (its body, bytes used), or why the bytes do not start with a
/// whole, intact record. A length above `max_len` is damage, not a record.
pub fn split_record(bytes: &[u8], max_len: u32) -> Result<(&[u8], usize), String> {
    if bytes.len() < 8 {
        return Err(format!("torn record header ({} bytes)", bytes.len()));
    }
    let len = u32::from_le_bytes(bytes[..4].try_into().expect("4 bytes"));
    let crc = u32::from_le_bytes(bytes[4..8].try_into().expect("4 bytes"));
    if len > max_len {
        return Err(format!("implausible record length {len}"));
    }
    let end = 8 + len as usize;
    if bytes.len() < end {
        return Err(format!(
            "torn record ({} of {} bytes)",
            bytes.len() - 8,
            len
        ));
    }
    let body = &bytes[8..end];
    if crc32fast::hash(body) != crc {
        return Err("record checksum mismatch".into());
    }
    Ok((body, end))
}

/// Why a framed file could not be read.
#[derive(Debug)]
pub enum FrameError {
    Io(std::io::Error),
    /// The damage, in a few words ("checksum mismatch", …).
    Damaged(String),
}

/// Reads the body of a framed file, checking magic, version, length and checksum.
pub fn read(path: &Path, magic: &[u8; 8], version: u32) -> Result<Vec<u8>, FrameError> {
    let bytes = fs::read(path).map_err(FrameError::Io)?;
    parse(&bytes, magic, version).map(<[u8]>::to_vec)
}

/// Moves a damaged framed file out of the way of the next write as `<its name>.corrupt`,
/// kept for a look, and says where it went.
pub fn set_aside(path: &Path) -> std::io::Result<PathBuf> {
    let mut name = path.as_os_str().to_owned();
    name.push(".corrupt");
    let aside = PathBuf::from(name);
    fs::rename(path, &aside)?;
    Ok(aside)
}

/// The body of a framed file's bytes, checking magic, version, length and checksum.
pub fn parse<'a>(bytes: &'a [u8], magic: &[u8; 8], version: u32) -> Result<&'a [u8], FrameError> {
    let damaged = |why: &str| FrameError::Damaged(why.to_owned());
    if bytes.len() < HEADER_LEN || &bytes[..8] != magic {
        return Err(damaged("bad header"));
    }
    let found = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if found != version {
        return Err(FrameError::Damaged(format!(
            "format version {found}, expected {version}"
        )));
    }
    let crc = u32::from_le_bytes(bytes[12..16].try_into().expect("4 bytes"));
    let len = u64::from_le_bytes(bytes[16..24].try_into().expect("8 bytes"));
    let body = &bytes[HEADER_LEN..];
    if body.len() as u64 != len {
        return Err(damaged("truncated"));
    }
    if crc32fast::hash(body) != crc {
        return Err(damaged("checksum mismatch"));
    }
    Ok(body)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_names_damage() {
        let dir = std::env::temp_dir().join(format!("dtsil-framed-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.bin");
        write(&path, b"TESTMAGC", 3, b"hello").unwrap();
        assert_eq!(read(&path, b"TESTMAGC", 3).unwrap(), b"hello");
        let why = |r: Result<Vec<u8>, FrameError>| match r {
            Err(FrameError::Damaged(w)) => w,
            other => panic!("{other:?}"),
        };
        assert_eq!(why(read(&path, b"OTHERMAG", 3)), "bad header");
        assert!(why(read(&path, b"TESTMAGC", 4)).contains("format version 3"));
        let mut bytes = fs::read(&path).unwrap();
        *bytes.last_mut().unwrap() ^= 1;
        fs::write(&path, &bytes).unwrap();
        assert_eq!(why(read(&path, b"TESTMAGC", 3)), "checksum mismatch");
        bytes.pop();
        fs::write(&path, &bytes).unwrap();
        assert_eq!(why(read(&path, b"TESTMAGC", 3)), "truncated");
        fs::remove_dir_all(&dir).unwrap();
    }
}
