#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment and install the pinned dependencies.
# Usage: scripts/setup_env.sh [requirements file]   (default: requirements.txt)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${MATS_ROS_VENV:-$ROOT/.venv}"
REQ="${1:-$ROOT/requirements.txt}"
PY="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade "pip==26.3" "setuptools==84.2.1"
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$REQ"
if [ "$(basename "$REQ")" = "requirements-test.txt" ]; then
  # The POGEMA benchmark's map generators, the tests' oracle for scatter-*/wallmaze-* maps. Without
  # its dependencies: it pins wandb, dask and matplotlib, which the generators do not use.
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps "pogema-toolbox==0.1.1"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e "$ROOT"
echo "environment ready: $VENV" >&2
