#!/usr/bin/env bash
# The test suite: formatting, lints, the binaries the process tests start, all tests; then
# the simulators: the MuJoCo point mazes (on the library deploy/fetch-mujoco.sh puts in
# .cache/) and Atari Montezuma's Revenge (ALE built by ale-sys with cmake, the ROM from
# deploy/fetch-atari.sh) and any Gymnasium env in an embedded Python (gymnasium and minigrid
# from deploy/fetch-gymnasium.sh), the envs' and the actor's tests of them, built in a cargo
# run of their own so that the other tests' binaries run without a simulator. TensorBoard's reader (PyPI, into .cache/)
# checks the learner's event files. The binaries and tests are built with the learner's wgpu
# backend, which runs on a Vulkan driver (Mesa's lavapipe, on the CPU, where there is no
# GPU: deploy/fetch-vulkan.sh); the CUDA backend is linted, not run. At the end, nothing the
# tests made may be left in /dev/shm.
set -euo pipefail
cd "$(dirname "$0")/.."
MUJOCO_DYNAMIC_LINK_DIR="$(deploy/fetch-mujoco.sh)"
export MUJOCO_DYNAMIC_LINK_DIR
deploy/fetch-atari.sh >/dev/null
DTSIL_GYMNASIUM_VENV="$(deploy/fetch-gymnasium.sh)"
export DTSIL_GYMNASIUM_VENV
DTSIL_TENSORBOARD_PYTHON="$(deploy/fetch-tensorboard.sh)"
export DTSIL_TENSORBOARD_PYTHON
deploy/fetch-vulkan.sh >/dev/null
shm_before="$(mktemp)"
trap 'rm -f "$shm_before"' EXIT
ls /dev/shm | grep '^dtsil_' | sort >"$shm_before" || true
wgpu=(--features integration-tests/wgpu)
# The simulators' runs select the whole workspace, as the others do, so that cargo resolves
# the dependencies' features alike and reuses their builds (burn's above all) rather than
# compiling them again for two packages; `--test` then picks the envs' and the actor's
# integration tests, where the simulators are tested (their unit tests have no simulator).
simulators=(--workspace --features integration-tests/wgpu,actor/mujoco,actor/atari,actor/gymnasium)
simulator_tests=()
for test in envs/tests/*.rs actor/tests/*.rs; do
    simulator_tests+=(--test "$(basename "$test" .rs)")
done
cargo fmt --all -- --check
cargo clippy --workspace --all-targets "${wgpu[@]}" -- -D warnings
# The CUDA backend is linted without a GPU or the CUDA toolkit (cudarc loads the driver at
# run time). cubecl-cuda's build fetches a prebuilt LLVM (for PTX) from GitHub, which a
# check, without code generation or linking, does not need: DOCS_RS=1 is how its build
# script is told to skip the download.
DOCS_RS=1 cargo clippy -p policy -p learner --all-targets --features learner/cuda -- -D warnings
cargo clippy "${simulators[@]}" --all-targets -- -D warnings
# The binaries with the tests' feature set (dev-dependencies unify features): `cargo test`
# then builds nothing again, where a plain `--bins` build would be rebuilt for the tests.
cargo build --workspace --bins --tests "${wgpu[@]}"
cargo test --workspace "${wgpu[@]}"
cargo test "${simulators[@]}" "${simulator_tests[@]}"
# The maps against their shared definitions, where those lie beside the repository.
if [[ -d ../shared/envs ]]; then
    cargo test -p envs --test domains -- --ignored the_embedded_maps_equal_the_shared_definitions
else
    echo "skipped: the_embedded_maps_equal_the_shared_definitions (no ../shared/envs beside the repository)"
fi
left="$(ls /dev/shm | grep '^dtsil_' | sort | comm -13 "$shm_before" - || true)"
if [[ -n "$left" ]]; then
    echo "error: the tests left these in /dev/shm:" $left >&2
    exit 1
fi
