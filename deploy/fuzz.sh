#!/usr/bin/env bash
# Fuzzing of every decoder that reads IPC messages or files (tests/tests/fuzz.rs), with
# 1,000,000 inputs per decoder (or N), optimised. Prints one line per decoder: inputs,
# seconds, how many were accepted, the most memory one decode took.
#   deploy/fuzz.sh [N]
set -euo pipefail
cd "$(dirname "$0")/.."
export FUZZ_INPUTS="${1:-1000000}"
cargo test --release -p integration-tests --test fuzz -- --test-threads 1 --nocapture 2>&1 |
    grep -oE 'fuzz [a-z ]+: .*|panicked.*|test result.*'
