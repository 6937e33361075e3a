#!/usr/bin/env bash
# Held-out sweep of the cost-tracer sampling temperature (maps random-24-{15,25}-{1,2}, instance
# seeds 10-14: none of them is in the policy table). One JSON line per episode.
# Usage: bash bench/tune_temperature.sh > sweep.jsonl
cd "$(dirname "$0")/.."
for m in random-24-15-1 random-24-15-2 random-24-25-1 random-24-25-2; do
  for s in 10 11 12 13 14; do
    mats-ros bench --map $m --agents 32 --seed $s --steps 512 --planner greedy --json
    for t in 0.5 0.7 1.0 1.4 2.0; do
      mats-ros bench --map $m --agents 32 --seed $s --steps 512 --planner cost-tracer --option temperature=$t --json
    done
  done
done
