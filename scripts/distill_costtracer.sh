#!/bin/bash
# Rebuild the distilled CostTracer (mats_ros/policy/weights/costtracer-distilled.*): collect
# mats-lp-congestion's search targets on three training instances (not the evaluation ones:
# warehouse seeds 100-101, the toolbox maze of map seed 130) with the shipped weights, then
# train the shipped network toward them (one round of expert iteration). About 26 min of wall for
# the collection and 2 for the training (one torch thread) on the 2-core AMD EPYC VM of docs/BENCHMARKS.md.
#   bash scripts/distill_costtracer.sh [OUT_DIR]      (default runs/distill)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/distill}
M=".venv/bin/mats-ros"
[ -x "$M" ] || { echo "no .venv: run 'bash scripts/setup_env.sh requirements-test.txt' first" >&2; exit 2; }
mkdir -p "$OUT"
$M distill collect --map warehouse --agents 96 --seed 100 --out "$OUT/wh96_s100.npz"
$M distill collect --map wallmaze-19x21-5-7-0.7907057820719796-130 --agents 64 --seed 0 --out "$OUT/maze_130.npz"
$M distill collect --map warehouse --agents 128 --seed 101 --out "$OUT/wh128_s101.npz"
$M distill train "$OUT/wh96_s100.npz" "$OUT/maze_130.npz" "$OUT/wh128_s101.npz" --out "$OUT/v1" --epochs 6
