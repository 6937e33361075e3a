"""Search targets for distilling MATS-LP into its network: what the search chose, next to what
the network saw.

:func:`collect_episode` runs one in-process lifelong episode with a ``mats-lp*`` planner per robot
and keeps, for every robot and step, the planning robot's root features (exactly as the
evaluator was fed them) and the root visits of its own moves (summed over the other branching
robots' actions). Training the network's policy toward those visits (:mod:`mats_ros.policy.distill`)
is one round of expert iteration: the search improves on the prior, the prior learns the
improvement, the next search starts from a better prior (and models the other robots, who follow
the same network inside the IMDP, closer to how searching robots really move).

Arrays (``N`` = robots x steps kept):

- ``features`` float16 ``[N, 2, m, m]``: occupancy and cost channels (float16 holds the cost
  channel's values to ~1e-3 relative; the occupancy channel exactly);
- ``visits`` float32 ``[N, 5]``: root visits per own action (``0..4``), not normalised;
- ``action`` int8 ``[N]``: the move the planner made.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from ..core.actions import NUM_ACTIONS
from ..core.distances import CostToGo
from ..core.grid import GridMap
from ..core.observation import DEFAULT_OBS_RADIUS
from ..core.world import LifelongWorld
from ..planning.mats_lp import MatsLpPlanner
from ..planning.protocol import act_all, planner_rng
from ..planning.registry import make_planner
from ..policy.features import normalisation_of


def root_targets(planner: MatsLpPlanner) -> tuple[np.ndarray, np.ndarray]:
    """``(features float32 [2, m, m], visits float64 [5])`` of ``planner``'s last decision."""
    model, result = planner.last_model, planner.last_result
    if model is None or result is None:
        raise ValueError("the planner has not decided yet")
    key = model.situation_keys(model.root, [0])
    features = planner.map_ctx.features(key, normalisation_of(planner.evaluator))[0]
    visits = np.bincount(result.joint_actions[:, 0], weights=result.visit_counts, minlength=NUM_ACTIONS)
    return features, visits


def collect_episode(grid: GridMap, agents: int, seed: int, steps: int, planner: str = "mats-lp-congestion",
                    planner_config: dict[str, Any] | None = None, obs_radius: int = DEFAULT_OBS_RADIUS,
                    progress: Optional[Callable[[int, int], None]] = None) -> dict[str, np.ndarray]:
    """One episode's search targets (see the module docstring) plus ``throughput`` (float64 [1])."""
    ctg = CostToGo(grid)
    world = LifelongWorld.for_map(grid, agents, seed, steps, obs_radius, ctg)
    planners = [make_planner(planner, grid, i, planner_config, planner_rng(seed, i), cost_to_go=ctg)
                for i in range(agents)]
    if not all(isinstance(p, MatsLpPlanner) for p in planners):
        raise ValueError(f"planner {planner!r} is not a MATS-LP planner (no search to distill)")
    feats, visits, actions = [], [], []
    while not world.done:
        moves = act_all(planners, world.observe())
        for p, a in zip(planners, moves):
            f, v = root_targets(p)
            feats.append(f.astype(np.float16))
            visits.append(v.astype(np.float32))
            actions.append(a)
        world.step(np.asarray(moves, dtype=np.int64))
        if progress is not None:
            progress(world.t, steps)
    return {"features": np.stack(feats), "visits": np.stack(visits), "action": np.asarray(actions, np.int8),
            "throughput": np.array([world.throughput])}


def save_targets(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write the arrays and ``meta`` (a JSON string entry: map, agents, seed, planner, ...)."""
    np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
