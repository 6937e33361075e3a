"""``follower`` and ``follower-ct``: Follower-style planners (a congestion-aware path, re-planned
every step, and a local rule or policy that follows it).

Every step a robot (1) adds the robots it sees to its :class:`~mats_ros.core.congestion.SeenCounts` (cleared
on a new goal), (2) re-plans its path to the goal by :class:`~mats_ros.core.congestion.CongestionPaths` A*
(entry cost = static penalty + ``dynamic_weight`` * seen count), (3) takes the next path cell as
its subgoal and acts toward it:

- ``follower`` (a rule, no network): move to the subgoal if no robot it sees stands there. If a
  robot stands there and that robot's shortest moves toward its own (observed) goal do not
  include this robot's cell, move anyway: it is probably leaving, and if it stays the world
  only makes this robot wait. If it does want this robot's cell (head-on), yield with
  probability ``yield_prob`` (one ``rng.random()``), else push on toward the subgoal. Yielding
  steps to the free neighbour (no robot seen on it, not the subgoal) with the least static-cost
  distance to the goal if that is below staying's (ties by ``rng``); when none is, it waits or
  (probability 1/2) steps to a random such neighbour, backwards included, so two robots facing
  each other in a one-cell corridor do not both wait forever.
- ``follower-ct``: the shipped CostTracer network picks the action, with the cost-to-go
  channel of its input computed toward the subgoal (``lookahead`` cells along the path; 1 =
  the next cell) instead of the far goal. The centre cell's progress signal still measures
  progress toward the far goal (``d_now - d_best`` of the real goal, as ``cost-tracer``).
  Sampled like ``cost-tracer`` (``sample``, ``temperature``). The default ``lookahead`` is the
  next cell (Follower's subgoal); measured on the warehouse (256 steps, seeds 0-1) ``lookahead=3``
  delivers more: 2.35 / 3.51 goals per step at 96 / 192 robots against 2.02 / 2.85
  (``docs/results/follower_ct_lookahead.jsonl``).

Only the robot's own observations and its memory of them are used.

Config keys, ``follower``: ``dynamic_weight`` (float >= 0, default 1), ``yield_prob`` (0..1,
default 0.5), ``lanes`` (float >= 0, default 0: the path's surcharge per move against the map's
one-way lane pattern, :func:`~mats_ros.core.congestion.against_lane`), ``parked_after`` (int >= 0,
default 0 = off) and ``parked_weight`` (float >= 0, default 10): a cell the robot has seen occupied
in ``parked_after`` consecutive observations costs the path ``parked_weight`` more to enter
(:class:`~mats_ros.core.congestion.ParkedRobots`). ``follower-ct``: the parked keys and
``dynamic_weight``, ``lanes``, ``lookahead`` (int >= 1, default 1), the jam escape
(:mod:`mats_ros.core.escape`: ``escape_after``, int >= 0, default 0 = off; ``escape_radius``
and ``escape_hold``, ints >= 1, default 5 and 8: after ``escape_after`` steps without progress
toward its goal the network points at the least crowded reachable cell nearby instead of the
subgoal) and the ``cost-tracer`` keys ``sample``, ``temperature``, ``weights``, ``runtime``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from ..core.actions import MOVES
from ..core.congestion import ParkedRobots, SeenCounts, remembered_path, subgoal_on_path
from ..core.config import config_from_dict
from ..core.distances import UNREACHABLE, CostToGo
from ..core.escape import StallWatch
from ..core.grid import Cell, GridMap
from ..core.observation import Observation
from ..policy.features import features_from_observations
from .cost_tracer_planner import CostTracerConfig, CostTracerPlanner
from .shared import shared_paths


def _check_weight(label: str, value: Any, key: str = "dynamic_weight") -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < float("inf"):
        raise ValueError(f"{label} config {key!r} must be a number >= 0 (finite), got {value!r}")


def _check_parked(label: str, after: Any, weight: Any) -> None:
    if isinstance(after, bool) or not isinstance(after, int) or after < 0:
        raise ValueError(f"{label} config 'parked_after' must be an integer >= 0, got {after!r}")
    _check_weight(label, weight, "parked_weight")


@dataclass(frozen=True)
class FollowerConfig:
    """Options of the ``follower`` planner (see the module docstring)."""

    dynamic_weight: float = 1.0
    yield_prob: float = 0.5
    lanes: float = 0.0
    parked_after: int = 0
    parked_weight: float = 10.0

    def __post_init__(self) -> None:
        _check_weight("follower", self.dynamic_weight)
        _check_weight("follower", self.lanes, "lanes")
        _check_parked("follower", self.parked_after, self.parked_weight)
        if isinstance(self.yield_prob, bool) or not isinstance(self.yield_prob, (int, float)) \
                or not 0 <= self.yield_prob <= 1:
            raise ValueError(f"follower config 'yield_prob' must be a number in [0, 1], got {self.yield_prob!r}")

    @classmethod
    def from_dict(cls, config: dict[str, Any]) -> "FollowerConfig":
        return config_from_dict(cls, config, "follower")


@dataclass(frozen=True)
class FollowerCTConfig:
    """Options of the ``follower-ct`` planner (see the module docstring)."""

    dynamic_weight: float = 1.0
    lookahead: int = 1
    sample: bool = True
    temperature: float = 1.0
    weights: Optional[str] = None
    runtime: str = "auto"
    lanes: float = 0.0
    escape_after: int = 0
    escape_radius: int = 5
    escape_hold: int = 8
    parked_after: int = 0
    parked_weight: float = 10.0

    def __post_init__(self) -> None:
        _check_weight("follower-ct", self.dynamic_weight)
        _check_weight("follower-ct", self.lanes, "lanes")
        _check_parked("follower-ct", self.parked_after, self.parked_weight)
        if isinstance(self.lookahead, bool) or not isinstance(self.lookahead, int) or self.lookahead < 1:
            raise ValueError(f"follower-ct config 'lookahead' must be an integer >= 1, got {self.lookahead!r}")
        for key, low in (("escape_after", 0), ("escape_radius", 1), ("escape_hold", 1)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"follower-ct config {key!r} must be an integer >= {low}, got {value!r}")
        _ = self.cost_tracer  # the network options are checked by CostTracerConfig

    @property
    def cost_tracer(self) -> CostTracerConfig:
        try:
            return CostTracerConfig(self.sample, self.temperature, self.weights, self.runtime)
        except ValueError as exc:
            raise ValueError(str(exc).replace("cost-tracer config", "follower-ct config")) from None

    @classmethod
    def from_dict(cls, config: dict[str, Any]) -> "FollowerCTConfig":
        return config_from_dict(cls, config, "follower-ct")


class _PathFollowing:
    """The path layer both planners share: memory of seen robots, re-planned path, subgoal."""

    def _init_paths(self, grid: GridMap, dynamic_weight: float, lanes: float = 0.0,
                    parked_after: int = 0, parked_weight: float = 0.0) -> None:
        self.paths = shared_paths(grid, lanes)
        self.seen = SeenCounts(grid.shape)
        self.dynamic_weight = float(dynamic_weight)
        self.parked = ParkedRobots(grid.shape, parked_after) if parked_after else None
        self.parked_weight = float(parked_weight)
        self.last_path: list[Cell] = []

    def _plan(self, observation: Observation) -> list[Cell]:
        """Update the memory with ``observation`` and return the congestion-aware path
        (``[position, ..., goal]``; ``[]`` if the goal cannot be reached)."""
        self.last_path = remembered_path(self.paths, observation, self.seen, self.dynamic_weight,
                                         self.parked, self.parked_weight)
        return self.last_path


class FollowerPlanner(_PathFollowing):
    """The rule follower (see the module docstring). ``act(observation) -> action``."""

    def __init__(self, grid: GridMap, rng: np.random.Generator, config: FollowerConfig = FollowerConfig(),
                 cost_to_go: CostToGo | None = None):
        self.grid = grid
        self.rng = rng
        self.config = config
        self.cost_to_go = cost_to_go or CostToGo(grid)
        self._init_paths(grid, config.dynamic_weight, config.lanes, config.parked_after, config.parked_weight)

    def act(self, observation: Observation) -> int:
        path = self._plan(observation)
        if len(path) < 2:
            return 0
        here = observation.position
        sub = path[1]
        move = _action_to(here, sub)
        others = {p: g for p, g in observation.others}
        if sub not in others or not self._wants(sub, others[sub], here):
            return move
        if self.rng.random() >= self.config.yield_prob:
            return move  # push on: the other robot may be the one that yields
        return self._sidestep(observation, set(others), sub)

    def _wants(self, cell: Cell, goal: Cell, target: Cell) -> bool:
        """Whether a robot on ``cell`` heading for ``goal`` gets closer by moving to ``target``."""
        field = self.cost_to_go.field(goal)
        return int(field[target]) < int(field[cell])

    def _sidestep(self, observation: Observation, occupied: set, avoid: Cell) -> int:
        """The free, not-seen-occupied neighbour (not ``avoid``) with the least static-cost
        distance to the goal, if it is below staying's; ties by ``rng``; else wait."""
        r, c = observation.position
        h = self.paths.heuristic(observation.goal)
        best, best_val = [], float(h[r, c])
        for a in range(1, 5):
            cell = (r + int(MOVES[a, 0]), c + int(MOVES[a, 1]))
            if cell == avoid or cell in occupied or not self.grid.is_free(*cell):
                continue
            v = float(h[cell])
            if v < best_val - 1e-9:
                best, best_val = [a], v
            elif abs(v - best_val) <= 1e-9 and best:
                best.append(a)
        if not best:
            # nothing better than staying: step aside anyway to any free neighbour half the time,
            # so two robots that face each other in a corridor do not both wait forever
            free = [a for a in range(1, 5)
                    if (cell := (r + int(MOVES[a, 0]), c + int(MOVES[a, 1]))) != avoid
                    and cell not in occupied and self.grid.is_free(*cell)]
            if not free or self.rng.random() < 0.5:
                return 0
            return free[int(self.rng.integers(len(free)))]
        return best[int(self.rng.integers(len(best)))] if len(best) > 1 else best[0]


