//! The crate graph keeps each crate's dependencies where they belong: the learner and the
//! buffer service build without the actor crate, the supervisor, the tools or any simulator
//! library, so only the actor binaries link ALE or MuJoCo; an environment or the config links
//! no IPC stack; and the workspace edges are the ones docs/design.md §12 lists.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// `cargo tree -p package -e normal --prefix none` with `extra` arguments: one crate per
/// line, as cargo resolves them for this machine.
fn cargo_tree(package: &str, extra: &[&str]) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(cargo)
        .current_dir(&workspace)
        .args(["tree", "--offline", "-p", package, "-e", "normal"])
        .args(["--prefix", "none", "--format", "{p}"])
        .args(extra)
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect()
}

/// Crates of the normal (non-dev, non-build) dependency tree of `package`.
fn dependency_tree(package: &str) -> BTreeSet<String> {
    cargo_tree(package, &[]).into_iter().collect()
}

/// What no crate below the actor may pull in (nor zenoh: a process never knows whether a
/// peer is local or behind a bridge).
const FORBIDDEN: [&str; 8] = [
    "actor",
    "supervisor",
    "tools",
    "bridge",
    "zenoh",
    "ale-sys",
    "mujoco-rs",
    "mujoco-rs-sys",
];

/// The workspace crates `package` depends on directly (normal dependencies).
fn workspace_dependencies(package: &str, workspace: &BTreeSet<String>) -> BTreeSet<String> {
    cargo_tree(package, &["--depth", "1"])
        .into_iter()
        .skip(1)
        .filter(|c| workspace.contains(c))
        .collect()
}

/// design.md §12's table: each crate and the workspace crates it depends on (normal
/// dependencies; an entry's `dev:` part is left out).
fn documented_edges() -> Vec<(String, BTreeSet<String>)> {
    let design = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/design.md");
    let text = std::fs::read_to_string(&design).unwrap();
    let section = text
        .split("\n## 12. Crates")
        .nth(1)
        .and_then(|s| s.split("\n## ").next())
        .expect("design.md has a section 12. Crates");
    section
        .lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .map(|row| {
            let (name, rest) = row.split_once('`').unwrap();
            let deps = rest.split('|').nth(1).unwrap();
            let normal = deps.split(';').next().unwrap();
            let edges = normal
                .split(',')
                .map(str::trim)
                .filter(|d| !d.is_empty() && *d != "—")
                .map(str::to_owned)
                .collect();
            (name.to_owned(), edges)
        })
        .collect()
}

#[test]
fn the_workspace_edges_are_those_design_md_lists() {
    let documented = documented_edges();
    let names: BTreeSet<String> = documented.iter().map(|(n, _)| n.clone()).collect();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    let members: toml::Table = toml::from_str(&manifest).unwrap();
    let members = members["workspace"]["members"].as_array().unwrap();
    assert_eq!(
        members.len(),
        documented.len(),
        "design.md §12 lists {names:?}; the workspace has {members:?}"
    );
    for (name, edges) in &documented {
        assert_eq!(
            &workspace_dependencies(name, &names),
            edges,
            "{name}: its Cargo.toml and design.md §12 disagree"
        );
    }
}

#[test]
fn an_environment_or_the_config_links_no_ipc_stack() {
    for package in ["envs", "experiment", "protocol"] {
        let tree = dependency_tree(package);
        assert!(tree.contains("serde"), "{package}: {tree:?}");
        let found: Vec<&str> = ["iceoryx2", "ipc", "zenoh"]
            .into_iter()
            .filter(|c| tree.contains(*c))
            .collect();
        assert!(found.is_empty(), "{package} depends on {found:?}");
    }
}

#[test]
fn the_learner_links_no_actor_and_no_simulator() {
    let tree = dependency_tree("learner");
    assert!(tree.contains("policy") && tree.contains("envs"), "{tree:?}");
    let found: Vec<&str> = FORBIDDEN
        .into_iter()
        .filter(|c| tree.contains(*c))
        .collect();
    assert!(found.is_empty(), "the learner depends on {found:?}");
}

#[test]
fn the_buffer_service_links_no_actor_no_policy_and_no_simulator() {
    let tree = dependency_tree("buffer-service");
    assert!(tree.contains("protocol"), "{tree:?}");
    let found: Vec<&str> = FORBIDDEN
        .into_iter()
        .chain(["policy", "burn"])
        .filter(|c| tree.contains(*c))
        .collect();
    assert!(found.is_empty(), "the buffer service depends on {found:?}");
}
