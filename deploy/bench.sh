#!/usr/bin/env bash
# Benchmarks, reported as figures. Usage: deploy/bench.sh [buffer|envs|policy|e2e|all]
#   buffer: in-process Alg. 2 / Alg. 3 (criterion), then the live service over iceoryx2 with
#           2 publisher processes of 1000-step episodes and demo round trips (BENCH_EPISODES
#           per publisher, default 500).
#   envs:   raw environment steps/s of each domain (criterion).
#   policy: the training step at the configs' shapes on 1 and 2 gradient shards, and the
#           forward pass (criterion); with JAX_ANCHOR=path/to/jax_step.py (a JAX version of
#           the same step, run by JAX_PYTHON, default ~/.cache/jax-anchor/bin/python) its
#           figures at the same shapes beside them, on 1 thread and on 2 shards.
#   e2e:    a fixed-budget DTSIL run on Key-Door-Treasure without the early stop
#           (E2E_STEPS env steps, default 200000; more arguments go to dtsil-run, e.g.
#           `deploy/bench.sh e2e --sync`): env steps/s, the CPU each process used, policy
#           lag, update time.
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

bench_policy() {
    cargo bench -p policy --bench policy
    local python="${JAX_PYTHON:-$HOME/.cache/jax-anchor/bin/python}"
    if [[ -z "${JAX_ANCHOR:-}" ]]; then
        echo "no reference beside it: set JAX_ANCHOR=path/to/jax_step.py to time the JAX step too"
    elif [[ ! -x "$python" ]]; then
        echo "error: JAX_ANCHOR is set but $python is not a Python with jax: set JAX_PYTHON" >&2
        return 1
    else
        echo "JAX reference, 1 thread:"
        XLA_FLAGS="--xla_cpu_multi_thread_eigen=false" taskset -c 0 \
            "$python" "$JAX_ANCHOR" bench --f33 --only kdt
        echo "JAX reference, 2 gradient shards of 1 thread each:"
        ANCHOR_SHARDS=2 XLA_FLAGS="--xla_cpu_multi_thread_eigen=false" taskset -c 0,1 \
            "$python" "$JAX_ANCHOR" bench --f33 --only kdt
    fi
}

bench_e2e() {
    cargo build --release --quiet --workspace --bins
    local out run supervisor
    out="$(mktemp -d)"
    run="e2e-$$"
    target/release/dtsil-run --config configs/key_door_treasure.toml --run "$run" \
        --run-dir "$out/run" --steps "${E2E_STEPS:-200000}" --set run.stop_avg_return=1e9 "$@" \
        >"$out/dtsil-run.out" 2>"$out/dtsil-run.err" &
    supervisor=$!
    python3 deploy/run_cpu.py "$run" "$supervisor" "$out/cpu.json"
    wait "$supervisor" || { echo "error: the run failed (see $out/dtsil-run.err)" >&2; return 1; }
    python3 - "$out" <<'EOF'
import json, statistics, sys
out = sys.argv[1]
summary = json.load(open(f"{out}/run/summary.json"))
cpu = json.load(open(f"{out}/cpu.json"))
lines = [json.loads(l) for l in open(f"{out}/run/metrics.jsonl")]
wall = summary["wall_s"]
steps = summary["env_steps"] - summary["env_steps_at_start"]
print(f"env steps: {steps} in {wall:.1f} s: {steps / wall:.0f} env steps/s "
      f"({summary['updates']} updates, {summary['actors']} actors, sync {summary['sync']})")
print("CPU per process, % of one core over the run: " + ", ".join(
    f"{name} {100 * s / wall:.0f}" for name, s in sorted(cpu.items())))
print(f"policy lag: mean {statistics.mean(l['policy_lag'] for l in lines):.2f} updates; "
      f"update: median {statistics.median(l['update_s'] for l in lines):.3f} s")
print(f"run folder: {out}/run")
EOF
}

case "$what" in
    buffer) bench_buffer ;;
    envs) bench_envs ;;
    policy) bench_policy ;;
    e2e) shift; bench_e2e "$@" ;;
    all) bench_buffer; bench_envs; bench_policy; bench_e2e ;;
    *) echo "usage: deploy/bench.sh [buffer|envs|policy|e2e|all]" >&2; exit 2 ;;
esac
