"""Paired sweep of cheap planners: the same episodes (map x instance seed) under several planner
specs, with each spec's mean and its paired difference to the first spec.

Meant for the path-layer options (``dynamic_weight``, ``lanes``, ``parked_after``, the jam escape)
tried on ``follower-ct`` first: 0.2 ms per decision, about 5 s per 64-robot, 256-step episode,
so a hundred episodes fit in minutes where one ``mats-lp`` episode takes ten. One episode per
map is too noisy to choose an option on the dense maps (docs/BENCHMARKS.md, "Tuning the guided
planner for random maps"); many paired episodes are not.

    python bench/paired_sweep.py --maps 0-22 --seeds 0-3 \\
        --planner "follower-ct@base:lookahead=3;weights=costtracer-distilled" \\
        --planner "follower-ct@p3:lookahead=3;weights=costtracer-distilled;parked_after=3" \\
        --out runs/parked.jsonl

Maps: the POGEMA benchmark's 17-21 cell random maps (``--kind random``, map seeds) or wall mazes
(``--kind maze``). Planner specs as ``mats-ros experiment --planners`` takes them. Rows append to
``--out`` (JSON lines) and a run resumes from them; the summary is printed at the end.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path

from mats_ros.core.config import parse_int_ranges
from mats_ros.core.maps import benchmark_maze_name, benchmark_random_name, load_map
from mats_ros.eval.experiments import parse_planner
from mats_ros.eval.runner import run_episode


def summary(rows: list[dict], labels: list[str]) -> list[str]:
    """One line per planner label: episodes, mean, and against the first label (on the episodes
    both ran) the relative change, the paired difference's standard error and the wins."""
    by = {lab: {(r["map"], r["seed"]): r["throughput"] for r in rows if r["label"] == lab} for lab in labels}
    base = by[labels[0]]
    lines = []
    for lab in labels:
        keys = sorted(set(by[lab]) & set(base))
        if not keys:
            lines.append(f"{lab}: no episodes")
            continue
        a = [by[lab][k] for k in keys]
        b = [base[k] for k in keys]
        d = [x - y for x, y in zip(a, b)]
        se = statistics.stdev(d) / math.sqrt(len(d)) if len(d) > 1 else 0.0
        rel = statistics.mean(a) / statistics.mean(b) - 1 if statistics.mean(b) else math.nan
        lines.append(f"{lab}: {len(keys)} episodes, mean {statistics.mean(a):.3f} (first spec {statistics.mean(b):.3f}), "
                     f"{rel:+.1%}, paired difference {statistics.mean(d):+.3f} +- {se:.3f} (s.e.), "
                     f"higher on {sum(x > 0 for x in d)}, lower on {sum(x < 0 for x in d)}")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kind", choices=("random", "maze"), default="random")
    ap.add_argument("--maps", default="0-22", help="map seeds, e.g. 0-22 or 0,3-5")
    ap.add_argument("--seeds", default="0-1", help="instance seeds")
    ap.add_argument("--agents", type=int, default=64)
    ap.add_argument("--steps", type=int, default=256)
    ap.add_argument("--planner", action="append", required=True, help="a planner spec (repeat; the first is the baseline)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    specs = [parse_planner(p) for p in args.planner]
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise SystemExit(f"planner labels must differ: {labels}")
    name = benchmark_random_name if args.kind == "random" else benchmark_maze_name
    rows = [json.loads(line) for line in args.out.read_text().splitlines()] if args.out.exists() else []
    done = {(r["map"], r["seed"], r["label"]) for r in rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "a") as f:
        for m in parse_int_ranges(args.maps, "--maps"):
            grid = load_map(name(m))
            for seed in parse_int_ranges(args.seeds, "--seeds"):
                for spec in specs:
                    if (grid.name, seed, spec.label) in done:
                        continue
                    res = run_episode(grid, args.agents, seed, spec.name, args.steps, dict(spec.options))
                    row = {"map": grid.name, "seed": seed, "label": spec.label, "planner": spec.name,
                           "options": spec.options, "agents": args.agents, "steps": args.steps,
                           "throughput": res.throughput, "ms_per_decision": res.ms_per_decision}
                    f.write(json.dumps(row) + "\n")
                    f.flush()
                    rows.append(row)
                    print(f"{grid.name} seed {seed} {spec.label}: {res.throughput:.3f}", flush=True)
    print("\n".join(summary(rows, labels)))


if __name__ == "__main__":
    main()
