//! Expanding `*` / `?` patterns into file paths, for command lines whose patterns were quoted
//! (or come from a script) and so were not expanded by a shell.

use std::fs;
use std::path::{Component, Path, PathBuf};

/// The existing paths matching `pattern`, sorted per directory. `*` matches any run of
/// characters and `?` one character, within one path component; as in a shell, names starting
/// with '.' only match a component pattern that starts with '.'.
///
/// A pattern without wildcards is returned as-is, whether or not it exists, so that reading it
/// later reports the precise error. A pattern with wildcards that matches nothing is an error.
pub fn expand_glob(pattern: &str) -> Result<Vec<PathBuf>, String> {
    if !has_wildcard(pattern) {
        return Ok(vec![PathBuf::from(pattern)]);
    }
    let mut candidates = vec![PathBuf::new()];
    for component in Path::new(pattern).components() {
        let wildcard = match component {
            Component::Normal(name) => name.to_str().filter(|n| has_wildcard(n)),
            _ => None,
        };
        candidates = match wildcard {
            Some(name_pattern) => candidates
                .iter()
                .flat_map(|base| matching_entries(base, name_pattern))
                .collect(),
            None => candidates
                .into_iter()
                .map(|base| base.join(component.as_os_str()))
                .collect(),
        };
    }
    candidates.retain(|path| path.exists());
    if candidates.is_empty() {
        return Err(format!("no files match {pattern}"));
    }
    Ok(candidates)
}

fn has_wildcard(text: &str) -> bool {
    text.contains(['*', '?'])
}

/// Entries of directory `base` (the current directory when empty) whose names match.
fn matching_entries(base: &Path, name_pattern: &str) -> Vec<PathBuf> {
    let dir = if base.as_os_str().is_empty() {
        Path::new(".")
    } else {
        base
    };
    let Ok(entries) = fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut names: Vec<String> = entries
        .filter_map(|entry| entry.ok()?.file_name().into_string().ok())
        .filter(|name| !name.starts_with('.') || name_pattern.starts_with('.'))
        .filter(|name| wildcard_match(name_pattern, name))
        .collect();
    names.sort();
    names.into_iter().map(|name| base.join(name)).collect()
}

/// Whether `text` matches `pattern` as a whole.
fn wildcard_match(pattern: &str, text: &str) -> bool {
    let pattern: Vec<char> = pattern.chars().collect();
    let text: Vec<char> = text.chars().collect();
    let (mut p, mut t) = (0, 0);
    // Where the last '*' was and the text position it currently stands for, to backtrack to.
    let mut star: Option<(usize, usize)> = None;
    while t < text.len() {
        if p < pattern.len() && (pattern[p] == '?' || pattern[p] == text[t]) {
            p += 1;
            t += 1;
        } else if p < pattern.len() && pattern[p] == '*' {
            star = Some((p, t));
            p += 1;
        } else if let Some((star_p, star_t)) = star {
            p = star_p + 1;
            t = star_t + 1;
            star = Some((star_p, star_t + 1));
        } else {
            return false;
        }
    }
    pattern[p..].iter().all(|&c| c == '*')
}

#[cfg(test)]
mod tests {
    use super::wildcard_match;

    #[test]
    fn plot_wildcards_match_like_a_shell() {
        assert!(wildcard_match("dtsil-*", "dtsil-3"));
        assert!(wildcard_match("*.jsonl", "metrics.jsonl"));
        assert!(wildcard_match("a*b*c", "aXbYbZc"));
        assert!(wildcard_match("seed-?", "seed-7"));
        assert!(!wildcard_match("seed-?", "seed-12"));
        assert!(!wildcard_match("dtsil-*", "ppo-1"));
        assert!(!wildcard_match("*.jsonl", "metrics.json"));
    }
}
