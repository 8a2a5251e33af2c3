#!/usr/bin/env bash
# One DTSIL run on this host: builds the release binaries, then starts the buffer service,
# the learner and N actors on the run's own iceoryx2 prefix (see `dtsil-run --help`).
# With no arguments: DTSIL on Key-Door-Treasure (configs/key_door_treasure.toml).
#   deploy/local.sh [--config FILE] [--actors N | --actors-per-core K] [--seed S]
#                   [--steps N] [--run-dir DIR] [--sync] [--set SECTION.KEY=VALUE ...]
# Prints the run folder (logs, metrics.jsonl, curves.png, summary.json) at the end.
#
# The actor is built with the simulators it can have: the MuJoCo point mazes (feature
# `mujoco`) when deploy/fetch-mujoco.sh can provide the library, Atari (feature `atari`)
# when deploy/fetch-atari.sh can provide cmake and the ROM, any Gymnasium env (feature
# `gymnasium`) when deploy/fetch-gymnasium.sh can install its Python packages; a run of a
# domain left out says so. It is built in a cargo run of its own so that no other process links a simulator;
# the builds keep their artifacts side by side, so neither rebuilds the other's. The
# learner is built with the device the run asks for (`learner.device = "wgpu"` or "cuda",
# in the config's [learner] section or as `--set learner.device=…`), which needs that
# feature; for wgpu, deploy/fetch-vulkan.sh makes sure a Vulkan driver is there.
set -euo pipefail
cd "$(dirname "$0")/.."
features=()
if MUJOCO_DYNAMIC_LINK_DIR="$(deploy/fetch-mujoco.sh)"; then
    export MUJOCO_DYNAMIC_LINK_DIR
    features+=(mujoco)
else
    echo "warning: building the actor without the MuJoCo point mazes (see the error above)" >&2
fi
if deploy/fetch-atari.sh >/dev/null; then
    features+=(atari)
else
    echo "warning: building the actor without Atari (see the error above)" >&2
fi
if DTSIL_GYMNASIUM_VENV="${DTSIL_GYMNASIUM_VENV:-$(deploy/fetch-gymnasium.sh)}"; then
    export DTSIL_GYMNASIUM_VENV
    features+=(gymnasium)
else
    echo "warning: building the actor without Gymnasium envs (see the error above)" >&2
fi
# The run's learner.device: the last --set of it, else the config's [learner] device.
learner_device() {
    local config=configs/key_door_treasure.toml device="" i
    local args=("$@")
    for ((i = 0; i < ${#args[@]}; i++)); do
        case "${args[i]}" in
            --config) config="${args[i + 1]:-}" ;;
            --config=*) config="${args[i]#--config=}" ;;
            --set) [[ "${args[i + 1]:-}" != learner.device=* ]] || device="${args[i + 1]#learner.device=}" ;;
            --set=learner.device=*) device="${args[i]#--set=learner.device=}" ;;
        esac
    done
    if [[ -z "$device" && -f "$config" ]]; then
        device="$(awk '/^\[/ { section = $0 } section == "[learner]" && /^device *=/ { sub(/^device *= */, ""); print }' "$config")"
    fi
    echo "${device//\"/}"
}
learner_features=()
case "$(learner_device "$@")" in
    wgpu) deploy/fetch-vulkan.sh >/dev/null; learner_features=(--features learner/wgpu) ;;
    cuda) learner_features=(--features learner/cuda) ;;
esac
cargo build --release --quiet -p actor --features "$(IFS=,; echo "${features[*]}")"
cargo build --release --quiet -p buffer-service -p learner -p supervisor -p tools --bins "${learner_features[@]}"
# The bridge (and zenoh with it) only for a run across hosts (deploy/cluster.sh).
if [[ " $* " == *" --hub "* || " $* " == *" --join "* ]]; then
    cargo build --release --quiet -p bridge --bins
fi
exec target/release/dtsil-run "$@"
