#!/usr/bin/env bash
# Makes this machine ready for the Atari domain and prints the ROM's path, for DTSIL_ROM:
# cmake (which the `ale-sys` crate builds ALE with) through the system package manager when
# it is missing, and `montezuma_revenge.bin` from PyPI's pinned `ale-py` wheel (only that
# one file is kept) into the git-ignored cache, checked against its md5 (MONTEZUMA.md).
# ALE knows a game by the ROM's file name, so the file keeps it.
# DTSIL_CACHE overrides the cache root (default: .cache in the repository).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
ale_py=0.12.1
rom_md5=3347a6dd59049b15a38394aa2dafa585
dir="${DTSIL_CACHE:-$root/.cache}/atari-roms"
rom="$dir/montezuma_revenge.bin"

# shellcheck source=deploy/wheel-file.sh
source "$root/deploy/wheel-file.sh"
md5() { md5sum "$1" | cut -d' ' -f1; }

if ! command -v cmake >/dev/null; then
    if command -v apt-get >/dev/null && [[ "$(id -u)" == 0 ]]; then
        echo "installing cmake (apt-get) for the ALE build" >&2
        { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq cmake; } >/dev/null 2>&1 ||
            fail "apt-get could not install cmake; connect this machine to Debian's package archive or install cmake yourself"
    else
        fail "cmake is needed to build ALE (the ale-sys crate); install it (Debian: apt-get install cmake) and run this again"
    fi
fi

if [[ -f "$rom" && "$(md5 "$rom")" == "$rom_md5" ]]; then
    echo "$rom"
    exit 0
fi
mkdir -p "$dir"
echo "fetching montezuma_revenge.bin (PyPI wheel ale-py==$ale_py) into $dir" >&2
wheel_file ale-py "$ale_py" ale_py/roms/montezuma_revenge.bin "$rom.part" \
    "put montezuma_revenge.bin (md5 $rom_md5) in $dir"
got="$(md5 "$rom.part")"
[[ "$got" == "$rom_md5" ]] ||
    { rm -f "$rom.part"; fail "montezuma_revenge.bin from the wheel has md5 $got, expected $rom_md5; nothing was installed (a changed or corrupted download)"; }
mv "$rom.part" "$rom"
echo "$rom"
