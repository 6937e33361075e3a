"""Congestion-aware paths (Follower's path layer): a static penalty, a seen-robot memory, A*.

Five parts, all on one map's 4-connected free cells, cells ``(row, col)``:

- :func:`static_penalty`: ``float64 [H, W]``, for each free cell ``c`` the ratio
  ``max_avg / avg(c)``, where ``avg(c)`` is the mean BFS distance (steps) from ``c`` to the
  other cells it can reach and ``max_avg`` the largest ``avg`` on the map. Central,
  well-connected cells (that many shortest paths cross) cost more; peripheral cells ~1. Computed
  by one all-pairs BFS in compiled code (about 0.3 s CPU on the 1,278-cell warehouse) and cached
  per map fingerprint.
- :class:`SeenCounts`: one robot's dynamic penalty memory, ``float64 [H, W]`` counts of how many
  times it has seen another robot in each cell (its own observations only, one count per robot
  per step), cleared when its goal changes (``Observation.goal_index``).
- :class:`ParkedRobots`: one robot's count, per cell it sees, of consecutive observations with
  a robot standing there; :func:`entry_surcharge` adds ``parked_weight`` to the entry cost of
  the cells where that count reached ``after`` (a robot that has stood still that long is, for
  the next moves, nearly an obstacle; off unless a planner's ``parked_after`` is set), and
  :func:`remembered_path` updates both memories and re-plans, as each planner does every step.
- :class:`CongestionPaths`: A* from a cell to a goal where the move ``u -> v`` costs
  ``static[v] + lanes * against_lane(u, v) + dynamic_weight * seen[v]``; its heuristic is the
  exact cost without the dynamic part from every cell to the goal (one Dijkstra from the goal
  per goal, cached), admissible and consistent because the dynamic part is never negative.
- :func:`against_lane`: the one-way street pattern (even rows east, odd rows west, even columns
  south, odd columns north) every robot derives from the map alone; ``lanes = 0`` (the
  default) ignores it. Not in Follower: on the warehouse it turns head-on meetings in the
  aisles into passing traffic (docs/BENCHMARKS.md, "One-way lanes").

Used by the planners (``follower``, ``follower-ct``, ``mats-lp-congestion``, ``mats-lp-lanes``; one
:class:`CongestionPaths` per map through :func:`mats_ros.planning.shared.shared_paths`) and by
guided training (:mod:`mats_ros.policy.vec_env`), hence in ``core``: numpy/scipy only.

Costs are in "penalised steps": each step costs the entered cell's penalty (>= 1), so a path's
cost is at least its length in steps.
"""

from __future__ import annotations

import heapq
from collections import OrderedDict
from typing import Optional, Sequence

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra, shortest_path

from .grid import Cell, GridMap
from .observation import Observation

#: Cost of a cell that cannot reach the goal (obstacles included) in a static-cost field.
UNREACHABLE_COST = np.inf

_STATIC: "OrderedDict[str, np.ndarray]" = OrderedDict()
#: How many maps' static penalties stay cached (keyed by :meth:`GridMap.fingerprint`).
MAX_CACHED_MAPS = 8


def _free_index(grid: GridMap) -> tuple[np.ndarray, np.ndarray]:
    """``(index int64 [H, W] node id or -1, cells int64 [n, 2] row-major)`` of the free cells."""
    free = grid.free
    index = np.full(grid.shape, -1, dtype=np.int64)
    cells = np.argwhere(free)
    index[free] = np.arange(len(cells))
    return index, cells


