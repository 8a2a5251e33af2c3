//! The crate graph keeps the simulators where they belong: the learner and the buffer
//! service build without the actor crate, the supervisor, the tools or any simulator
//! library, so only the actor binaries link ALE or MuJoCo.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// Crates of the normal (non-dev, non-build) dependency tree of `package`, as `cargo tree`
/// resolves it for this machine.
fn dependency_tree(package: &str) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(cargo)
        .current_dir(&workspace)
        .args([
            "tree",
            "--offline",
            "-p",
            package,
            "-e",
            "normal",
            "--prefix",
            "none",
            "--format",
            "{p}",
        ])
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
