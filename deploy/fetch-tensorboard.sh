#!/usr/bin/env bash
# Puts TensorBoard 2.21.0 (PyPI's pinned `tensorboard` wheel and what it needs) into a
# virtual environment under the git-ignored cache and prints its python, for the test that
# reads a run's event files with TensorBoard's own reader (DTSIL_TENSORBOARD_PYTHON).
# DTSIL_CACHE overrides the cache root (default: .cache in the repository).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
version=2.21.0
venv="${DTSIL_CACHE:-$root/.cache}/tensorboard-$version"
python="$venv/bin/python"
fail() { echo "error: $*" >&2; exit 1; }

if [[ -x "$python" ]] && "$python" -c "import tensorboard, sys; sys.exit(tensorboard.__version__ != '$version')" 2>/dev/null; then
    echo "$python"
    exit 0
fi
command -v python3 >/dev/null ||
    fail "python3 is needed for TensorBoard $version; install python3 with pip and venv"
echo "installing TensorBoard $version (PyPI) into $venv" >&2
rm -rf "$venv"
python3 -m venv "$venv" ||
    fail "cannot make a virtual environment in $venv; install python3's venv module (Debian: python3-venv)"
log="$venv/pip.log"
"$python" -m pip install --quiet --disable-pip-version-check "tensorboard==$version" >"$log" 2>&1 ||
    { tail -n1 "$log" >&2; rm -rf "$venv"; fail "cannot install tensorboard==$version from PyPI; connect this machine to PyPI"; }
echo "$python"
