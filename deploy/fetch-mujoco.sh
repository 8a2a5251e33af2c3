#!/usr/bin/env bash
# Puts libmujoco 3.17.0 (the version mujoco-rs 7.0.0 binds) into the git-ignored cache and
# prints its directory, for MUJOCO_DYNAMIC_LINK_DIR. The library comes from PyPI's pinned
# `mujoco==3.17.0` wheel (only that one file is kept) and is checked against its SHA-256.
# DTSIL_CACHE overrides the cache root (default: .cache in the repository).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
version=3.17.0
lib_sha256=23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad
dir="${DTSIL_CACHE:-$root/.cache}/mujoco-$version/lib"
lib="$dir/libmujoco.so.$version"

# shellcheck source=deploy/wheel-file.sh
source "$root/deploy/wheel-file.sh"
sha() { sha256sum "$1" | cut -d' ' -f1; }

if [[ -f "$lib" && "$(sha "$lib")" == "$lib_sha256" && -L "$dir/libmujoco.so" ]]; then
    echo "$dir"
    exit 0
fi
[[ "$(uname -m)" == x86_64 ]] ||
    fail "the pinned MuJoCo $version library is for x86_64 Linux, this machine is $(uname -m); put libmujoco.so.$version (and a libmujoco.so link to it) in $dir yourself"

mkdir -p "$dir"
echo "fetching MuJoCo $version (PyPI wheel mujoco==$version) into $dir" >&2
wheel_file mujoco "$version" "mujoco/libmujoco.so.$version" "$lib.part" \
    "put libmujoco.so.$version in $dir"
got="$(sha "$lib.part")"
[[ "$got" == "$lib_sha256" ]] ||
    { rm -f "$lib.part"; fail "libmujoco.so.$version from the wheel has SHA-256 $got, expected $lib_sha256; nothing was installed (a changed or corrupted download)"; }
mv "$lib.part" "$lib"
ln -sf "libmujoco.so.$version" "$dir/libmujoco.so"
echo "$dir"
