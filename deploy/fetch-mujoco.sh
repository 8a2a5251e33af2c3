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

fail() { echo "error: $*" >&2; exit 1; }
sha() { sha256sum "$1" | cut -d' ' -f1; }

if [[ -f "$lib" && "$(sha "$lib")" == "$lib_sha256" && -L "$dir/libmujoco.so" ]]; then
    echo "$dir"
    exit 0
fi
[[ "$(uname -m)" == x86_64 ]] ||
    fail "the pinned MuJoCo $version library is for x86_64 Linux, this machine is $(uname -m); put libmujoco.so.$version (and a libmujoco.so link to it) in $dir yourself"
command -v python3 >/dev/null || fail "python3 is needed to fetch the MuJoCo $version wheel; install python3 with pip"

mkdir -p "$dir"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "fetching MuJoCo $version (PyPI wheel mujoco==$version) into $dir" >&2
python3 -m pip download --quiet --no-deps --only-binary=:all: \
    --python-version 3.11 --platform manylinux_2_28_x86_64 \
    "mujoco==$version" -d "$tmp" >"$tmp/pip.log" 2>&1 ||
    fail "cannot download the wheel mujoco==$version from PyPI ($(tail -n1 "$tmp/pip.log")); connect this machine to PyPI, or put libmujoco.so.$version in $dir"
wheel="$(ls "$tmp"/mujoco-"$version"-*.whl)"
python3 - "$wheel" "$tmp/libmujoco.so.$version" <<PYEOF ||
import sys, zipfile
with zipfile.ZipFile(sys.argv[1]) as wheel, open(sys.argv[2], "wb") as out:
    out.write(wheel.read("mujoco/libmujoco.so.$version"))
PYEOF
    fail "the wheel $(basename "$wheel") holds no mujoco/libmujoco.so.$version; the pinned version's wheel changed on PyPI"
got="$(sha "$tmp/libmujoco.so.$version")"
[[ "$got" == "$lib_sha256" ]] ||
    fail "libmujoco.so.$version from the wheel has SHA-256 $got, expected $lib_sha256; nothing was installed (a changed or corrupted download)"
mv "$tmp/libmujoco.so.$version" "$lib"
ln -sf "libmujoco.so.$version" "$dir/libmujoco.so"
echo "$dir"
