#!/usr/bin/env bash
# Fresh machine -> environment -> the whole test suite. Exit code is pytest's (5 = no test ran = failure).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup_env.sh" "$ROOT/requirements-test.txt"
source "$ROOT/scripts/ros_env.sh"
cd "$ROOT"
set +e
"${MATS_ROS_VENV:-$ROOT/.venv}/bin/python" -m pytest -q -p no:cacheprovider "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then echo "pytest ran no test: failing" >&2; exit 1; fi
exit "$rc"
