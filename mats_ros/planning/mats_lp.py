"""The ``mats-lp`` planners: one robot's IMDP + multi-agent neural MCTS, observation -> move.

Registered names:
- ``mats-lp``: the paper's planner (CostTracer priors and values, ``K = 3``, 250 expansions),
  with one addition to its move rule, cycle breaking (``cycle_breaking = 8``; ``0`` is the
  paper's rule): a robot whose observation recurs draws its move from its root visits.
- ``mats-lp-random-policy``: ablation, uniform priors, random moves for the non-branching
  robots and random-rollout values instead of the network.
- ``mats-lp-no-proximal``: ablation, ``K = 1`` (only the planning robot branches).
- ``mats-lp-congestion``: not in the paper, ``guidance = "congestion"``: the planning robot's
  IMDP target is the cell ``lookahead`` (3) ahead on a congestion-aware path it re-plans every
  step from its own memory of seen robots (Follower's path layer, :mod:`mats_ros.core.congestion`),
  and its IMDP holds the robots within ``imdp_radius = 3`` BFS steps (the paper's 5 does not fit
  the decision budget at 192 robots and delivers no more: docs/BENCHMARKS.md).
- ``mats-lp-lanes``: ``mats-lp-congestion`` plus one-way lanes (``lanes = 2``): its path pays 2
  more per move against the street pattern every robot derives from the map
  (:func:`~mats_ros.core.congestion.against_lane`), so robots in neighbouring aisles flow in
  opposite directions instead of meeting head-on. Built for warehouses (open, multi-lane);
  docs/BENCHMARKS.md ("One-way lanes") has where it wins.

Config keys (CLI ``--planner-config`` / ROS parameters): every :class:`MatsLpConfig` field
(``expansions``, ``time_budget_ms``, ``planning_agents``, ``c_puct``, ...), plus ``weights``
(a CostTracer checkpoint to load instead of the shipped one). ``obs_radius`` defaults to the
weights' recorded window (``(m - 1) / 2``: 5 for the shipped 11 x 11); one that does not fit
them is refused when the planner is built, naming both. Strings are parsed
(``"250"``, ``"0.6"``, ``"true"``, ``"none"``), so CLI values can be passed as they come.

Memory: the planner keeps its own ``d_best`` (the smallest distance to the current goal since it
was assigned), reset when ``observation.goal_index`` changes, and for cycle breaking its last
``cycle_breaking`` observations (own cell and goal, the seen robots' cells and goals,
``d_best``); with ``guidance = "congestion"`` also its counts of robots seen per cell since its
goal was assigned (:class:`~mats_ros.core.congestion.SeenCounts`), with ``escape_after > 0`` its
steps without progress and escape cell (:class:`~mats_ros.core.escape.StallWatch`), and with
``parked_after > 0`` how long it has seen each cell occupied
(:class:`~mats_ros.core.congestion.ParkedRobots`). Nothing else reaches the next decision
(``last_result`` and ``last_model`` keep the last one for inspection and distillation).
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any, Optional, Sequence

import numpy as np

from ..core.actions import NUM_ACTIONS
from ..core.config import config_from_dict
from ..core.distances import CostToGo
from ..core.grid import Cell, GridMap
from ..core.observation import Observation
from ..core.congestion import ParkedRobots, SeenCounts, remembered_path, subgoal_on_path
from ..core.escape import StallWatch
from .imdp import Imdp, MapContext, imdp_robots
from .mcts import Evaluator, MatsLpConfig, SearchResult, SituationCache, run_lockstep, search, search_coroutine
from .shared import map_memo, shared_evaluator, shared_paths


def shared_contexts(grid: GridMap, cost_to_go: CostToGo | None, obs_radius: int) -> tuple[MapContext, dict]:
    """``(MapContext, fleet caches)`` for ``grid``, shared through ``cost_to_go`` when given
    (:func:`.shared.map_memo`). The fleet caches map an evaluator's ``id`` to its situation
    cache (``cache="fleet"``)."""
    if cost_to_go is None:
        return MapContext(grid, CostToGo(grid), obs_radius), {}
    return map_memo(cost_to_go, ("imdp", obs_radius), lambda: (MapContext(grid, cost_to_go, obs_radius), {}))


def default_evaluator(weights: Optional[str] = None) -> Evaluator:
    """The shipped CostTracer evaluator (or the checkpoint ``weights``), loaded once per process."""
    return shared_evaluator(weights)


class MatsLpPlanner:
    """One robot's MATS-LP planner (see the module docstring).

    Args:
        grid: the static map.
        robot: this robot's id (only for logs).
        config: :class:`MatsLpConfig`.
        rng: this robot's generator (used by the random-policy ablation).
        cost_to_go: a shared :class:`CostToGo` (shares precomputation between planners).
        evaluator: ``features [B,2,m,m] -> (probs [B,5], values [B])``; default: the shipped
            CostTracer (not loaded for ``policy="random"``).
    """

    def __init__(self, grid: GridMap, robot: int, config: MatsLpConfig, rng: np.random.Generator,
                 cost_to_go: CostToGo | None = None, evaluator: Evaluator | None = None,
                 weights: Optional[str] = None):
        self.grid = grid
        self.robot = robot
        self.config = config
        self.rng = rng
        if evaluator is None and config.policy == "cost-tracer":
            evaluator = default_evaluator(weights)
        window = getattr(evaluator, "m", None)  # the weights' window, when the evaluator records one
        if window is not None and window != 2 * config.obs_radius + 1:
            raise ValueError(f"mats-lp: obs_radius {config.obs_radius} (window {2 * config.obs_radius + 1}x"
                             f"{2 * config.obs_radius + 1}) does not fit the weights' {window}x{window} window "
                             f"(obs_radius {(window - 1) // 2}; {getattr(evaluator, 'path', 'evaluator')})")
        self.evaluator = evaluator
        self.map_ctx, fleet = shared_contexts(grid, cost_to_go, config.obs_radius)
        if config.cache == "fleet":
            # keep the evaluator alive with its cache so its id is never reused
            self._cache = fleet.setdefault(id(evaluator), (SituationCache(), evaluator))[0]
        elif config.cache == "robot":
            self._cache = SituationCache()
        else:
            self._cache = None
        self._goal_index: Optional[int] = None
        self._goal = None
        self.d_best: Optional[int] = None
        self.last_result: Optional[SearchResult] = None
        #: the IMDP of the last decision (its root is what the search started from)
        self.last_model: Optional[Imdp] = None
        self._recent: deque = deque(maxlen=max(config.cycle_breaking, 1))  # observations, for cycle_breaking
        self.cycles_broken = 0  # moves sampled because the observation recurred
        if config.guidance == "congestion":
            self.paths = shared_paths(grid, config.lanes)
            self.seen = SeenCounts(grid.shape)
        self.escape = (StallWatch(grid, config.escape_after, config.escape_radius, config.escape_hold)
                       if config.escape_after and config.guidance == "congestion" else None)
        self.parked = (ParkedRobots(grid.shape, config.parked_after)
                       if config.parked_after and config.guidance == "congestion" else None)
        #: the congestion-aware path of the last decision (``guidance="congestion"``), else []
        self.last_path: list[Cell] = []
        #: the planning robot's IMDP target of the last decision (its goal without guidance)
        self.last_subgoal: Optional[Cell] = None

    @property
    def obs_radius(self) -> int:
        """The observation radius this planner reads (its config's, checked against the weights)."""
        return self.config.obs_radius

    def _model(self, observation: Observation) -> Imdp:
        if observation.obs_radius != self.config.obs_radius:
            raise ValueError(f"observation obs_radius {observation.obs_radius} != config obs_radius "
                             f"{self.config.obs_radius}")
        d_now = self.map_ctx.cost_to_go.distance(observation.position, observation.goal)
        if observation.goal_index != self._goal_index or observation.goal != self._goal or self.d_best is None:
            self._goal_index, self._goal, self.d_best = observation.goal_index, observation.goal, d_now
        self.d_best = min(self.d_best, d_now)
        c = self.config
        if c.guidance == "shortest":
            self.last_subgoal = observation.goal
            model = Imdp.from_observation(self.map_ctx, observation, self.d_best, c.imdp_radius, c.reward, c.on_goal)
        else:
            robots = imdp_robots(self.map_ctx, observation, c.imdp_radius)
            model = Imdp(self.map_ctx, robots, self.d_best, c.reward, c.on_goal,
                         self._subgoals(observation, robots, d_now), c.progress)
        self.last_model = model
        return model

    def _subgoals(self, observation: Observation, robots: list[tuple[Cell, Cell]],
                  d_now: int) -> list[Optional[Cell]]:
        """Per IMDP robot its guided target (``guidance="congestion"``): for this robot the cell
        ``lookahead`` along its re-planned congestion-aware path (its memory updated with
        ``observation`` first) or, when the jam escape fires (``d_now``: its distance to its goal in
        moves), the escape cell; for the others by ``guide_others`` (``None``: its goal)."""
        c = self.config
        path = remembered_path(self.paths, observation, self.seen, c.dynamic_weight, self.parked, c.parked_weight)
        self.last_path = path
        own = subgoal_on_path(path, observation.goal, c.lookahead)
        if self.escape is not None:
            own = self.escape.update(observation, d_now, self.map_ctx.cost_to_go.field(observation.goal)) or own
        self.last_subgoal = own
        subgoals: list[Optional[Cell]] = [own]
        for cell, goal in robots[1:]:
            subgoals.append(self.paths.static_step_ahead(cell, goal, c.lookahead)
                            if c.guide_others == "static" else None)
        return subgoals

    def _decision_cache(self) -> Optional[SituationCache]:
        if self._cache is not None and len(self._cache) > self.config.cache_entries:
            self._cache.clear()
        return self._cache

    def decide(self, observation: Observation) -> SearchResult:
        """The full search result for this observation (``act`` returns its ``action``)."""
        result = search(None, self._model(observation), self.evaluator, self.config, self.rng,
                        self._decision_cache())
        self.last_result = result
        return result

    def act(self, observation: Observation) -> int:
        return self._move(observation, self.decide(observation), self.config.time_budget_ms is not None)

    def _move(self, observation: Observation, result: SearchResult, timed: bool) -> int:
        """The paper's move (``result.action``), unless the search was too small to rank moves
        (``prior_below``; ``timed``: it ran under a clock) or ``cycle_breaking`` is on and this
        observation recurs: then a draw from the root visits of this robot's actions."""
        if result.expansions < self.config.prior_threshold(timed):
            return self._prior_move(result)
        if not self.config.cycle_breaking:
            return result.action
        key = (observation.position, observation.goal, observation.others, self.d_best)
        recurs = key in self._recent
        self._recent.append(key)
        if not recurs:
            return result.action
        visits = np.bincount(result.joint_actions[:, 0], weights=result.visit_counts, minlength=NUM_ACTIONS)
        self.cycles_broken += 1
        return int(self.rng.choice(NUM_ACTIONS, p=visits / visits.sum()))

    def _prior_move(self, result: SearchResult) -> int:
        """A draw from the network's policy for this robot: the root prior, unmixed from its
        uniform part and summed over the other branching robots' actions."""
        e = self.config.root_exploration
        n = len(result.prior)
        joint = np.clip((result.prior - e / n) / (1.0 - e), 0.0, None) if e < 1 else np.ones(n)
        own = np.bincount(result.joint_actions[:, 0], weights=joint, minlength=NUM_ACTIONS)
        if own.sum() <= 0:
            return result.action
        return int(self.rng.choice(NUM_ACTIONS, p=own / own.sum()))

    @classmethod
    def act_batch(cls, planners: Sequence["MatsLpPlanner"], observations: Sequence[Observation],
                  deadline: Optional[float] = None) -> list[int]:
        """All robots' moves, their trees advanced in lockstep with one evaluator call per round.

        Decides exactly as ``act`` for a row-wise deterministic evaluator, without a time budget
        (the numpy runtime is one up to float rounding: BLAS may sum a row in another order for
        another batch size, which changes a decision only where two children tie that closely). Anytime mode: when every planner has the same ``time_budget_ms``, the ``n``
        trees share ``n * time_budget_ms`` of wall time, the time ``n`` one-by-one searches
        would take, and all stop at that instant (so the budget is per robot-step on average,
        and the batched network calls buy more expansions than ``n`` separate searches).
        ``deadline`` (a ``time.perf_counter()`` instant, e.g. from the world's step deadline)
        stops every tree then at the latest; ``expansions`` stays the cap. Planners with
        different budgets, evaluators or maps decide one by one, sharing what is left.
        """
        first = planners[0] if planners else None
        same = first is not None and all(
            p.evaluator is first.evaluator and p.map_ctx is first.map_ctx for p in planners)
        budgets = {p.config.time_budget_ms for p in planners}
        if not same or len(budgets) > 1:
            return cls._one_by_one(planners, observations, deadline)
        budget = budgets.pop()
        end = None if budget is None else time.perf_counter() + len(planners) * budget / 1000.0
        if deadline is not None:
            end = deadline if end is None else min(end, deadline)
        gens = [search_coroutine(p._model(o), p.config, p.rng, None, p._decision_cache(), end)
                for p, o in zip(planners, observations)]
        results = run_lockstep(gens, first.evaluator, first.map_ctx)
        for p, r in zip(planners, results):
            p.last_result = r
        return [p._move(o, r, end is not None) for p, o, r in zip(planners, observations, results)]

    @staticmethod
    def _one_by_one(planners: Sequence["MatsLpPlanner"], observations: Sequence[Observation],
                    deadline: Optional[float]) -> list[int]:
        if deadline is None:
            return [p.act(o) for p, o in zip(planners, observations)]
        moves = []
        for k, (p, o) in enumerate(zip(planners, observations)):
            now = time.perf_counter()
            share = now + max(0.0, deadline - now) / (len(planners) - k)
            gen = search_coroutine(p._model(o), p.config, p.rng, None, p._decision_cache(), share)
            p.last_result = run_lockstep([gen], p.evaluator, p.map_ctx)[0]
            moves.append(p._move(o, p.last_result, True))
        return moves


# ----------------------------------------------------------------------------- config parsing

def config_from_options(options: dict[str, Any], base: MatsLpConfig = MatsLpConfig()) -> MatsLpConfig:
    """A :class:`MatsLpConfig` from ``base`` and option overrides (strings are parsed;
    :func:`~mats_ros.core.config.config_from_dict`)."""
    return config_from_dict(MatsLpConfig, options, "mats-lp", base, extra=("weights",))


_VARIANTS = {
    "mats-lp": ({}, "MATS-LP: IMDP + multi-agent neural MCTS guided by CostTracer (paper defaults)"),
    "mats-lp-random-policy": ({"policy": "random"},
                              "MATS-LP ablation: uniform priors and random-rollout values instead of CostTracer"),
    "mats-lp-no-proximal": ({"planning_agents": 1}, "MATS-LP ablation: only the planning robot branches (K = 1)"),
    "mats-lp-congestion": ({"guidance": "congestion", "imdp_radius": 3},
                           "MATS-LP steered toward a subgoal on a congestion-aware path re-planned every step "
                           "from the robot's own sightings (Follower's path layer); IMDP radius 3"),
    "mats-lp-lanes": ({"guidance": "congestion", "imdp_radius": 3, "lanes": 2.0},
                      "mats-lp-congestion whose path also pays 2 per move against the map's one-way lanes "
                      "(even rows east, odd rows west, even columns south, odd columns north): for warehouses"),
}


def _factory(variant: dict[str, Any]):
    def make(grid: GridMap, robot: int, config: dict[str, Any], rng: np.random.Generator,
             cost_to_go: CostToGo | None = None) -> MatsLpPlanner:
        options = dict(config)
        weights = options.pop("weights", None)
        cfg = config_from_options({**variant, **options})
        if "obs_radius" not in options and cfg.policy == "cost-tracer":
            # the radius the weights were trained for (their recorded window), unless set
            window = default_evaluator(weights).m
            cfg = config_from_options({"obs_radius": (window - 1) // 2}, cfg)
        return MatsLpPlanner(grid, robot, cfg, rng, cost_to_go, weights=weights)
    return make


def register_planners(register) -> None:
    for name, (variant, description) in _VARIANTS.items():
        register(name, description)(_factory(variant))
