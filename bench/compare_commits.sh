#!/usr/bin/env bash
# Decision cost of two commits, measured alternately (A B A B ...) so that a noisy machine
# weighs on both alike: bench/bench_mcts.py from a scratch worktree of each commit.
#
#   bash bench/compare_commits.sh OLD NEW [ROUNDS] [bench_mcts.py options...]
#   e.g. bash bench/compare_commits.sh 239eb0b HEAD 2 --instances warehouse:128 --steps 4
# BENCH=path/to/bench_mcts.py runs that one script on both commits' code (default: each
# commit's own bench/bench_mcts.py).
set -euo pipefail
old=$1 new=$2 rounds=${3:-2}
shift $(( $# >= 3 ? 3 : $# ))
repo=$(git rev-parse --show-toplevel)
python=${PYTHON:-python}
bench=${BENCH:+$(realpath "$BENCH")}
scratch=$(mktemp -d -t mats_ros_compare.XXXXXX)
trap 'git -C "$repo" worktree remove --force "$scratch/a" >/dev/null 2>&1 || true;
      git -C "$repo" worktree remove --force "$scratch/b" >/dev/null 2>&1 || true; rm -rf "$scratch"' EXIT
git -C "$repo" worktree add --detach "$scratch/a" "$old" >/dev/null 2>&1
git -C "$repo" worktree add --detach "$scratch/b" "$new" >/dev/null 2>&1
for side in a b; do  # compiled parts (the C tree, where the commit has one), built in place
  if grep -q ext_modules "$scratch/$side/setup.py"; then
    (cd "$scratch/$side" && "$python" setup.py -q build_ext --inplace >/dev/null 2>&1)
  fi
done
for round in $(seq "$rounds"); do
  for side in a b; do
    commit=$([ $side = a ] && echo "$old" || echo "$new")
    echo "== round $round, $commit ($(git -C "$scratch/$side" rev-parse --short HEAD))"
    (cd "$scratch/$side" && PYTHONPATH="$scratch/$side" "$python" "${bench:-bench/bench_mcts.py}" "$@")
  done
done