class FollowerCTPlanner(CostTracerPlanner, _PathFollowing):
    """CostTracer acting toward the congestion-aware subgoal. ``act`` and ``act_batch``."""

    def __init__(self, grid: GridMap, rng: np.random.Generator, config: FollowerCTConfig = FollowerCTConfig(),
                 cost_to_go: CostToGo | None = None):
        super().__init__(grid, rng, config.cost_tracer, cost_to_go)
        self.follow_config = config
        self._init_paths(grid, config.dynamic_weight, config.lanes, config.parked_after, config.parked_weight)
        self.escape = (StallWatch(grid, config.escape_after, config.escape_radius, config.escape_hold)
                       if config.escape_after else None)

    def subgoal(self, observation: Observation) -> Cell:
        """Re-plan and return the subgoal: ``lookahead`` cells along the path (the goal if the
        path is shorter; the goal itself if it cannot be reached)."""
        return subgoal_on_path(self._plan(observation), observation.goal, self.follow_config.lookahead)

    def _inputs(self, observation: Observation) -> tuple[Cell, int]:
        """``(subgoal, d_best to pass)``: the ``d_best`` that makes the progress signal measure
        progress toward the far goal while the cost channel is toward the subgoal."""
        d_best_far = self._remember(observation)
        ctx = self._ctx
        sub = self.subgoal(observation)
        pos = np.array([observation.position])
        d_far = int(ctx.distances(pos, np.array([observation.goal]))[0])
        if self.escape is not None:
            sub = self.escape.update(observation, d_far, self.cost_to_go.field(observation.goal)) or sub
        d_sub = int(ctx.distances(pos, np.array([sub]))[0])
        if d_sub >= UNREACHABLE:
            return observation.goal, d_best_far
        return sub, d_sub - (d_far - d_best_far)

    def act(self, observation: Observation) -> int:
        return type(self).act_batch([self], [observation])[0]

    @classmethod
    def act_batch(cls, planners: Sequence["FollowerCTPlanner"], observations: Sequence[Observation],
                  deadline: Optional[float] = None) -> list[int]:
        """What each ``planners[i].act(observations[i])`` returns, with one network call per
        (map, evaluator) group. ``deadline`` is accepted and unused."""
        out = [0] * len(planners)
        inputs = [p._inputs(o) for p, o in zip(planners, observations)]
        groups: dict[tuple[int, int], list[int]] = {}
        for i, p in enumerate(planners):
            groups.setdefault((id(p._ctx), id(p.evaluator)), []).append(i)
        for idx in groups.values():
            p0 = planners[idx[0]]
            obs = [observations[i] for i in idx]
            feats = features_from_observations(p0._ctx, obs, [inputs[i][1] for i in idx],
                                               goals=[inputs[i][0] for i in idx])
            probs, _ = p0.evaluator.evaluate(feats)
            for k, i in enumerate(idx):
                out[i] = planners[i]._choose(probs[k])
        return out



def _action_to(here: Cell, there: Cell) -> int:
    d = (there[0] - here[0], there[1] - here[1])
    for a in range(5):
        if (int(MOVES[a, 0]), int(MOVES[a, 1])) == d:
            return a
    raise ValueError(f"{there} is not a neighbour of {here}")


def make_follower(grid: GridMap, robot: int, config: dict[str, Any], rng: np.random.Generator,
                  cost_to_go: CostToGo | None = None) -> FollowerPlanner:
    return FollowerPlanner(grid, rng, FollowerConfig.from_dict(config), cost_to_go)


def make_follower_ct(grid: GridMap, robot: int, config: dict[str, Any], rng: np.random.Generator,
                     cost_to_go: CostToGo | None = None) -> FollowerCTPlanner:
    return FollowerCTPlanner(grid, rng, FollowerCTConfig.from_dict(config), cost_to_go)


def register_planners(register) -> None:
    register("follower", "congestion-aware A* re-planned every step, a rule follows the next cell "
             "(Follower-style baseline)")(make_follower)
    register("follower-ct", "congestion-aware A* re-planned every step, CostTracer acts toward the next "
             "path cell")(make_follower_ct)
