//! What a reader meets first stays true: README.md's results table is the one
//! `dtsil-plot headline` makes from the committed runs, the README stays short, and every
//! relative link of README.md and docs/*.md leads to a file (and heading) that exists.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

const TABLE_START: &str = "<!-- results table:";
const TABLE_END: &str = "<!-- end of results table -->";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_readme_table_is_the_one_made_from_the_committed_runs() {
    let readme = read(&root().join("README.md"));
    let start = readme
        .find(TABLE_START)
        .expect("README.md has the table's start marker");
    let body = &readme[start..];
    let body = &body[body.find('\n').unwrap() + 1..];
    let end = body
        .find(TABLE_END)
        .expect("README.md has the table's end marker");
    let made = tools::table::headline(&root().join("docs/results/headline.toml"), &root())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        &body[..end],
        made,
        "README.md's results table is not what `dtsil-plot headline docs/results/headline.toml` prints: paste its output between the markers"
    );
}

#[test]
fn the_readme_is_under_150_lines() {
    let lines = read(&root().join("README.md")).lines().count();
    assert!(
        lines < 150,
        "README.md has {lines} lines: move detail to docs/"
    );
}

/// GitHub's anchor of a heading: lower case, spaces as hyphens, punctuation dropped.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a Markdown file's headings (outside code blocks), duplicates numbered as
/// GitHub numbers them.
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut in_code = false;
    for line in text.lines() {
        if line.starts_with("```") {
            in_code = !in_code;
        }
        if in_code || !line.starts_with('#') {
            continue;
        }
        let base = anchor(line.trim_start_matches('#'));
        let mut name = base.clone();
        let mut n = 0;
        while seen.contains(&name) {
            n += 1;
            name = format!("{base}-{n}");
        }
        seen.insert(name);
    }
    seen
}

/// The targets of a Markdown file's inline links and images, `](target)`.
fn link_targets(text: &str) -> Vec<String> {
    text.match_indices("](")
        .filter_map(|(i, _)| {
            let rest = &text[i + 2..];
            rest.find(')').map(|end| rest[..end].to_owned())
        })
        .collect()
}

#[test]
fn every_relative_link_of_the_readme_and_the_docs_resolves() {
    let root = root();
    let mut files = vec![root.join("README.md")];
    for entry in std::fs::read_dir(root.join("docs")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "md") {
            files.push(path);
        }
    }
    let mut broken = Vec::new();
    for file in &files {
        let text = read(file);
        for target in link_targets(&text) {
            if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (path, fragment) = target.split_once('#').unwrap_or((&target, ""));
            let linked = if path.is_empty() {
                file.clone()
            } else {
                file.parent().unwrap().join(path)
            };
            if !linked.exists() {
                broken.push(format!("{}: {target} (no such file)", file.display()));
            } else if !fragment.is_empty()
                && linked.extension().is_some_and(|e| e == "md")
                && !anchors(&read(&linked)).contains(fragment)
            {
                broken.push(format!("{}: {target} (no such heading)", file.display()));
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn anchors_are_githubs() {
    assert_eq!(anchor(" 12. Crates"), "12-crates");
    assert_eq!(
        anchor(" Many hosts: `--hub` and `--join`"),
        "many-hosts---hub-and---join"
    );
    assert_eq!(anchor(" Toy Montezuma's Revenge"), "toy-montezumas-revenge");
    let text = "# A\n```\n# not a heading\n```\n## A\n";
    assert_eq!(anchors(text), BTreeSet::from(["a".into(), "a-1".into()]));
}
