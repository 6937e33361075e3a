"""The fleet boundary: positions in, moves out.

The world node talks to the fleet only through :class:`FleetAdapter`. :class:`SimulatedFleet`
is the simulator (the core :class:`~mats_ros.core.world.LifelongWorld`); a warehouse bridge
implements the same four members against real robots (``state`` reads their cells and goals,
``apply`` sends one move per robot and returns once the moves are done, reporting what each
robot actually did). The planners cannot tell the two apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..core.distances import CostToGo
from ..core.grid import GridMap
from ..core.world import LifelongWorld


@dataclass(frozen=True)
class FleetState:
    """The fleet before step ``step``: ``positions``/``goals`` ``int64 [N, 2]`` (row, col),
    ``goal_index`` ``int64 [N]`` (goals each robot was given before its current one)."""

    step: int
    positions: np.ndarray
    goals: np.ndarray
    goal_index: np.ndarray


@dataclass(frozen=True)
class AppliedStep:
    """What the fleet did in step ``step``: ``executed`` ``int64 [N]`` actions after conflicts
    (a blocked robot waited), ``reached`` ``bool [N]`` robots that reached their goal."""

    step: int
    executed: np.ndarray
    reached: np.ndarray


@runtime_checkable
class FleetAdapter(Protocol):
    grid: GridMap
    """The static map sent to every planner."""

    @property
    def num_robots(self) -> int: ...

    @property
    def done(self) -> bool:
        """True when the episode (or the shift) is over."""
        ...

    def state(self) -> FleetState: ...

    def apply(self, actions: np.ndarray) -> AppliedStep:
        """Carry out one move per robot (``int64 [N]``, 0..4; 0 for robots that missed)."""
        ...


class SimulatedFleet:
    """The simulator: a :class:`LifelongWorld` of ``robots`` robots on ``grid`` for ``steps`` steps."""

    def __init__(self, grid: GridMap, robots: int, seed: int, steps: int, obs_radius: int = 5,
                 cost_to_go: CostToGo | None = None):
        self.grid = grid
        self.world = LifelongWorld.for_map(grid, robots, seed, steps, obs_radius, cost_to_go)

    @property
    def num_robots(self) -> int:
        return self.world.num_agents

    @property
    def done(self) -> bool:
        return self.world.done

    def state(self) -> FleetState:
        w = self.world
        return FleetState(w.t, w.positions.copy(), w.goals.copy(), w.goals_reached.copy())

    def apply(self, actions: np.ndarray) -> AppliedStep:
        r = self.world.step(np.asarray(actions, dtype=np.int64))
        return AppliedStep(r.step, r.executed, r.reached)


def make_adapter(spec: str, grid: GridMap, robots: int, seed: int, steps: int, obs_radius: int) -> FleetAdapter:
    """The fleet named by the world's ``fleet_adapter`` parameter.

    ``"simulator"`` is :class:`SimulatedFleet`; ``"package.module:factory"`` calls
    ``factory(grid=..., robots=..., seed=..., steps=..., obs_radius=...)`` of a bridge, which must
    return a :class:`FleetAdapter`. Errors name the parameter.
    """
    if spec == "simulator":
        return SimulatedFleet(grid, robots, seed, steps, obs_radius)
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ValueError(f"fleet_adapter must be 'simulator' or 'package.module:factory', got {spec!r}")
    import importlib

    try:
        factory = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"fleet_adapter {spec!r} cannot be loaded: {exc}") from exc
    adapter = factory(grid=grid, robots=robots, seed=seed, steps=steps, obs_radius=obs_radius)
    if not isinstance(adapter, FleetAdapter):
        raise ValueError(f"fleet_adapter {spec!r} returned {type(adapter).__name__}, which is not a FleetAdapter")
    if adapter.num_robots != robots:
        raise ValueError(f"fleet_adapter {spec!r} has {adapter.num_robots} robots, the scenario says {robots}")
    return adapter
