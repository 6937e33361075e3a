#!/usr/bin/env bash
# The policy-alone tables of docs/BENCHMARKS.md: cost-tracer and greedy, 512 steps, seeds 0-4,
# one JSON line per episode. Arguments after the scheme go to every `mats-ros bench` (e.g. other
# weights); PLANNERS picks the planners (default "cost-tracer greedy").
#   bash bench/policy_families.sh fixed  > a.jsonl   # one map per family (map seed 0), instance seeds 0-4
#   bash bench/policy_families.sh pogema > b.jsonl   # POGEMA's seeding: seed S draws map S and instance S
#   PLANNERS=cost-tracer bash bench/policy_families.sh pogema --option weights='"runs/r/stage2/weights.pt"'
cd "$(dirname "$0")/.."
scheme=${1:-fixed}
shift || true
case $scheme in fixed|pogema) ;; *) echo "usage: $0 fixed|pogema" >&2; exit 2;; esac
for fam in random-24-15 random-24-20 random-24-10 random-24-25 maze-25-1 maze-25-2 \
           maze-25-1-loops20 maze-25-2-loops20 warehouse; do
  n=32; [ "$fam" = warehouse ] && n=64
  for s in 0 1 2 3 4; do
    ms=0; [ "$scheme" = pogema ] && ms=$s
    case $fam in
      warehouse) m=warehouse ;;
      *-loops20) m=${fam%-loops20}-$ms-loops20 ;;
      *) m=$fam-$ms ;;
    esac
    for p in ${PLANNERS:-cost-tracer greedy}; do
      mats-ros bench --map $m --agents $n --seed $s --steps 512 --planner $p --json "$@"
    done
  done
done
