#!/usr/bin/env bash
# Fresh machine -> environment -> the main job: a simulated warehouse fleet over ROS 2
# (world simulator + planner processes, localhost-only DDS), printing throughput as it goes.
# Extra arguments go to `mats-ros fleet` (e.g. --planner mats-lp --steps 128 --deadline 0).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup_env.sh" "$ROOT/requirements.txt"
source "$ROOT/scripts/ros_env.sh"
exec "${MATS_ROS_VENV:-$ROOT/.venv}/bin/mats-ros" fleet --map warehouse --robots 32 --planner cost-tracer \
  --steps 512 "$@"
