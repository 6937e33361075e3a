"""The intrinsic MDP (IMDP) one robot builds from its own observation.

What the planning robot knows: the static map, its own cell, goal and best distance so far, and
the cells and *current* goals of the robots in its field of view (no ids, no future goals).
The IMDP holds the planning robot plus the robots it sees that are reachable within
``imdp_radius`` BFS steps (5 in the paper), sorted by that distance (ties: row-major order of
the observation), the planning robot first. Every other cell of the map is empty. Steps follow
the world's rules (:func:`mats_ros.planning.fast_rules.step_cells`, which falls back on
:func:`mats_ros.core.rules.resolve_moves`).

Reward (CostTracer's): a robot earns ``reward`` when it reaches a cell strictly closer to its
goal than its best distance so far (which then improves); the joint reward of a step is the sum
over robots divided by the number of IMDP robots. Robots other than the planner start with
``d_best`` = their current distance (their history is not observable).

Strict partial observability: when a simulated robot reaches its goal, its next goal is
unknown. It earns the reward, and the search (:mod:`.mcts`) pays at once, as its final value,
the value it had in the state before (its estimate of what is left to earn once it gets a new
goal); the network is not asked about it again. Then, by ``on_goal``:

- ``"vanish"`` (default): it leaves the IMDP; its cell is free for the others. In the world it
  gets a new goal and moves on, to where the planner cannot know.
- ``"freeze"``: it waits on its goal for the rest of the simulation (an obstacle for the
  others). Measured worse: a robot next to its goal may then wait so as not to block others.
- ``"continue"``: it keeps its old goal and goes on being simulated by the policy (it earns
  nothing more: ``d_best`` is 0); the network is asked about it as about anyone.

Guidance (optional, :class:`Imdp` ``subgoals``): a robot may be steered toward a *subgoal* (a
cell on a congestion-aware path, :mod:`mats_ros.core.congestion`) instead of its goal. Its cost channel then
points at the subgoal; by ``progress`` either its reward and ``d_best`` are measured on the
subgoal distance too (``"subgoal"``: reaching a subgoal that is not its goal does not take it
out of play, it just earns no more) or stay on its goal distance (``"goal"``). The centre cell's
progress signal keeps measuring how long the robot has made no progress toward its goal: its
key's ``d_best'`` is shifted so that ``d_now' - d_best'`` = ``d_now - d_best`` (+ the planner's
own stagnation toward its goal at the root, with ``"subgoal"``). Without subgoals every number
is the paper's.

States are small tuples of flat cell ids on the map padded by ``R`` blocked cells
(``id = (row + R) * (W + 2R) + col + R``), cheap to hash and copy.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple, Sequence

import numpy as np

from ..core.actions import NUM_ACTIONS, flat_offsets
from ..core.distances import UNREACHABLE, CostToGo
from ..core.grid import Cell, GridMap
from ..core.observation import DEFAULT_OBS_RADIUS, Observation
from ..policy.features import DEFAULT_NORMALISATION, check_normalisation, cost_channel, progress_signal
from .fast_rules import step_cells

ON_GOAL_CHOICES = ("vanish", "freeze", "continue")
#: what a guided robot's reward measures (see the module docstring)
PROGRESS_CHOICES = ("subgoal", "goal")

#: A robot's local situation, everything its CostTracer features depend on:
#: ``(centre_row, centre_col, goal_row, goal_col, d_best, occupied)`` where ``occupied`` is the
#: tuple of ``(row, col)`` of every IMDP robot in its window, itself included.
Situation = tuple


class ImdpState(NamedTuple):
    """One IMDP state. All tuples have one entry per IMDP robot (planning robot first)."""

    cells: tuple[int, ...]      # flat padded cell ids
    d_best: tuple[int, ...]     # best distance to the goal so far
    frozen: tuple[bool, ...]    # reached its goal inside the IMDP ("vanish"/"freeze": out of play)


class MapContext:
    """What every IMDP of one map shares: padded obstacles, padded distance fields, action sets.

    Args:
        grid: the static map ``[H, W]``.
        cost_to_go: shared BFS fields (one is built if omitted).
        obs_radius: ``R``, the padding (the field of view is ``2R+1`` a side).
    """

    def __init__(self, grid: GridMap, cost_to_go: CostToGo | None = None, obs_radius: int = DEFAULT_OBS_RADIUS):
        self.grid = grid
        self.cost_to_go = cost_to_go or CostToGo(grid)
        self.radius = r = int(obs_radius)
        h, w = grid.shape
        self.wp = w + 2 * r
        blocked = np.ones((h + 2 * r, w + 2 * r), dtype=bool)
        blocked[r:r + h, r:r + w] = grid.obstacles
        # Long-lived tables are tuples and bytes: the cyclic garbage collector stops looking at
        # a tuple of ints after its first pass, but walks every list (a field has one entry per
        # cell, and the fields of every goal met stay) at each full collection.
        self.blocked = tuple(blocked.ravel().tolist())
        self.delta = flat_offsets(self.wp)
        self._fields: dict[int, tuple[int, ...]] = {}
        self._allowed: dict[int, tuple[int, ...]] = {}
        self._joint: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        #: flat-id differences of the cells inside a robot's window
        offsets = [dr * self.wp + dc for dr in range(-r, r + 1) for dc in range(-r, r + 1)]  # row-major
        #: ``in_window[v - c + window_origin]`` is 1 when flat cell ``v`` lies in the window around
        #: ``c`` (any two padded cells: the table spans every difference of flat ids)
        self.window_origin = len(self.blocked)
        near = bytearray(2 * self.window_origin + 1)
        for o in offsets:
            near[o + self.window_origin] = 1
        self.in_window = bytes(near)
        self._window_flat = np.array(offsets, dtype=np.int64)
        #: window column of a flat-id offset ``o`` at ``o + _offset_span`` (-1 outside the window)
        self._offset_span = r * self.wp + r
        self._column_of_offset = np.full(2 * self._offset_span + 1, -1, dtype=np.int64)
        self._column_of_offset[np.array(offsets) + self._offset_span] = np.arange(len(offsets))
        self._slot_of = np.full(len(self.blocked), -1, dtype=np.int64)  # goal flat id -> bank row
        self._bank = np.empty((0, (h + 2 * r) * self.wp), dtype=np.int32)
        self._bank_used = 0

    def flat(self, cell: Cell) -> int:
        return (int(cell[0]) + self.radius) * self.wp + int(cell[1]) + self.radius

    def rc(self, flat: int) -> Cell:
        r, c = divmod(flat, self.wp)
        return r - self.radius, c - self.radius

    def padded_field(self, goal: Cell) -> tuple[int, ...]:
        """Distances to ``goal`` of every padded cell, flat (UNREACHABLE off the map)."""
        key = self.flat(goal)
        f = self._fields.get(key)
        if f is None:
            self._add_field(key, goal)
            f = self._fields[key]
        return f

    def _add_field(self, key: int, goal: Cell) -> None:
        row = np.pad(self.cost_to_go.field(goal), self.radius, constant_values=UNREACHABLE).ravel()
        if self._bank_used == len(self._bank):
            grown = np.empty((max(16, 2 * len(self._bank)), len(row)), dtype=np.int32)
            grown[:self._bank_used] = self._bank[:self._bank_used]
            self._bank = grown
        self._bank[self._bank_used] = row
        self._slot_of[key] = self._bank_used
        self._bank_used += 1
        self._fields[key] = tuple(row.tolist())

    def features(self, keys: Sequence[tuple], normalisation: str = DEFAULT_NORMALISATION) -> np.ndarray:
        """``float32 [B, 2, m, m]`` CostTracer features of situation keys (see
        :meth:`Imdp.situation_keys`); the same numbers as :func:`mats_ros.policy.features.features_batch`
        with the same ``normalisation`` (``"window"`` or ``"centre"``; a test holds them equal),
        computed on flat ids without building occupancy maps."""
        check_normalisation(normalisation)
        b = len(keys)
        m = 2 * self.radius + 1
        out = np.zeros((b, 2, m * m), dtype=np.float32)
        if b == 0:
            return out.reshape(b, 2, m, m)
        # every key's ints in one array: goal, cell, d_best, then the occupied cells
        counts = np.fromiter(map(len, keys), dtype=np.int64, count=b)
        ints = np.fromiter(itertools.chain.from_iterable(keys), dtype=np.int64, count=int(counts.sum()))
        starts = np.cumsum(counts) - counts
        slots = self._slot_of[ints[starts]]
        cells = ints[starts + 1]
        d_best = ints[starts + 2]
        d = self._bank[slots[:, None], cells[:, None] + self._window_flat[None, :]]  # int32 [B, m*m]
        centre = (m * m) // 2
        d_now = d[:, centre]
        cost = cost_channel(d, d_now, self.radius, normalisation)
        cost[:, centre] = progress_signal(d_now, d_best)
        out[:, 1] = cost
        owner = np.repeat(np.arange(b), counts)
        is_occupied = np.arange(len(ints)) - starts[owner] >= 3
        rows = owner[is_occupied]
        cols = self._column_of_offset[ints[is_occupied] - cells[rows] + self._offset_span]
        flat = out.reshape(b, 2 * m * m)  # channel 0 = the first m*m entries of a row
        flat[rows, cols] = 1.0
        return out.reshape(b, 2, m, m)

    def allowed(self, cell: int) -> tuple[int, ...]:
        """Actions from flat cell ``cell`` that do not run into an obstacle (wait included)."""
        a = self._allowed.get(cell)
        if a is None:
            a = tuple(k for k in range(NUM_ACTIONS) if k == 0 or not self.blocked[cell + self.delta[k]])
            self._allowed[cell] = a
        return a

    def joint_index(self, action_sets: tuple[tuple[int, ...], ...]) -> tuple[np.ndarray, np.ndarray]:
        """``(table, flat)``: ``table int64 [prod(len), len(action_sets)]`` is the cartesian
        product of the action sets, first robot major; ``flat int64 [rows]`` numbers each joint
        action ``(a_0, ..., a_{k-1})`` as ``sum a_u * 5**(k-1-u)``, its index in the flattened
        outer product of ``k`` per-robot vectors of length 5."""
        got = self._joint.get(action_sets)
        if got is None:
            k = len(action_sets)
            t = np.array(list(itertools.product(*action_sets)), dtype=np.int64).reshape(-1, k)
            flat = t @ (NUM_ACTIONS ** np.arange(k - 1, -1, -1, dtype=np.int64))
            t.setflags(write=False)
            flat.setflags(write=False)
            got = self._joint[action_sets] = (t, flat)
        return got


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
        on_goal: ``"vanish"``, ``"freeze"`` or ``"continue"`` (module docstring).
        subgoals: optional, per robot (IMDP order) the cell its features point at instead of its
            goal, or ``None`` (its goal); a subgoal equal to the goal counts as ``None``.
        progress: with subgoals, what the reward and ``d_best`` of a guided robot measure:
            ``"subgoal"`` (the subgoal distance; the planner's stagnation toward its goal,
            ``d_now - d_best_self``, stays in its progress signal) or ``"goal"`` (the goal
            distance, as without guidance).
    """

    def __init__(self, ctx: MapContext, robots: Sequence[tuple[Cell, Cell]], d_best_self: int,
                 reward: float = 0.1, on_goal: str = "vanish",
                 subgoals: Sequence[Cell | None] | None = None, progress: str = "subgoal"):
        if on_goal not in ON_GOAL_CHOICES:
            raise ValueError(f"on_goal must be one of {ON_GOAL_CHOICES}, got {on_goal!r}")
        if progress not in PROGRESS_CHOICES:
            raise ValueError(f"progress must be one of {PROGRESS_CHOICES}, got {progress!r}")
        if subgoals is not None and len(subgoals) != len(robots):
            raise ValueError(f"subgoals must have one entry per robot ({len(robots)}), got {len(subgoals)}")
        self.ctx = ctx
        self.n = len(robots)
        self.goals = tuple((int(g[0]), int(g[1])) for _, g in robots)
        self.goal_flat = tuple(ctx.flat(g) for g in self.goals)
        self.dist = [ctx.padded_field(g) for g in self.goals]
        cells = tuple(ctx.flat(p) for p, _ in robots)
        d_now = [self.dist[u][cells[u]] for u in range(self.n)]
        d_best = [min(int(d_best_self), d_now[0])] + d_now[1:]
        #: what each robot's features point at (its goal unless guided): cells, flat ids, fields
        self.feature_goals = self.goals
        self.feature_flat = self.goal_flat
        self.feature_dist = self.dist
        #: per robot: reaching distance 0 on ``dist`` takes it out of play (a goal, not a subgoal)
        self.final = (True,) * self.n
        #: per robot: steps without progress toward its goal that its progress signal adds
        self.stagnation = (0,) * self.n
        self.guided = False
        sub = [None if s is None or (int(s[0]), int(s[1])) == g else (int(s[0]), int(s[1]))
               for s, g in zip(subgoals or [None] * self.n, self.goals)]
        if any(s is not None for s in sub):
            self.guided = True
            self.feature_goals = tuple(g if s is None else s for s, g in zip(sub, self.goals))
            self.feature_flat = tuple(ctx.flat(g) for g in self.feature_goals)
            self.feature_dist = [ctx.padded_field(g) for g in self.feature_goals]
            if progress == "subgoal":
                stuck = d_now[0] - d_best[0]
                self.dist = self.feature_dist
                self.final = tuple(s is None for s in sub)
                self.stagnation = tuple(stuck if (u == 0 and sub[0] is not None) else 0 for u in range(self.n))
                d_best = [d_best[u] if sub[u] is None else self.dist[u][cells[u]] for u in range(self.n)]
        # A goal can be drawn onto the cell a robot stands on (POGEMA's marked-map quirk); the
        # world counts it once the robot stays, so staying must earn the reward here too.
        d_best = [max(d, 1) for d in d_best]
        self.reward_share = float(reward) / self.n
        self.freeze = on_goal != "continue"
        self.vanish = on_goal == "vanish"
        self.root = ImdpState(cells, tuple(d_best), (False,) * self.n)

    @classmethod
    def from_observation(cls, ctx: MapContext, observation: Observation, d_best_self: int,
                         imdp_radius: int = 5, reward: float = 0.1, on_goal: str = "vanish") -> "Imdp":
        return cls(ctx, imdp_robots(ctx, observation, imdp_radius), d_best_self, reward, on_goal)

    # ------------------------------------------------------------------ dynamics

    def step(self, state: ImdpState, actions: Sequence[int]) -> tuple[ImdpState, float, tuple[int, ...]]:
        """Apply a joint action (one per robot; frozen robots' entries are ignored).

        Returns ``(next_state, joint_reward, newly_frozen robot indices)``.
        """
        ctx = self.ctx
        frozen = state.frozen
        if not any(frozen):
            cells = step_cells(ctx.blocked, ctx.wp, state.cells, actions)
        elif self.vanish:  # gone robots take no part in the step
            live = [u for u in range(self.n) if not frozen[u]]
            moved = step_cells(ctx.blocked, ctx.wp, [state.cells[u] for u in live], [actions[u] for u in live])
            nxt = list(state.cells)
            for u, c in zip(live, moved):
                nxt[u] = c
            cells = tuple(nxt)
        else:
            cells = step_cells(ctx.blocked, ctx.wp, state.cells, [0 if f else a for a, f in zip(actions, frozen)])
        d_best = list(state.d_best)
        gained = 0
        newly = ()
        final = self.final
        for u in range(self.n):
            if frozen[u]:
                continue
            d = self.dist[u][cells[u]]
            if d < d_best[u]:
                gained += 1
                d_best[u] = d
                if d == 0 and self.freeze and final[u]:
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

    def situation_keys(self, state: ImdpState, robots: Sequence[int]) -> list[tuple]:
        """A hashable key per robot in ``robots``: everything its features depend on.

        ``(goal, cell, d_best', *occupied)`` in flat ids, ``occupied`` = the cells of the IMDP
        robots inside its window, sorted (itself included), ``d_best'`` = ``d_best``
        raised to ``d_now - 63`` (the features see only ``min(d_now - d_best + 1, 64)``).
        One flat tuple of ints: cheap to hash, and one object for the garbage collector.
        """
        cells = state.cells
        if self.vanish and any(state.frozen):
            present = sorted([c for c, f in zip(cells, state.frozen) if not f])
        else:
            present = sorted(cells)
        near, origin = self.ctx.in_window, self.ctx.window_origin
        if self.guided:
            return self._guided_keys(state, robots, present)
        out = []
        for u in robots:
            cu = cells[u]
            shift = origin - cu
            d_now = self.dist[u][cu]
            db = state.d_best[u]
            if db < d_now - 63:
                db = d_now - 63
            out.append((self.goal_flat[u], cu, db, *[v for v in present if near[v + shift]]))
        return out

    def _guided_keys(self, state: ImdpState, robots: Sequence[int], present: list[int]) -> list[tuple]:
        """:meth:`situation_keys` when some robot is guided: the key names the feature target and
        a ``d_best'`` on its distance that shows the robot's stagnation toward its goal."""
        cells = state.cells
        near, origin = self.ctx.in_window, self.ctx.window_origin
        out = []
        for u in robots:
            cu = cells[u]
            shift = origin - cu
            fd_now = self.feature_dist[u][cu]
            db = fd_now - (self.dist[u][cu] - state.d_best[u]) - self.stagnation[u]
            if db < fd_now - 63:
                db = fd_now - 63
            out.append((self.feature_flat[u], cu, db, *[v for v in present if near[v + shift]]))
        return out

    def situations_of(self, state: ImdpState, keyed: Sequence[tuple[int, tuple]]) -> list[Situation]:
        """:data:`Situation` records (map coordinates) of ``[(robot, key), ...]``."""
        rc = self.ctx.rc
        out = []
        for u, (_, cu, db, *occ) in keyed:
            r, c = rc(cu)
            g = self.feature_goals[u]
            out.append((r, c, g[0], g[1], db, tuple(rc(v) for v in occ)))
        return out

    # ------------------------------------------------------------------ rollouts (random-policy ablation)

    def rollout_value(self, state: ImdpState, rng: np.random.Generator, depth: int, gamma: float) -> float:
        """Discounted joint reward of ``depth`` steps of uniformly random moves of every robot
        (the frozen ones' draws are ignored)."""
        total, disc = 0.0, 1.0
        choices = rng.integers(0, NUM_ACTIONS, size=(depth, self.n)).tolist()
        for t in range(depth):
            state, r, _ = self.step(state, choices[t])
            total += disc * r
            disc *= gamma
        return total


def situation_features(feature_ctx, situations: Sequence[Situation]) -> np.ndarray:  # reference path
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


__all__ = ["ImdpState", "MapContext", "Imdp", "imdp_robots", "situation_features", "Situation", "PROGRESS_CHOICES"]
