"""Cost-to-go timing: every free cell of a 64x64 map as goal, and a 256-robot episode's set-up.

    python bench/bench_cost_to_go.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from mats_ros.core.distances import CostToGo
from mats_ros.core.instances import make_instance
from mats_ros.core.maps import load_map
from mats_ros.core.world import LifelongWorld


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    grid = load_map("random-64-20-0")
    all_s, one_ms, setup_s, episode_s = [], [], [], []
    for _ in range(args.repeats):
        ctg = CostToGo(grid)
        t0 = time.perf_counter()
        fields = ctg.all_fields()
        all_s.append(time.perf_counter() - t0)
        ctg = CostToGo(grid)
        cells = np.argwhere(grid.free)[:500]
        t0 = time.perf_counter()
        for r, c in cells:
            ctg.field((int(r), int(c)))
        one_ms.append((time.perf_counter() - t0) / len(cells) * 1e3)
        t0 = time.perf_counter()
        ctg = CostToGo(grid)
        world = LifelongWorld(make_instance(grid, 256, 0, cost_to_go=ctg), 512, cost_to_go=ctg)
        for g in world.goals:
            ctg.field((int(g[0]), int(g[1])))
        setup_s.append(time.perf_counter() - t0)
        rng = np.random.default_rng(0)
        t0 = time.perf_counter()
        for _ in range(512):
            world.step(rng.integers(0, 5, size=256))
            world.observe()
        episode_s.append(time.perf_counter() - t0)
    print(f"map random-64-20-0: {grid.num_free} free cells; medians of {args.repeats}")
    print(f"all free cells as goals (one batched call): {statistics.median(all_s):.3f} s -> {fields.shape} int16, "
          f"{fields.nbytes / 2**20:.1f} MiB")
    print(f"one goal on demand (cached LRU):            {statistics.median(one_ms):.3f} ms")
    print(f"256-robot episode set-up (instance + world + first-goal fields): {statistics.median(setup_s):.3f} s")
    print(f"256-robot episode, 512 steps + observations, random actions:     {statistics.median(episode_s):.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
