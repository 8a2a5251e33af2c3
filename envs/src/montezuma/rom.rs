//! The ROM ALE runs: found, and checked (exists, size, md5, file name) before ALE sees it,
//! because ALE 0.6 ends the process on a ROM it cannot load.

use md5::{Digest, Md5};
use std::fmt;
use std::path::{Path, PathBuf};

/// ALE knows a game by its ROM's file name.
pub const FILE_NAME: &str = "montezuma_revenge.bin";
pub const SIZE: u64 = 8_192;
/// `ale_py/roms/montezuma_revenge.bin` of the ale-py wheel.
pub const MD5: &str = "3347a6dd59049b15a38394aa2dafa585";
/// Where `deploy/fetch-atari.sh` puts it, under the cache root.
const CACHE_SUBDIR: &str = "atari-roms";
/// How to get a good ROM, for every error.
pub const FIX: &str = "run deploy/fetch-atari.sh (it puts montezuma_revenge.bin from the ale-py wheel in .cache/atari-roms/), or set env.rom (--rom) to that file";

/// The ROM when none is named: `DTSIL_ROM`, else the cache's (`DTSIL_CACHE`, else this
/// checkout's `.cache/`).
pub fn default_path() -> PathBuf {
    if let Some(path) = std::env::var_os("DTSIL_ROM") {
        return PathBuf::from(path);
    }
    let cache = std::env::var_os("DTSIL_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../.cache"));
    cache.join(CACHE_SUBDIR).join(FILE_NAME)
}

/// What is wrong with a ROM file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RomProblem {
    Unreadable(String),
    Size(u64),
    Md5(String),
    Name,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RomError {
    pub path: PathBuf,
    pub problem: RomProblem,
}

impl fmt::Display for RomError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let path = self.path.display();
        match &self.problem {
            RomProblem::Unreadable(e) => write!(f, "cannot read the Atari ROM {path}: {e}")?,
            RomProblem::Size(n) => write!(f, "the Atari ROM {path} has {n} bytes, not {SIZE}")?,
            RomProblem::Md5(found) => write!(f, "the Atari ROM {path} has md5 {found}, not {MD5}")?,
            RomProblem::Name => write!(
                f,
                "the Atari ROM {path} must be named {FILE_NAME} (ALE knows the game by the name)"
            )?,
        }
        write!(f, "; {FIX}")
    }
}

impl std::error::Error for RomError {}

/// `path` (or [`default_path`]) if it holds the pinned ROM under its own name.
pub fn check(path: Option<&Path>) -> Result<PathBuf, RomError> {
    let path = path.map_or_else(default_path, Path::to_owned);
    let fail = |problem| RomError {
        path: path.clone(),
        problem,
    };
    let size = std::fs::metadata(&path)
        .map_err(|e| fail(RomProblem::Unreadable(e.to_string())))?
        .len();
    if size != SIZE {
        return Err(fail(RomProblem::Size(size)));
    }
    let bytes = std::fs::read(&path).map_err(|e| fail(RomProblem::Unreadable(e.to_string())))?;
    let digest: String = Md5::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    if digest != MD5 {
        return Err(fail(RomProblem::Md5(digest)));
    }
    if path.file_name().and_then(|n| n.to_str()) != Some(FILE_NAME) {
        return Err(fail(RomProblem::Name));
    }
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str, bytes: &[u8]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dtsil-rom-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn a_missing_short_or_wrong_rom_names_the_path_and_the_fix() {
        let missing = check(Some(Path::new("/nonexistent/montezuma_revenge.bin"))).unwrap_err();
        assert!(matches!(missing.problem, RomProblem::Unreadable(_)));
        let line = missing.to_string();
        assert!(
            line.contains("/nonexistent/montezuma_revenge.bin"),
            "{line}"
        );
        assert!(line.contains("deploy/fetch-atari.sh"), "{line}");
        assert!(!line.contains('\n'));

        let short = check(Some(&scratch(FILE_NAME, b"not a rom"))).unwrap_err();
        assert_eq!(short.problem, RomProblem::Size(9));

        let wrong = check(Some(&scratch(FILE_NAME, &[0u8; SIZE as usize]))).unwrap_err();
        assert_eq!(
            wrong.problem,
            RomProblem::Md5("0829f71740aab1ab98b33eae21dee122".into())
        );
    }
}
