//! Refuses to run a binary that is older than the sources it is built from, so a process
//! test never passes or fails on code that is no longer there.
//!
//! The sources of a binary are the workspace files in the dep-info file cargo writes next to
//! it (`target/<profile>/<name>.d`): the same list, and the same mtime rule, cargo uses to
//! decide that the binary needs building again. Manifests and crates the binary does not
//! depend on are not among them: most changes there (a dependency another crate adds, a
//! test's dev-dependency) relink nothing, so a check counting them would fail again right
//! after the build it asks for.
//! Without a dep-info file every non-test source of the workspace counts: each crate's
//! `Cargo.toml` and `src/**/*.rs`, the workspace `Cargo.toml` and `Cargo.lock`.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, SystemTime};

/// The command that makes every binary up to date.
const FIX: &str =
    "run `cargo build --workspace --bins --tests` before the tests (deploy/test.sh does)";

/// Panics with a one-line message naming the binary, the newer source and the fix when
/// `binary` is older than one of its sources. Checked once per binary per test process.
pub fn assert_up_to_date(binary: &Path) {
    static CHECKED: Mutex<Vec<(PathBuf, Result<(), String>)>> = Mutex::new(Vec::new());
    let mut checked = CHECKED.lock().unwrap_or_else(|e| e.into_inner());
    let verdict = match checked.iter().find(|(path, _)| path == binary) {
        Some((_, verdict)) => verdict.clone(),
        None => {
            let verdict = check(binary, &workspace_root());
            checked.push((binary.to_owned(), verdict.clone()));
            verdict
        }
    };
    drop(checked);
    if let Err(message) = verdict {
        panic!("{message}");
    }
}

/// The workspace this test crate belongs to.
pub fn workspace_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    root.canonicalize().unwrap_or(root)
}

/// `Err` with the message for the user when `binary` is older than one of its sources in
/// the workspace at `root`.
pub fn check(binary: &Path, root: &Path) -> Result<(), String> {
    let built = mtime(binary)
        .map_err(|e| format!("cannot read the time of {}: {e}; {FIX}", binary.display()))?;
    let sources = fs::read_to_string(binary.with_extension("d"))
        .ok()
        .and_then(|dep_info| dep_info_sources(&dep_info, root))
        .unwrap_or_else(|| workspace_sources(root));
    let mut newest: Option<(SystemTime, PathBuf)> = None;
    for source in sources {
        let Ok(time) = mtime(&source) else {
            return Err(format!(
                "{} was built from {}, which no longer exists: {FIX}",
                binary.display(),
                shown(&source, root)
            ));
        };
        if newest.as_ref().is_none_or(|(t, _)| time > *t) {
            newest = Some((time, source));
        }
    }
    match newest {
        Some((time, source)) if time > built => Err(format!(
            "{} is older than its source {} (changed {} after the binary was built): {FIX}",
            binary.display(),
            shown(&source, root),
            age(time.duration_since(built).unwrap_or_default())
        )),
        _ => Ok(()),
    }
}

fn mtime(path: &Path) -> std::io::Result<SystemTime> {
    fs::metadata(path)?.modified()
}

fn shown(path: &Path, root: &Path) -> String {
    path.strip_prefix(root)
        .unwrap_or(path)
        .display()
        .to_string()
}

fn age(d: Duration) -> String {
    match d.as_secs() {
        0 => format!("{} ms", d.as_millis()),
        s if s < 120 => format!("{s} s"),
        s if s < 7200 => format!("{} min", s / 60),
        s => format!("{} h", s / 3600),
    }
}

/// The workspace's non-test files among the prerequisites in a make-style dep-info file
/// (`target: a b c` on its first line, spaces in paths escaped with a backslash); `None` if
/// it has no such line.
fn dep_info_sources(dep_info: &str, root: &Path) -> Option<Vec<PathBuf>> {
    let line = dep_info.lines().next()?;
    let (_, prerequisites) = line.split_once(": ")?;
    let mut sources = Vec::new();
    let mut current = String::new();
    let mut chars = prerequisites.chars();
    while let Some(c) = chars.next() {
        match c {
            '\\' => current.extend(chars.next()),
            ' ' => sources.push(std::mem::take(&mut current)),
            c => current.push(c),
        }
    }
    sources.push(current);
    Some(
        sources
            .into_iter()
            .filter(|s| !s.is_empty())
            .map(PathBuf::from)
            .filter(|p| is_source(p, root))
            .collect(),
    )
}

/// A file of the workspace that binaries are built from: not the test crate, not a crate's
/// tests or benches, nothing in `target`.
fn is_source(path: &Path, root: &Path) -> bool {
    let Ok(relative) = path.strip_prefix(root) else {
        return false;
    };
    let parts: Vec<_> = relative.components().map(|c| c.as_os_str()).collect();
    match parts.as_slice() {
        [] => false,
        [first, ..] if *first == "target" || *first == "tests" => false,
        [_, second, ..] => *second != "tests" && *second != "benches",
        [_] => true,
    }
}

/// Every crate's `Cargo.toml` and `src/**/*.rs` (the test crate excepted), the workspace
/// `Cargo.toml` and `Cargo.lock`.
fn workspace_sources(root: &Path) -> Vec<PathBuf> {
    let mut sources = vec![root.join("Cargo.toml"), root.join("Cargo.lock")];
    let Ok(entries) = fs::read_dir(root) else {
        return sources;
    };
    for entry in entries.flatten() {
        let dir = entry.path();
        let manifest = dir.join("Cargo.toml");
        if manifest.is_file() && is_source(&manifest, root) {
            sources.push(manifest);
            rust_files(&dir.join("src"), &mut sources);
        }
    }
    sources
}

