#!/usr/bin/env bash
# Benchmarks, reported as figures. Usage: deploy/bench.sh [buffer|envs|policy [DEVICE ...]|e2e|cluster|actors|gymnasium|all]
#   buffer: in-process Alg. 2 / Alg. 3 (criterion), then the live service over iceoryx2 with
#           2 publisher processes of 1000-step episodes, demo round trips and weights
#           publish-to-load (BENCH_EPISODES per publisher, default 500), on shared memory and
#           then across a pair of bridges on loopback.
#   envs:   raw environment steps/s of each domain (criterion).
#   policy [DEVICE ...]: the training step at the configs' shapes on 1 and 2 gradient
#           shards, and the forward pass (criterion), on each DEVICE in turn (cpu, the
#           default; wgpu; cuda: built with that feature, the groups' names ending in
#           @wgpu or @cuda, 1 shard); with JAX_ANCHOR=path/to/jax_step.py (a JAX version of
#           the same step, run by JAX_PYTHON, default ~/.cache/jax-anchor/bin/python) its
#           figures at the same shapes beside them, on 1 thread and on 2 shards.
#   e2e:    a fixed-budget DTSIL run without the early stop (E2E_CONFIG, default
#           configs/key_door_treasure.toml; E2E_STEPS env steps, default 200000; more
#           arguments go to dtsil-run, e.g. `deploy/bench.sh e2e --sync`): env steps/s acted
#           and trained on, the CPU each process used, policy lag, update time. E2E_BIN=DIR
#           runs the binaries in DIR instead of building target/release (a reference build,
#           e.g. of an earlier commit, timed the same way on the same machine).
#   cluster: e2e, then the same run with half of its actors behind a pair of bridges (a
#           second iceoryx2 prefix, zenoh over TCP on 127.0.0.1): env steps/s, policy lag.
#   actors: e2e with --actors-per-core 0.5, 1, 2 and 4, on Key-Door-Treasure and Toy
#           Montezuma, as one table.
#   gymnasium: e2e on GYM_CONFIG (default configs/minigrid_keycorridor.toml) with one actor, so
#           its env steps/s are one actor core's, then deploy/gym-random-loop.py: a plain
#           Python loop stepping the same env with random actions (the reference), on one
#           core, in the same run.
set -euo pipefail
cd "$(dirname "$0")/.."
what="${1:-all}"

bench_buffer() {
    cargo bench -p buffer-service --bench buffer
    # The live-service bench starts the release binaries as processes (the bridge for its
    # second half, across hosts on loopback).
    cargo build --release -p buffer-service -p bridge --bins
    cargo bench -p integration-tests --bench buffer_ipc
}

bench_envs() {
    deploy/fetch-atari.sh >/dev/null
    MUJOCO_DYNAMIC_LINK_DIR="$(deploy/fetch-mujoco.sh)" cargo bench -p envs --features mujoco,atari --bench envs
}

