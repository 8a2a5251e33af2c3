#!/usr/bin/env bash
# One DTSIL run on this host: builds the release binaries, then starts the buffer service,
# the learner and N actors on the run's own iceoryx2 prefix (see `dtsil-run --help`).
# With no arguments: DTSIL on Key-Door-Treasure (configs/key_door_treasure.toml).
#   deploy/local.sh [--config FILE] [--actors N | --actors-per-core K] [--seed S]
#                   [--steps N] [--run-dir DIR] [--sync] [--set SECTION.KEY=VALUE ...]
# Prints the run folder (logs, metrics.jsonl, curves.png, summary.json) at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet --workspace --bins
exec target/release/dtsil-run "$@"
