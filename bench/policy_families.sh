#!/usr/bin/env bash
# The policy-alone table of docs/BENCHMARKS.md: cost-tracer and greedy, 512 steps, seeds 0-4, one JSON line per episode.
# Usage: bash bench/policy_families.sh > results.jsonl
cd "$(dirname "$0")/.."
for m in random-24-15-0 random-24-20-0 random-24-10-0 random-24-25-0 maze-25-1-0 maze-25-2-0 warehouse; do
  n=32; [ "$m" = warehouse ] && n=64
  for s in 0 1 2 3 4; do
    for p in cost-tracer greedy; do
      mats-ros bench --map $m --agents $n --seed $s --steps 512 --planner $p --json
    done
  done
done