fn rust_files(dir: &Path, found: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, found);
        } else if path.extension().is_some_and(|e| e == "rs") {
            found.push(path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;
    use std::fs::File;

    /// A path as cargo writes it in dep-info.
    fn escape(path: &Path) -> String {
        path.display().to_string().replace(' ', "\\ ")
    }

    /// How many of `sources` each top-level directory (or file) of `root` holds.
    fn counts(sources: &[PathBuf], root: &Path) -> HashMap<String, usize> {
        let mut counts = HashMap::new();
        for s in sources {
            let first = s
                .strip_prefix(root)
                .ok()
                .and_then(|r| r.components().next())
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .unwrap_or_default();
            *counts.entry(first).or_insert(0) += 1;
        }
        counts
    }

    fn set_mtime(path: &Path, time: SystemTime) {
        File::options()
            .write(true)
            .open(path)
            .unwrap()
            .set_modified(time)
            .unwrap();
    }

    fn write(path: &Path, text: &str) {
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(path, text).unwrap();
    }

    /// A workspace with crates `a` (a binary's sources), `b` (not among them) and `tests`,
    /// and the binary `target/debug/a-bin` with its dep-info file.
    fn workspace(name: &str) -> (PathBuf, PathBuf) {
        let root = std::env::temp_dir().join(format!("dtsil-fresh-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&root);
        for f in [
            "Cargo.toml",
            "Cargo.lock",
            "a/Cargo.toml",
            "a/src/lib.rs",
            "a/src/my dir/m.rs",
            "a/tests/t.rs",
            "a/benches/b.rs",
            "b/Cargo.toml",
            "b/src/lib.rs",
            "tests/Cargo.toml",
            "tests/src/lib.rs",
        ] {
            write(&root.join(f), "");
        }
        let bin = root.join("target/debug/a-bin");
        write(&bin, "");
        let dep_info = format!(
            "{}: {} {} {}\n",
            escape(&bin),
            escape(&root.join("a/src/lib.rs")),
            escape(&root.join("a/src/my dir/m.rs")),
            "/elsewhere/registry/src/dep.rs",
        );
        write(&bin.with_extension("d"), &dep_info);
        let old = SystemTime::now() - Duration::from_secs(3600);
        for f in ["a/src/lib.rs", "a/src/my dir/m.rs", "b/src/lib.rs"] {
            set_mtime(&root.join(f), old);
        }
        (root, bin)
    }

    #[test]
    fn a_binary_newer_than_its_sources_passes() {
        let (root, bin) = workspace("passes");
        assert_eq!(check(&bin, &root), Ok(()));
        // Touching what the binary is not built from changes nothing.
        for f in ["b/src/lib.rs", "a/tests/t.rs", "Cargo.toml"] {
            set_mtime(&root.join(f), SystemTime::now() + Duration::from_secs(60));
        }
        assert_eq!(check(&bin, &root), Ok(()));
        fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_newer_source_names_the_binary_the_file_and_the_fix() {
        let (root, bin) = workspace("stale");
        let later = SystemTime::now() + Duration::from_secs(90);
        set_mtime(&root.join("a/src/my dir/m.rs"), later);
        let message = check(&bin, &root).unwrap_err();
        assert!(!message.contains('\n'), "{message}");
        for part in [
            bin.to_str().unwrap(),
            "a/src/my dir/m.rs",
            "cargo build --workspace --bins",
        ] {
            assert!(message.contains(part), "{part:?} missing from: {message}");
        }
        fs::remove_file(root.join("a/src/my dir/m.rs")).unwrap();
        let message = check(&bin, &root).unwrap_err();
        assert!(message.contains("no longer exists"), "{message}");
        fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn without_dep_info_every_non_test_source_counts() {
        let (root, bin) = workspace("scan");
        fs::remove_file(bin.with_extension("d")).unwrap();
        let sources = workspace_sources(&root);
        let counts = counts(&sources, &root);
        // Cargo.toml, Cargo.lock; a: manifest and two sources; b: manifest and one; no tests.
        assert_eq!(counts.get("Cargo.toml"), Some(&1));
        assert_eq!(counts.get("Cargo.lock"), Some(&1));
        assert_eq!(counts.get("a"), Some(&3), "{sources:?}");
        assert_eq!(counts.get("b"), Some(&2), "{sources:?}");
        assert_eq!(counts.get("tests"), None, "{sources:?}");
        // The manifests were written after the binary in `workspace`, so it is stale now.
        set_mtime(&bin, SystemTime::now() - Duration::from_secs(60));
        let message = check(&bin, &root).unwrap_err();
        assert!(message.contains("older than its source"), "{message}");
        for f in [
            "Cargo.toml",
            "Cargo.lock",
            "a/Cargo.toml",
            "b/Cargo.toml",
            "tests/Cargo.toml",
            "tests/src/lib.rs",
            "a/tests/t.rs",
            "a/benches/b.rs",
        ] {
            set_mtime(&root.join(f), SystemTime::now() - Duration::from_secs(600));
        }
        assert_eq!(check(&bin, &root), Ok(()));
        set_mtime(&root.join("b/src/lib.rs"), SystemTime::now());
        assert!(check(&bin, &root).unwrap_err().contains("b/src/lib.rs"));
        fs::remove_dir_all(&root).unwrap();
    }
}
