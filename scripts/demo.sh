#!/usr/bin/env bash
# Fresh machine -> environment -> the main job: a simulated warehouse fleet, printing throughput.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup_env.sh" "$ROOT/requirements.txt"
source "$ROOT/scripts/ros_env.sh"
exec "${MATS_ROS_VENV:-$ROOT/.venv}/bin/mats-ros" bench --map warehouse --agents 64 --seed 0 --steps 512 \
  --planner greedy --progress "$@"
