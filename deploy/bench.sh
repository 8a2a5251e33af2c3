#!/usr/bin/env bash
# Benchmarks, reported as figures. Usage: deploy/bench.sh [buffer|envs|all]
#   buffer: in-process Alg. 2 / Alg. 3 (criterion), then the live service over iceoryx2 with
#           2 publisher processes of 1000-step episodes and demo round trips (BENCH_EPISODES
#           per publisher, default 500).
#   envs:   raw environment steps/s of each domain (criterion).
set -euo pipefail
cd "$(dirname "$0")/.."
what="${1:-all}"

bench_buffer() {
    cargo bench -p buffer-service --bench buffer
    # The live-service bench starts the release binaries as processes.
    cargo build --release -p buffer-service --bins
    cargo bench -p integration-tests --bench buffer_ipc
}

bench_envs() {
    cargo bench -p envs --bench envs
}

case "$what" in
    buffer) bench_buffer ;;
    envs) bench_envs ;;
    all) bench_buffer; bench_envs ;;
    *) echo "usage: deploy/bench.sh [buffer|envs|all]" >&2; exit 2 ;;
esac
