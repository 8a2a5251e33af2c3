//! Expanding `*`, `?` and `[…]` patterns into file paths, for command lines whose patterns
//! were quoted (or come from a script) and so were not expanded by a shell.

use std::path::PathBuf;

use glob::MatchOptions;

use crate::Error;

/// As a shell does it: a wildcard stays within one path component, and names starting with '.'
/// are only matched by a pattern that spells the '.'.
const SHELL_LIKE: MatchOptions = MatchOptions {
    case_sensitive: true,
    require_literal_separator: true,
    require_literal_leading_dot: true,
};

/// The existing paths matching `pattern`, in alphabetical order.
///
/// A pattern without wildcards is returned as-is, whether or not it exists, so that reading it
/// later reports the precise error. A pattern with wildcards that matches nothing is an error.
pub fn expand_glob(pattern: &str) -> Result<Vec<PathBuf>, Error> {
    if !pattern.contains(['*', '?', '[']) {
        return Ok(vec![PathBuf::from(pattern)]);
    }
    let paths = glob::glob_with(pattern, SHELL_LIKE)
        .map_err(|source| Error::Pattern {
            pattern: pattern.to_string(),
            source,
        })?
        .collect::<Result<Vec<PathBuf>, _>>()
        .map_err(|source| Error::Glob {
            pattern: pattern.to_string(),
            source,
        })?;
    if paths.is_empty() {
        return Err(Error::NoMatch {
            pattern: pattern.to_string(),
        });
    }
    Ok(paths)
}
