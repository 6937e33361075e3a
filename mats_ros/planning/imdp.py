"""The intrinsic MDP (IMDP) one robot builds from its own observation.

What the planning robot knows: the static map, its own cell, goal and best distance so far, and
the cells and *current* goals of the robots in its field of view (no ids, no future goals).
The IMDP holds the planning robot plus the robots it sees that are reachable within
``imdp_radius`` BFS steps (5 in the paper), sorted by that distance (ties: row-major order of
the observation), the planning robot first. Every other cell of the map is empty. Steps follow
the world's rules (:mod:`mats_ros.planning.fast_rules`, which falls back on
:func:`mats_ros.core.rules.resolve_moves`).

Reward (CostTracer's): a robot earns ``reward`` when it reaches a cell strictly closer to its
goal than its best distance so far (which then improves); the joint reward of a step is the sum
over robots divided by the number of IMDP robots. Robots other than the planner start with
``d_best`` = their current distance (their history is not observable).

Strict partial observability: when a simulated robot reaches its goal, its next goal is
unknown. With ``on_goal="freeze"`` (the default) it earns the reward, then waits on its goal for
the rest of the simulation and keeps, as its value, the one it had in the state before (its
estimate of what is left to earn once it gets a new goal); the network is not asked about it
again. With ``on_goal="continue"`` it keeps its old goal and goes on being simulated by the
policy (it can earn nothing more: ``d_best`` is 0).

States are small tuples of flat cell ids on the map padded by ``R`` blocked cells
(``id = (row + R) * (W + 2R) + col + R``), cheap to hash and copy.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple, Sequence

import numpy as np

from ..core.actions import MOVES, NUM_ACTIONS
from ..core.distances import UNREACHABLE, CostToGo
from ..core.grid import Cell, GridMap
from ..core.observation import Observation
from .fast_rules import resolve_few

ON_GOAL_CHOICES = ("freeze", "continue")

#: A robot's local situation, everything its CostTracer features depend on:
#: ``(centre_row, centre_col, goal_row, goal_col, d_best, occupied)`` where ``occupied`` is the
#: tuple of ``(row, col)`` of every IMDP robot in its window, itself included.
Situation = tuple


class ImdpState(NamedTuple):
    """One IMDP state. All tuples have one entry per IMDP robot (planning robot first)."""

    cells: tuple[int, ...]      # flat padded cell ids
    d_best: tuple[int, ...]     # best distance to the goal so far
    frozen: tuple[bool, ...]    # reached its goal inside the IMDP (on_goal="freeze")


class MapContext:
    """What every IMDP of one map shares: padded obstacles, padded distance fields, action sets.

    Args:
        grid: the static map ``[H, W]``.
        cost_to_go: shared BFS fields (one is built if omitted).
        obs_radius: ``R``, the padding (the field of view is ``2R+1`` a side).
    """

    def __init__(self, grid: GridMap, cost_to_go: CostToGo | None = None, obs_radius: int = 5):
        self.grid = grid
        self.cost_to_go = cost_to_go or CostToGo(grid)
        self.radius = r = int(obs_radius)
        h, w = grid.shape
        self.wp = w + 2 * r
        blocked = np.ones((h + 2 * r, w + 2 * r), dtype=bool)
        blocked[r:r + h, r:r + w] = grid.obstacles
        self.blocked = blocked.ravel().tolist()
        self.delta = (0, -self.wp, self.wp, -1, 1)
        self._fields: dict[int, list[int]] = {}
        self._allowed: dict[int, tuple[int, ...]] = {}
        self._joint: dict[tuple, np.ndarray] = {}

    def flat(self, cell: Cell) -> int:
        return (int(cell[0]) + self.radius) * self.wp + int(cell[1]) + self.radius

    def rc(self, flat: int) -> Cell:
        r, c = divmod(flat, self.wp)
        return r - self.radius, c - self.radius

    def padded_field(self, goal: Cell) -> list[int]:
        """Distances to ``goal`` of every padded cell, as a flat list (UNREACHABLE off the map)."""
        key = self.flat(goal)
        f = self._fields.get(key)
        if f is None:
            r = self.radius
            f = np.pad(self.cost_to_go.field(goal), r, constant_values=UNREACHABLE).ravel().tolist()
            self._fields[key] = f
        return f

    def allowed(self, cell: int) -> tuple[int, ...]:
        """Actions from flat cell ``cell`` that do not run into an obstacle (wait included)."""
        a = self._allowed.get(cell)
        if a is None:
            a = tuple(k for k in range(NUM_ACTIONS) if k == 0 or not self.blocked[cell + self.delta[k]])
            self._allowed[cell] = a
        return a

    def joint_table(self, action_sets: tuple[tuple[int, ...], ...]) -> np.ndarray:
        """``int64 [prod(len), len(action_sets)]``: the cartesian product, first robot major."""
        t = self._joint.get(action_sets)
        if t is None:
            t = np.array(list(itertools.product(*action_sets)), dtype=np.int64).reshape(-1, len(action_sets))
            t.setflags(write=False)
            self._joint[action_sets] = t
        return t


def imdp_robots(ctx: MapContext, observation: Observation, imdp_radius: int) -> list[tuple[Cell, Cell]]:
    """``[(cell, goal), ...]`` of the IMDP robots: the planner, then the others within
    ``imdp_radius`` BFS steps sorted by that distance (stable: observation order on ties)."""
    from_me = ctx.cost_to_go.field(observation.position)  # symmetric graph: distance from me
    near = []
    for k, (p, g) in enumerate(observation.others):
        d = int(from_me[p[0], p[1]])
        if d <= imdp_radius:
            near.append((d, k, p, g))
    near.sort()
    return [(observation.position, observation.goal)] + [(p, g) for _, _, p, g in near]


class Imdp:
    """The IMDP of one robot at one step (see the module docstring).

    Args:
        ctx: the map's :class:`MapContext`.
        robots: ``[(cell, goal), ...]``, planning robot first (see :func:`imdp_robots`).
        d_best_self: the planning robot's best distance to its goal so far.
        reward: ``r``, per robot that gets strictly closer than its best.
        on_goal: ``"freeze"`` or ``"continue"`` (module docstring).
    """

    def __init__(self, ctx: MapContext, robots: Sequence[tuple[Cell, Cell]], d_best_self: int,
                 reward: float = 0.1, on_goal: str = "freeze"):
        if on_goal not in ON_GOAL_CHOICES:
            raise ValueError(f"on_goal must be one of {ON_GOAL_CHOICES}, got {on_goal!r}")
        self.ctx = ctx
        self.n = len(robots)
        self.goals = tuple((int(g[0]), int(g[1])) for _, g in robots)
        self.goal_flat = tuple(ctx.flat(g) for g in self.goals)
        self.dist = [ctx.padded_field(g) for g in self.goals]
        cells = tuple(ctx.flat(p) for p, _ in robots)
        d_now = [self.dist[u][cells[u]] for u in range(self.n)]
        d_best = [min(int(d_best_self), d_now[0])] + d_now[1:]
        self.reward_share = float(reward) / self.n
        self.freeze = on_goal == "freeze"
        self.root = ImdpState(cells, tuple(d_best), (False,) * self.n)

    @classmethod
    def from_observation(cls, ctx: MapContext, observation: Observation, d_best_self: int,
                         imdp_radius: int = 5, reward: float = 0.1, on_goal: str = "freeze") -> "Imdp":
        return cls(ctx, imdp_robots(ctx, observation, imdp_radius), d_best_self, reward, on_goal)

    # ------------------------------------------------------------------ dynamics

    def step(self, state: ImdpState, actions: Sequence[int]) -> tuple[ImdpState, float, tuple[int, ...]]:
        """Apply a joint action (one per robot; frozen robots' entries are ignored).

        Returns ``(next_state, joint_reward, newly_frozen robot indices)``.
        """
        ctx = self.ctx
        frozen = state.frozen
        acts = [0 if f else a for a, f in zip(actions, frozen)]
        done = resolve_few(ctx.blocked, ctx.wp, state.cells, acts)
        delta = ctx.delta
        cells = tuple(c + delta[a] for c, a in zip(state.cells, done))
        d_best = list(state.d_best)
        gained = 0
        newly = ()
        for u in range(self.n):
            if frozen[u]:
                continue
            d = self.dist[u][cells[u]]
            if d < d_best[u]:
                gained += 1
                d_best[u] = d
                if d == 0 and self.freeze:
                    newly += (u,)
        if newly:
            fz = list(frozen)
            for u in newly:
                fz[u] = True
            frozen = tuple(fz)
        return ImdpState(cells, tuple(d_best), frozen), gained * self.reward_share, newly

    def allowed(self, state: ImdpState, u: int) -> tuple[int, ...]:
        """Robot ``u``'s non-blocked actions in ``state`` (only wait when frozen)."""
        return (0,) if state.frozen[u] else self.ctx.allowed(state.cells[u])

    # ------------------------------------------------------------------ what the policy sees

    def situations(self, state: ImdpState, robots: Sequence[int]) -> list[Situation]:
        """The local :data:`Situation` of each robot in ``robots`` (hashable: the cache key)."""
        ctx = self.ctx
        wp, rad = ctx.wp, ctx.radius
        rcs = [divmod(c, wp) for c in state.cells]
        out = []
        for u in robots:
            r0, c0 = rcs[u]
            occ = tuple(sorted((r - rad, c - rad) for r, c in rcs if -rad <= r - r0 <= rad and -rad <= c - c0 <= rad))
            d_now = self.dist[u][state.cells[u]]
            # the features see d_best only through min(d_now - d_best + 1, 64)
            d_best = max(state.d_best[u], d_now - 63)
            g = self.goals[u]
            out.append((r0 - rad, c0 - rad, g[0], g[1], d_best, occ))
        return out

    # ------------------------------------------------------------------ rollouts (random-policy ablation)

    def rollout_value(self, state: ImdpState, rng: np.random.Generator, depth: int, gamma: float) -> float:
        """Discounted joint reward of ``depth`` steps of uniformly random moves of every robot."""
        total, disc = 0.0, 1.0
        choices = rng.integers(0, NUM_ACTIONS, size=(depth, self.n)).tolist()
        for t in range(depth):
            state, r, _ = self.step(state, choices[t])
            total += disc * r
            disc *= gamma
        return total


def situation_features(feature_ctx, situations: Sequence[Situation]) -> np.ndarray:
    """``float32 [B, 2, m, m]`` CostTracer features of ``B`` situations (one batched call of
    :func:`mats_ros.policy.features.features_batch`, the policy's own feature code)."""
    from ..policy.features import features_batch

    b = len(situations)
    centres = np.array([s[0:2] for s in situations], dtype=np.int64).reshape(b, 2)
    goals = np.array([s[2:4] for s in situations], dtype=np.int64).reshape(b, 2)
    d_best = np.array([s[4] for s in situations], dtype=np.int64)
    cells, state = [], []
    for i, s in enumerate(situations):
        cells.extend(s[5])
        state.extend([i] * len(s[5]))
    occ = feature_ctx.occupancy(np.array(cells, dtype=np.int64).reshape(-1, 2), np.array(state, dtype=np.int64), b)
    return features_batch(feature_ctx, centres, goals, d_best, occ, np.arange(b))


__all__ = ["ImdpState", "MapContext", "Imdp", "imdp_robots", "situation_features", "Situation", "MOVES"]
