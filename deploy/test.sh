#!/usr/bin/env bash
# The test suite: formatting, lints, the binaries the process tests start, all tests; then
# the MuJoCo point mazes (envs and the actor's replay with feature `mujoco`, on the library
# deploy/fetch-mujoco.sh puts in .cache/), built in their own cargo run so that no other
# crate is built with a simulator.
set -euo pipefail
cd "$(dirname "$0")/.."
MUJOCO_DYNAMIC_LINK_DIR="$(deploy/fetch-mujoco.sh)"
export MUJOCO_DYNAMIC_LINK_DIR
mujoco=(-p envs -p actor --features actor/mujoco)
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo clippy "${mujoco[@]}" --all-targets -- -D warnings
cargo build --workspace --bins
cargo test --workspace
cargo test "${mujoco[@]}"
