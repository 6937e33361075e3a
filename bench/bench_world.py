"""World steps per second: mats_ros.core vs POGEMA 1.4.0 on the same instances, one run.

Both worlds get the same random actions. POGEMA computes every robot's observation inside its
step, so ours is timed twice: the bare step, and step + observe() for all robots.
Prints a table (medians over repeats) and, with --json, one JSON object.

    python bench/bench_world.py [--repeats 5] [--steps 200] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test"))

from mats_ros.core.instances import make_instance  # noqa: E402
from mats_ros.core.maps import load_map  # noqa: E402
from mats_ros.core.world import LifelongWorld  # noqa: E402
from pogema_oracle import make_pogema_env  # noqa: E402

CASES = [("random-64-20-0", 64), ("random-64-20-0", 256), ("warehouse", 64), ("warehouse", 192)]


def actions_for(n: int, steps: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 5, size=(steps, n))


def time_ours(grid, n, actions, observe: bool) -> float:
    world = LifelongWorld(make_instance(grid, n, 0), episode_length=len(actions))
    t0 = time.perf_counter()
    for a in actions:
        world.step(a)
        if observe:
            world.observe()
    return len(actions) / (time.perf_counter() - t0)


def time_pogema(grid, n, actions) -> float:
    env = make_pogema_env(grid, n, 0, episode_length=len(actions))
    lists = [a.tolist() for a in actions]
    t0 = time.perf_counter()
    for a in lists:
        env.step(a)
    return len(actions) / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    for map_name, n in CASES:
        grid = load_map(map_name)
        samples = {"ours_step": [], "ours_step_observe": [], "pogema_step": []}
        for rep in range(args.repeats):  # interleaved so machine noise hits all three alike
            acts = actions_for(n, args.steps, rep)
            samples["ours_step"].append(time_ours(grid, n, acts, observe=False))
            samples["ours_step_observe"].append(time_ours(grid, n, acts, observe=True))
            samples["pogema_step"].append(time_pogema(grid, n, acts))
        med = {k: statistics.median(v) for k, v in samples.items()}
        rows.append({"map": map_name, "agents": n, **{k: round(v, 1) for k, v in med.items()},
                     "ratio_step": round(med["ours_step"] / med["pogema_step"], 1),
                     "ratio_step_observe": round(med["ours_step_observe"] / med["pogema_step"], 1)})
    if args.json:
        print(json.dumps({"repeats": args.repeats, "steps": args.steps, "rows": rows}))
    else:
        print(f"world steps/s, median of {args.repeats} x {args.steps} steps, random actions")
        print(f"{'map':16s} {'agents':>6s} {'ours step':>10s} {'ours+obs':>10s} {'pogema':>10s} {'ratio':>6s} {'ratio+obs':>9s}")
        for r in rows:
            print(f"{r['map']:16s} {r['agents']:6d} {r['ours_step']:10.1f} {r['ours_step_observe']:10.1f} "
                  f"{r['pogema_step']:10.1f} {r['ratio_step']:6.1f} {r['ratio_step_observe']:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