bench_policy() {
    local devices=("$@") device
    [[ ${#devices[@]} -gt 0 ]] || devices=(cpu)
    for device in "${devices[@]}"; do
        case "$device" in
            cpu) cargo bench -p policy --bench policy ;;
            wgpu | cuda)
                [[ "$device" != wgpu ]] || deploy/fetch-vulkan.sh >/dev/null
                DTSIL_BENCH_DEVICE="$device" cargo bench -p policy --features "$device" --bench policy
                ;;
            *) echo "error: unknown device $device: use cpu, wgpu or cuda" >&2; return 1 ;;
        esac
    done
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

e2e_bin() {
    E2E_BIN_DIR="${E2E_BIN:-target/release}"
    [[ -n "${E2E_BIN:-}" ]] || cargo build --release --quiet --workspace --bins
    [[ -x "$E2E_BIN_DIR/dtsil-run" ]] || { echo "error: no dtsil-run in E2E_BIN=$E2E_BIN_DIR" >&2; return 1; }
}

# dtsil-run's options of a fixed-budget run without the early stop.
e2e_options() {
    E2E_OPTIONS=(--config "${E2E_CONFIG:-configs/key_door_treasure.toml}"
        --steps "${E2E_STEPS:-200000}" --set run.stop_avg_return=1e9)
}

bench_e2e() {
    local out run supervisor
    e2e_bin
    e2e_options
    out="$(mktemp -d)"
    run="e2e-$$"
    "$E2E_BIN_DIR/dtsil-run" "${E2E_OPTIONS[@]}" --run "$run" --run-dir "$out/run" "$@" \
        >"$out/dtsil-run.out" 2>"$out/dtsil-run.err" &
    supervisor=$!
    python3 deploy/run_cpu.py "$run" "$supervisor" "$out/cpu.json"
    wait "$supervisor" || { echo "error: the run failed (see $out/dtsil-run.err)" >&2; return 1; }
    e2e_report "$out" "$*"
}

# The same run with half of its actors (actors.count, default 2) on a second "host": its own
# iceoryx2 prefix and a bridge, zenoh over TCP on 127.0.0.1. CPU is the hub's processes'.
bench_cluster() {
    local out hub host port actors
    e2e_bin
    e2e_options
    echo "all actors on this host:"
    bench_e2e "$@"
    out="$(mktemp -d)"
    port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
    actors="${E2E_ACTORS:-2}"
    "$E2E_BIN_DIR/dtsil-run" "${E2E_OPTIONS[@]}" --actors "$actors" --hub --listen "tcp/127.0.0.1:$port" \
        --run "e2e-hub-$$" --run-dir "$out/run" --host-actors $((actors / 2)) --host-name hub "$@" \
        >"$out/dtsil-run.out" 2>"$out/dtsil-run.err" &
    hub=$!
    "$E2E_BIN_DIR/dtsil-run" "${E2E_OPTIONS[@]}" --actors "$actors" --join "tcp/127.0.0.1:$port" \
        --hub-run "e2e-hub-$$" --run "e2e-host-$$" --run-dir "$out/host" \
        --first-actor $((actors / 2)) --host-name east --set cluster.hub_timeout_s=5 "$@" \
        >"$out/host.out" 2>"$out/host.err" &
    host=$!
    python3 deploy/run_cpu.py "e2e-hub-$$" "$hub" "$out/cpu.json"
    wait "$hub" || { echo "error: the hub's run failed (see $out/dtsil-run.err)" >&2; return 1; }
    wait "$host" || { echo "error: the actor host's run failed (see $out/host.err)" >&2; return 1; }
    echo "half of the actors behind the bridge:"
    e2e_report "$out" "$*"
}

# Figures of the run in OUT/run (its summary, metrics and OUT/cpu.json); ARGS label them.
e2e_report() {
    python3 - "$1" "${E2E_RESULTS:-}" "$2" <<'EOF'
import json, statistics, sys
out, results, args = sys.argv[1:4]
summary = json.load(open(f"{out}/run/summary.json"))
cpu = json.load(open(f"{out}/cpu.json"))
lines = [json.loads(l) for l in open(f"{out}/run/metrics.jsonl")]
wall = summary["wall_s"]
steps = summary["env_steps"] - summary["env_steps_at_start"]
trained = sum(l["steps_trained"] for l in lines)
lag = statistics.mean(l["policy_lag"] for l in lines)
update = statistics.median(l["update_s"] for l in lines)
actors = sum(s for name, s in cpu.items() if name.startswith("actor"))
print(f"{summary['env']}: {steps} env steps in {wall:.1f} s: {steps / wall:.0f} env steps/s acted, "
      f"{trained / wall:.0f} trained on ({summary['updates']} updates, {summary['actors']} actors, "
      f"sync {summary['sync']})")
print("CPU per process, % of one core over the run: " + ", ".join(
    f"{name} {100 * s / wall:.0f}" for name, s in sorted(cpu.items())))
print(f"policy lag: mean {lag:.2f} updates; update: median {update:.3f} s")
for h in summary.get("hosts") or []:
    print(f"host {h['host']}: actors {h['actors']}, {h['env_steps']} env steps")
print(f"run folder: {out}/run")
if results:
    with open(results, "a") as f:
        f.write(json.dumps({"env": summary["env"], "args": args, "actors": summary["actors"],
            "acted": steps / wall, "trained": trained / wall,
            "cpu": {"learner": cpu.get("learner", 0) / wall, "buffer": cpu.get("buffer", 0) / wall,
                    "actors": actors / wall},
            "lag": lag, "update_s": update}) + "\n")
EOF
}

bench_actors() {
    local results
    results="$(mktemp)"
    for config in configs/key_door_treasure.toml configs/toy_montezuma.toml; do
        for k in 0.5 1 2 4; do
            E2E_CONFIG="$config" E2E_RESULTS="$results" bench_e2e --actors-per-core "$k"
        done
    done
    python3 - "$results" <<'EOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
print("| env | actors per core | actors | env steps/s acted | trained on | CPU learner | CPU buffer | CPU actors (all) | policy lag | update s |")
print("|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    k = r["args"].split()[-1]
    c = r["cpu"]
    print(f"| {r['env']} | {k} | {r['actors']} | {r['acted']:.0f} | {r['trained']:.0f} | "
          f"{100 * c['learner']:.0f} % | {100 * c['buffer']:.0f} % | {100 * c['actors']:.0f} % | "
          f"{r['lag']:.2f} | {r['update_s']:.3f} |")
EOF
}

bench_gymnasium() {
    local config="${GYM_CONFIG:-configs/minigrid_keycorridor.toml}"
    DTSIL_GYMNASIUM_VENV="${DTSIL_GYMNASIUM_VENV:-$(deploy/fetch-gymnasium.sh)}"
    export DTSIL_GYMNASIUM_VENV
    # The actor last, with the feature: the workspace's build would replace it without.
    cargo build --release --quiet --workspace --bins
    cargo build --release --quiet -p actor --features gymnasium
    E2E_BIN=target/release E2E_CONFIG="$config" bench_e2e --actors 1
    taskset -c 0 "$DTSIL_GYMNASIUM_VENV/bin/python" deploy/gym-random-loop.py "$config" 20
}

case "$what" in
    buffer) bench_buffer ;;
    envs) bench_envs ;;
    policy) shift; bench_policy "$@" ;;
    e2e) shift; bench_e2e "$@" ;;
    cluster) shift; bench_cluster "$@" ;;
    actors) bench_actors ;;
    gymnasium) bench_gymnasium ;;
    all) bench_buffer; bench_envs; bench_policy; bench_e2e; bench_actors ;;
    *) echo "usage: deploy/bench.sh [buffer|envs|policy [DEVICE ...]|e2e|cluster|actors|gymnasium|all]" >&2; exit 2 ;;
esac
