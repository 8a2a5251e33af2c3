#!/usr/bin/env bash
# The test suite: formatting, lints, the binaries the process tests start, all tests; then
# the simulators: the MuJoCo point mazes (on the library deploy/fetch-mujoco.sh puts in
# .cache/) and Atari Montezuma's Revenge (ALE built by ale-sys with cmake, the ROM from
# deploy/fetch-atari.sh), envs and the actor's replay, built in a cargo run of their own so
# that no other crate is built with a simulator.
set -euo pipefail
cd "$(dirname "$0")/.."
MUJOCO_DYNAMIC_LINK_DIR="$(deploy/fetch-mujoco.sh)"
export MUJOCO_DYNAMIC_LINK_DIR
deploy/fetch-atari.sh >/dev/null
simulators=(-p envs -p actor --features actor/mujoco,actor/atari)
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo clippy "${simulators[@]}" --all-targets -- -D warnings
# The binaries with the tests' feature set (dev-dependencies unify features): `cargo test`
# then builds nothing again, where a plain `--bins` build would be rebuilt for the tests.
cargo build --workspace --bins --tests
cargo test --workspace
cargo test "${simulators[@]}"
