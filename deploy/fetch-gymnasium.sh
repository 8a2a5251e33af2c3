#!/usr/bin/env bash
# Puts Gymnasium 1.4.0 and MiniGrid 3.2.0 (PyPI's pinned wheels and what they need) into a
# virtual environment under the git-ignored cache and prints its folder: the packages the
# actors' embedded Python imports for `env.name = "gymnasium"` (DTSIL_GYMNASIUM_VENV, else
# this folder; a config's env.gymnasium.venv names another). The venv is made with the
# `python3` on PATH, whose version must be the one the actor links (pyo3 builds against the
# same `python3`). DTSIL_CACHE overrides the cache root (default: .cache in the repository).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
gymnasium=1.4.0
minigrid=3.2.0
venv="${DTSIL_CACHE:-$root/.cache}/gymnasium-$gymnasium"
python="$venv/bin/python"
fail() { echo "error: $*" >&2; exit 1; }

check="import gymnasium, minigrid, sys; sys.exit(gymnasium.__version__ != '$gymnasium' or minigrid.__version__ != '$minigrid')"
if [[ -x "$python" ]] && "$python" -c "$check" 2>/dev/null; then
    echo "$venv"
    exit 0
fi
command -v python3 >/dev/null ||
    fail "python3 is needed for Gymnasium $gymnasium; install python3 with pip and venv"
echo "installing Gymnasium $gymnasium and MiniGrid $minigrid (PyPI) into $venv" >&2
rm -rf "$venv"
python3 -m venv "$venv" ||
    fail "cannot make a virtual environment in $venv; install python3's venv module (Debian: python3-venv)"
log="$venv/pip.log"
"$python" -m pip install --quiet --disable-pip-version-check "gymnasium==$gymnasium" "minigrid==$minigrid" >"$log" 2>&1 ||
    { tail -n1 "$log" >&2; rm -rf "$venv"; fail "cannot install gymnasium==$gymnasium minigrid==$minigrid from PyPI; connect this machine to PyPI"; }
echo "$venv"