def _edges(index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both directions of every 4-neighbour pair of free cells: ``(src int64 [E], dst int64 [E])``."""
    src, dst = [], []
    for a, b in ((index[:, :-1], index[:, 1:]), (index[:-1, :], index[1:, :])):
        m = (a >= 0) & (b >= 0)
        src += [a[m], b[m]]
        dst += [b[m], a[m]]
    return np.concatenate(src), np.concatenate(dst)


def compute_static_penalty(grid: GridMap, chunk: int = 512) -> np.ndarray:
    """:func:`static_penalty` without the cache. ``chunk``: BFS sources per batch (memory
    ``chunk * n_free * 8`` bytes)."""
    index, cells = _free_index(grid)
    n = len(cells)
    out = np.zeros(grid.shape, dtype=np.float64)
    if n == 0:
        return out
    src, dst = _edges(index)
    graph = sp.csr_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
    avg = np.zeros(n, dtype=np.float64)
    for lo in range(0, n, chunk):
        hi = min(n, lo + chunk)
        d = shortest_path(graph, method="D", directed=False, unweighted=True, indices=np.arange(lo, hi))
        finite = np.isfinite(d)
        others = finite.sum(axis=1) - 1  # reachable cells other than the source
        total = np.where(finite, d, 0.0).sum(axis=1)
        avg[lo:hi] = np.where(others > 0, total / np.maximum(others, 1), 0.0)
    max_avg = float(avg.max())
    # A cell that reaches no other cell (avg 0) has no traffic to spread: penalty 1.
    pen = np.where(avg > 0, max_avg / np.where(avg > 0, avg, 1.0), 1.0) if max_avg > 0 else np.ones(n)
    out[cells[:, 0], cells[:, 1]] = pen
    return out


def static_penalty(grid: GridMap) -> np.ndarray:
    """``float64 [H, W]`` static penalty of every free cell (``>= 1``), ``0`` on obstacles.

    ``max_avg / avg(c)``: ``avg(c)`` is the mean BFS distance in steps from ``c`` to every
    other cell reachable from it, ``max_avg`` the largest such mean over the whole map. A cell
    that reaches no other cell gets ``1``. Read-only; computed once per map fingerprint
    (the :data:`MAX_CACHED_MAPS` most recent are kept).
    """
    key = grid.fingerprint()
    got = _STATIC.get(key)
    if got is None:
        got = compute_static_penalty(grid)
        got.setflags(write=False)
        _STATIC[key] = got
        while len(_STATIC) > MAX_CACHED_MAPS:
            _STATIC.popitem(last=False)
    else:
        _STATIC.move_to_end(key)
    return got


class SeenCounts:
    """One robot's memory of where it has seen other robots since its goal was assigned.

    ``counts``: ``float64 [H, W]``; ``counts[r, c]`` is the number of (step, robot) sightings
    of another robot on cell ``(r, c)`` in this robot's own observations. :meth:`update` clears
    it first when ``observation.goal_index`` differs from the last one seen.
    """

    def __init__(self, shape: tuple[int, int]):
        self.counts = np.zeros(shape, dtype=np.float64)
        self.goal_index: Optional[int] = None

    def update(self, observation: Observation) -> np.ndarray:
        """Add this observation's sightings (after a reset on a new goal); returns ``counts``."""
        if observation.goal_index != self.goal_index:
            self.counts.fill(0.0)
            self.goal_index = observation.goal_index
        for (r, c), _ in observation.others:
            self.counts[r, c] += 1.0
        return self.counts


class ParkedRobots:
    """One robot's view of which cells hold a robot that has stood still for a while.

    ``steps``: ``float64 [H, W]``; ``steps[r, c]`` is the number of consecutive observations,
    up to the last one given to :meth:`update`, in which this robot saw another robot on cell
    ``(r, c)`` (0 where it sees no robot now, cells out of its view included). A cell is
    *parked* once ``steps >= after``. Which robot stands there does not matter (observations
    carry no robot ids), so two robots taking turns on a cell count as one that stays.
    """

    def __init__(self, shape: tuple[int, int], after: int):
        if isinstance(after, bool) or not isinstance(after, (int, np.integer)) or after < 1:
            raise ValueError(f"ParkedRobots after must be an integer >= 1, got {after!r}")
        self.after = int(after)
        self.steps = np.zeros(shape, dtype=np.float64)
        self._now = np.zeros(shape, dtype=bool)

    def update(self, observation: Observation) -> np.ndarray:
        """Take this step's observation; returns ``parked``: ``bool [H, W]``."""
        self._now.fill(False)
        for (r, c), _ in observation.others:
            self._now[r, c] = True
        self.steps += 1.0
        self.steps[~self._now] = 0.0
        return self.steps >= self.after


def entry_surcharge(counts: np.ndarray, dynamic_weight: float, parked: np.ndarray | None = None,
                    parked_weight: float = 0.0) -> np.ndarray:
    """``float64 [H, W]``: the dynamic part of a cell's entry cost, ``dynamic_weight * counts``
    plus ``parked_weight`` on every parked cell (``parked``: ``bool [H, W]``, or ``None``).
    Pass it to :meth:`CongestionPaths.path` with ``dynamic_weight=1``."""
    out = dynamic_weight * counts
    if parked is not None and parked_weight:
        out += parked_weight * parked
    return out


def remembered_path(paths: "CongestionPaths", observation: Observation, seen: SeenCounts, dynamic_weight: float,
                    parked: Optional[ParkedRobots] = None, parked_weight: float = 0.0) -> list[Cell]:
    """Add ``observation`` to one robot's memories (``seen``, and ``parked`` when given) and
    return its congestion-aware path from its cell to its goal (:meth:`CongestionPaths.path`):
    what every path-following planner re-plans each step."""
    counts = seen.update(observation)
    if parked is None:
        return paths.path(observation.position, observation.goal, counts, dynamic_weight)
    extra = entry_surcharge(counts, dynamic_weight, parked.update(observation), parked_weight)
    return paths.path(observation.position, observation.goal, extra, 1.0)


class CongestionPaths:
    """Congestion-aware shortest paths on one map (shareable by every robot of the map).

    Args:
        grid: the static map ``[H, W]``.
        static: ``float64 [H, W]`` entry cost of each free cell (default :func:`static_penalty`).
        cache_size: how many goals' static-cost fields (the A* heuristic) are kept.
        lanes: surcharge (penalised steps, finite, ``>= 0``) of a move against its lane
            (:func:`against_lane`); 0 = no lanes.

    A path is ``list[Cell]`` from the start to the goal, both included (``[start]`` when they
    coincide, ``[]`` when the goal cannot be reached). Its cost is the sum of the entry costs
    of every cell after the start.
    """

    def __init__(self, grid: GridMap, static: np.ndarray | None = None, cache_size: int = 1024,
                 lanes: float = 0.0):
        self.grid = grid
        if isinstance(lanes, bool) or not isinstance(lanes, (int, float)) or not lanes >= 0 or lanes == np.inf:
            raise ValueError(f"lanes must be a finite number >= 0, got {lanes!r}")
        self.lanes = float(lanes)
        self.static = np.asarray(static_penalty(grid) if static is None else static, dtype=np.float64)
        if self.static.shape != grid.shape:
            raise ValueError(f"static must be {grid.shape}, got {self.static.shape}")
        self.cache_size = cache_size
        self._index, self._cells = _free_index(grid)
        n = len(self._cells)
        src, dst = _edges(self._index)
        entry = self.static[self._cells[dst, 0], self._cells[dst, 1]] \
            + self.lanes * against_lane(self._cells[src], self._cells[dst])
        # Reversed graph (dst -> src carries the cost of entering dst), so a Dijkstra from the
        # goal over it gives every cell's cost *to* the goal.
        self._reverse = sp.csr_matrix((entry, (dst, src)), shape=(n, n))
        w = grid.width
        flat_free = self._cells[:, 0] * w + self._cells[:, 1]
        # neighbours of every flat cell id, as python lists (the A* inner loop)
        self._neighbours: list[tuple[int, ...]] = [()] * (grid.height * w)
        nbrs: dict[int, list[int]] = {int(f): [] for f in flat_free}
        # the lane surcharge of every directed edge, keyed by (from, to) flat ids (only the
        # edges against their lane, none when lanes == 0)
        self._surcharge: dict[tuple[int, int], float] = {}
        extra = entry - self.static[self._cells[dst, 0], self._cells[dst, 1]]
        for s, d, e in zip((self._cells[src, 0] * w + self._cells[src, 1]).tolist(),
                           (self._cells[dst, 0] * w + self._cells[dst, 1]).tolist(), extra.tolist()):
            nbrs[s].append(d)
            if e:
                self._surcharge[(s, d)] = e
        for f, lst in nbrs.items():
            self._neighbours[f] = tuple(sorted(lst))
        self._static_flat = self.static.ravel().tolist()
        self._fields: "OrderedDict[int, np.ndarray]" = OrderedDict()
        self._fields_list: dict[int, list[float]] = {}

    def heuristic(self, goal: Cell) -> np.ndarray:
        """``float64 [H, W]``: the least static cost (lanes included) from each cell to ``goal``
        (:data:`UNREACHABLE_COST` where it cannot be reached). Read-only, cached."""
        return self._field(goal)[0]

    def _field(self, goal: Cell) -> tuple[np.ndarray, list[float]]:
        node = int(self._index[goal[0], goal[1]]) if self.grid.in_bounds(*goal) else -1
        if node < 0:
            raise ValueError(f"goal {tuple(goal)} is not a free cell of map {self.grid.name!r}")
        flat = goal[0] * self.grid.width + goal[1]
        got = self._fields.get(flat)
        if got is not None:
            self._fields.move_to_end(flat)
            return got, self._fields_list[flat]
        d = dijkstra(self._reverse, directed=True, indices=node)
        field = np.full(self.grid.shape, UNREACHABLE_COST, dtype=np.float64)
        field[self._cells[:, 0], self._cells[:, 1]] = d
        field.setflags(write=False)
        self._fields[flat] = field
        self._fields_list[flat] = field.ravel().tolist()
        while len(self._fields) > self.cache_size:
            old, _ = self._fields.popitem(last=False)
            del self._fields_list[old]
        return field, self._fields_list[flat]

    def path(self, start: Cell, goal: Cell, dynamic: np.ndarray | None = None,
             dynamic_weight: float = 1.0) -> list[Cell]:
        """The least-cost path from ``start`` to ``goal`` by A*.

        Args:
            start, goal: free cells.
            dynamic: optional ``float [H, W]`` extra entry cost per cell (e.g.
                :attr:`SeenCounts.counts`), ``>= 0``.
            dynamic_weight: multiplies ``dynamic``.

        Ties between equal-``f`` nodes go to the larger ``g`` (deeper), then the smaller flat
        cell id, so the answer is deterministic.
        """
        h, hflat = self._field(goal)
        w = self.grid.width
        s = start[0] * w + start[1]
        g_flat = goal[0] * w + goal[1]
        if not self.grid.is_free(*start):
            raise ValueError(f"start {tuple(start)} is not a free cell of map {self.grid.name!r}")
        if hflat[s] == UNREACHABLE_COST:
            return []
        if dynamic is not None and dynamic_weight != 0.0:
            dyn = dynamic.ravel()
            cost = (self.static.ravel() + dynamic_weight * dyn).tolist() if dyn.any() else self._static_flat
        else:
            cost = self._static_flat
        nbrs = self._neighbours
        sur = self._surcharge
        best = {s: 0.0}
        parent = {s: -1}
        heap = [(hflat[s], -0.0, s)]
        closed = set()
        while heap:
            _, neg_g, u = heapq.heappop(heap)
            if u in closed:
                continue
            if u == g_flat:
                break
            closed.add(u)
            gu = -neg_g
            for v in nbrs[u]:
                if v in closed:
                    continue
                gv = gu + cost[v] + sur.get((u, v), 0.0) if sur else gu + cost[v]
                old = best.get(v)
                if old is None or gv < old:
                    best[v] = gv
                    parent[v] = u
                    heapq.heappush(heap, (gv + hflat[v], -gv, v))
        else:
            return []
        out = []
        u = g_flat
        while u != -1:
            out.append((u // w, u % w))
            u = parent[u]
        out.reverse()
        return out

    def static_step_ahead(self, start: Cell, goal: Cell, steps: int) -> Cell:
        """The cell ``steps`` moves along a least static-cost path from ``start`` to ``goal``
        (the goal if the path is shorter; ``start`` if the goal cannot be reached).

        Walks down the cached static-cost field of ``goal`` (no search: ``O(steps)``): each move
        enters the neighbour ``v`` with the least ``static[v] + heuristic[v]`` (ties: the
        smaller flat cell id), which is an optimal path's next cell.
        """
        _, hflat = self._field(goal)
        w = self.grid.width
        u = start[0] * w + start[1]
        g_flat = goal[0] * w + goal[1]
        if hflat[u] == UNREACHABLE_COST:
            return (int(start[0]), int(start[1]))
        cost, nbrs, sur = self._static_flat, self._neighbours, self._surcharge
        for _ in range(steps):
            if u == g_flat:
                break
            best, best_val = -1, UNREACHABLE_COST
            for v in nbrs[u]:
                val = cost[v] + sur.get((u, v), 0.0) + hflat[v]
                if val < best_val:
                    best, best_val = v, val
            u = best
        return (u // w, u % w)

    def path_cost(self, path: Sequence[Cell], dynamic: np.ndarray | None = None,
                  dynamic_weight: float = 1.0) -> float:
        """Sum of the move costs along ``path``: entry costs of ``path[1:]`` (static plus
        weighted dynamic) plus the lane surcharge of each move against its lane."""
        total = 0.0
        w = self.grid.width
        for (pr, pc), (r, c) in zip(path[:-1], path[1:]):
            total += float(self.static[r, c]) + self._surcharge.get((pr * w + pc, r * w + c), 0.0)
            if dynamic is not None:
                total += dynamic_weight * float(dynamic[r, c])
        return total


def against_lane(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``float64 [E]``: 1 where the move ``src[i] -> dst[i]`` (``int [E, 2]`` cells, 4-neighbours)
    goes against its lane, else 0.

    The lanes are a fixed one-way street pattern every robot derives from the map alone (no
    messages): a move along row ``r`` should go east (column + 1) when ``r`` is even and west
    when it is odd; a move along column ``c`` should go south (row + 1) when ``c`` is even and
    north when it is odd. Adjacent parallel lanes run opposite ways, so two robots on
    neighbouring rows pass instead of meeting head-on.
    """
    d = np.asarray(dst, dtype=np.int64) - np.asarray(src, dtype=np.int64)
    r, c = np.asarray(src, dtype=np.int64)[:, 0], np.asarray(src, dtype=np.int64)[:, 1]
    east_ok = (r % 2) == 0
    south_ok = (c % 2) == 0
    against = np.zeros(len(d), dtype=np.float64)
    horizontal = d[:, 0] == 0
    against[horizontal & (d[:, 1] > 0) & ~east_ok] = 1.0
    against[horizontal & (d[:, 1] < 0) & east_ok] = 1.0
    vertical = d[:, 1] == 0
    against[vertical & (d[:, 0] > 0) & ~south_ok] = 1.0
    against[vertical & (d[:, 0] < 0) & south_ok] = 1.0
    return against


def subgoal_on_path(path: Sequence[Cell], goal: Cell, lookahead: int) -> Cell:
    """The guided target of a robot: the cell ``lookahead`` (``>= 1``) steps along ``path``
    (its start first, as :meth:`CongestionPaths.path` returns it), the path's last cell when it
    is shorter, and ``goal`` itself when the path has no step (``[]``: unreachable, or
    ``[start]``: already there). What ``mats-lp-congestion`` steers its IMDP root toward and
    what guided training (:mod:`mats_ros.policy.vec_env`) points the cost channel at."""
    if len(path) < 2:
        return (int(goal[0]), int(goal[1]))
    r, c = path[min(int(lookahead), len(path) - 1)]
    return (int(r), int(c))
