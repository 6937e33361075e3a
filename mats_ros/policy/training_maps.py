"""The mix of maps the policy trains on: random maps, mazes (corridors 1 and 2 wide), warehouses.

Map sizes scale with the number of robots so that robots occupy a chosen fraction of the free
cells (``robot_density``, drawn per map). None of the evaluation maps is drawn here by name:
random maps use seeds ``>= 10_000`` and warehouses are randomised shelf layouts.

The benchmark-like scenes (:func:`sample_scene_map`, :data:`SCENE_ROBOTS`) are the evaluation's
kinds of map drawn with its generators but other seeds: the paper's warehouse itself (the
instances differ: their seeds are drawn ``>= TRAINING_SEED_MIN`` by the caller), and 17-21 cell
``scatter``/``wallmaze`` maps of seeds ``>= TRAINING_SEED_MIN`` (the benchmark's are 0-9).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.grid import GridMap
from ..core.maps import (benchmark_maze_params, benchmark_random_params, maze_map, random_map, scatter_map,
                         wall_maze_map, warehouse_map)

FAMILIES = ("random", "maze1", "maze2", "warehouse")
#: Benchmark-like scenes and their benchmark robot counts ``(fewest, most)``: the warehouse at
#: 96-192 robots (its 192 start cells), the 17-21 cell random and maze maps at 64.
SCENE_ROBOTS = {"warehouse": (96, 192), "scatter": (64, 64), "wallmaze": (64, 64)}
#: The smallest map or instance seed training draws (evaluation uses 0-9).
TRAINING_SEED_MIN = 10_000


def sample_scene_map(scene: str, rng: np.random.Generator) -> GridMap:
    """The map of one benchmark-like scene (:data:`SCENE_ROBOTS`): ``warehouse`` is the paper's
    33x46 map; ``scatter`` / ``wallmaze`` are drawn by the benchmark's generators
    (:func:`~mats_ros.core.maps.benchmark_random_params`, ``benchmark_maze_params``) with a seed
    ``>= TRAINING_SEED_MIN`` from ``rng``."""
    if scene == "warehouse":
        return warehouse_map()
    seed = int(rng.integers(TRAINING_SEED_MIN, 2**31 - 1))
    if scene == "scatter":
        return scatter_map(*benchmark_random_params(seed), seed)
    if scene == "wallmaze":
        return wall_maze_map(*benchmark_maze_params(seed), seed)
    raise ValueError(f"unknown scene {scene!r}; known: {', '.join(SCENE_ROBOTS)}")


def sample_map(family: str, robots: int, robot_density: float, rng: np.random.Generator) -> GridMap:
    """One training map of ``family`` sized so that ``robots`` fill about ``robot_density`` of it.

    ``random``: obstacle density uniform in [0.10, 0.30]. ``maze1``/``maze2``: perfect mazes with
    corridors 1 / 2 wide. ``warehouse``: rows of shelves with gaps and open end blocks.
    """
    if not 0.0 < robot_density < 1.0:
        raise ValueError(f"robot_density must be in (0, 1), got {robot_density}")
    seed = int(rng.integers(10_000, 2**31 - 1))
    free_needed = robots / robot_density
    if family == "random":
        density = float(rng.uniform(0.10, 0.30))
        size = max(8, math.ceil(math.sqrt(free_needed / (1.0 - density))))
        return random_map(size, density, seed)
    if family in ("maze1", "maze2"):
        width = 1 if family == "maze1" else 2
        free_fraction = 0.5 if width == 1 else 0.55
        size = max(2 * (width + 1) + 1, math.ceil(math.sqrt(free_needed / free_fraction)))
        return maze_map(size, width, seed)
    if family == "warehouse":
        return warehouse_like(free_needed, rng, seed)
    raise ValueError(f"unknown map family {family!r}; known: {', '.join(FAMILIES)}")


def warehouse_like(free_needed: float, rng: np.random.Generator, seed: int) -> GridMap:
    """Shelf rows (1 cell thick, every 3rd or 4th row) split into runs with 1-2 cell gaps,
    with an open block of ``end`` columns at both sides."""
    period = int(rng.integers(3, 5))
    run = int(rng.integers(4, 11))
    gap = int(rng.integers(1, 3))
    end = int(rng.integers(2, 6))
    shelf_fraction = (run / (run + gap)) / period
    # height ~ 0.75 * width keeps the shape close to the paper's 33x46 warehouse
    area = free_needed / (1.0 - 0.8 * shelf_fraction)
    width = max(2 * end + run + 2, math.ceil(math.sqrt(area / 0.75)))
    height = max(period + 2, math.ceil(area / width))
    obstacles = np.zeros((height, width), dtype=bool)
    for r in range(period - 1, height - 1, period):
        c = end
        while c + run <= width - end:
            obstacles[r, c:c + run] = True
            c += run + gap
    return GridMap(f"warehouse-like-{height}x{width}-{seed}", obstacles)
