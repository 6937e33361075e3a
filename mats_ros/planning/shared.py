"""What the planners of one process share: network evaluators and per-map precomputation.

Both are pure memos (loading weights once, padding distance fields once), never behaviour: a
planner built with a fresh object decides exactly as with the shared one.

- :func:`shared_evaluator`: one :class:`~mats_ros.policy.evaluator.Evaluator` per
  ``(weights, runtime)``.
- :func:`shared_paths`: one :class:`~mats_ros.core.congestion.CongestionPaths` per map.
- :func:`map_memo`: one object per ``(owner, key)``, the owner a map or a distance cache
  (compared by identity, held while it is among the 8 most recent owners).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Callable, Optional, TypeVar

from ..core.congestion import CongestionPaths
from ..core.grid import GridMap

T = TypeVar("T")

_EVALUATORS: dict[tuple[Optional[str], str], Any] = {}
_MAP_MEMOS: "OrderedDict[int, tuple[object, dict]]" = OrderedDict()
MAX_OWNERS = 8


def shared_evaluator(weights: Optional[str] = None, runtime: str = "auto"):
    """The CostTracer evaluator of ``weights`` (default: the shipped ones) on ``runtime``,
    loaded once per process."""
    key = (weights, runtime)
    ev = _EVALUATORS.get(key)
    if ev is None:
        from ..policy.evaluator import Evaluator

        ev = _EVALUATORS[key] = Evaluator(weights, runtime)
    return ev


def map_memo(owner: object, key: tuple, build: Callable[[], T]) -> T:
    """``build()`` once per ``(owner, key)``: the owner is held (so its id is never reused)
    while it is among the :data:`MAX_OWNERS` most recently used."""
    entry = _MAP_MEMOS.get(id(owner))
    if entry is None or entry[0] is not owner:
        entry = _MAP_MEMOS[id(owner)] = (owner, {})
        while len(_MAP_MEMOS) > MAX_OWNERS:
            _MAP_MEMOS.popitem(last=False)
    else:
        _MAP_MEMOS.move_to_end(id(owner))
    memo = entry[1]
    got = memo.get(key)
    if got is None:
        got = memo[key] = build()
    return got


def shared_paths(grid: GridMap, lanes: float = 0.0) -> CongestionPaths:
    """One :class:`~mats_ros.core.congestion.CongestionPaths` per map object and lane
    surcharge (its heuristic cache serves every robot of the map)."""
    return map_memo(grid, ("congestion-paths", float(lanes)), lambda: CongestionPaths(grid, lanes=float(lanes)))
