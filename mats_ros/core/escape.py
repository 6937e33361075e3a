"""Jam escape: a robot that has made no progress toward its goal for a while steps out of the
crowd for a few moves, so a gridlocked cluster can melt from its edges.

Dense maps jam as a whole: robots pack a region so tightly that each one's way forward is
another robot who wants to go the opposite way (the paper notes it on maps split by a narrow
passage; here every planner jams on random map 8, docs/BENCHMARKS.md). Under POGEMA's rules a
packed cluster can only move from its edge, and its edge robots do not move outward because no
path to their goals goes that way. The escape gives them a temporary target that does:

- :func:`escape_cell`: the free cell within ``radius`` moves of the robot, reachable around the
  robots it sees, with the fewest seen robots around it (ties: nearer to the robot, then nearer
  to its goal, then row-major). ``None`` when no such cell exists (the robot is walled in).
- :class:`StallWatch`: one robot's memory. It counts the steps since the robot's distance to
  its goal last improved (reset on a new goal); after ``after`` steps without progress it picks
  an escape cell and keeps it for at most ``hold`` steps, until the robot stands on it or gets
  closer to its goal than ever before; then counting starts again.

Only the robot's own observations are used. Cells are ``(row, col)``; distances are moves on the
4-connected free cells.
"""

from __future__ import annotations

from collections import deque
from typing import Iterable, Optional

import numpy as np

from .grid import Cell, GridMap
from .observation import Observation

#: How far around a candidate cell seen robots count as its crowd (Manhattan distance).
CROWD_RADIUS = 2


def escape_cell(grid: GridMap, position: Cell, occupied: Iterable[Cell], radius: int,
                goal_field: Optional[np.ndarray] = None) -> Optional[Cell]:
    """The least crowded free cell the robot at ``position`` can reach in ``1..radius`` moves
    without entering a cell in ``occupied`` (see the module docstring), or ``None``.

    Args:
        grid: the static map.
        position: the robot's cell.
        occupied: the cells of the robots it sees.
        radius: the largest number of moves to the escape cell (``>= 1``).
        goal_field: optional ``[H, W]`` distances to the robot's goal (the third tie-break).
    """
    busy = {(int(r), int(c)) for r, c in occupied}
    start = (int(position[0]), int(position[1]))
    depth = {start: 0}
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        d = depth[(r, c)]
        if d == radius:
            continue
        for v in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if v not in depth and v not in busy and grid.is_free(*v):
                depth[v] = d + 1
                queue.append(v)
    best, best_key = None, None
    for (r, c), d in depth.items():
        if d == 0:
            continue
        crowd = sum(1 for (br, bc) in busy if abs(br - r) + abs(bc - c) <= CROWD_RADIUS)
        to_goal = float(goal_field[r, c]) if goal_field is not None else 0.0
        key = (crowd, d, to_goal, r, c)
        if best_key is None or key < best_key:
            best, best_key = (r, c), key
    return best


class StallWatch:
    """One robot's stall counter and escape target (see the module docstring).

    Args:
        grid: the static map.
        after: steps without progress toward the goal before an escape (``>= 1``).
        radius: the farthest escape cell, in moves (``>= 1``).
        hold: the most steps an escape target is kept (``>= 1``).
    """

    def __init__(self, grid: GridMap, after: int, radius: int = 3, hold: int = 4):
        for name, value in (("after", after), ("radius", radius), ("hold", hold)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"StallWatch {name} must be an integer >= 1, got {value!r}")
        self.grid = grid
        self.after, self.radius, self.hold = int(after), int(radius), int(hold)
        self._goal_index: Optional[int] = None
        self._best: Optional[int] = None
        #: steps since the distance to the goal last improved (or since the last escape ended)
        self.stalled = 0
        #: the escape cell being walked to, or ``None``
        self.target: Optional[Cell] = None
        self._age = 0
        #: escapes started since this watch was made
        self.escapes = 0

    def update(self, observation: Observation, distance: int,
               goal_field: Optional[np.ndarray] = None) -> Optional[Cell]:
        """Take this step's observation and the robot's distance to its goal (moves); return the
        escape cell to head for now, or ``None`` (follow the usual target)."""
        if observation.goal_index != self._goal_index or self._best is None:
            self._goal_index, self._best = observation.goal_index, int(distance)
            self.stalled, self.target = 0, None
        elif distance < self._best:
            self._best = int(distance)
            self.stalled, self.target = 0, None
        else:
            self.stalled += 1
        if self.target is not None:
            self._age += 1
            if tuple(observation.position) == self.target or self._age > self.hold:
                self.target, self.stalled = None, 0
            return self.target
        if self.stalled >= self.after:
            self.target = escape_cell(self.grid, observation.position, (p for p, _ in observation.others),
                                      self.radius, goal_field)
            if self.target is not None:
                self._age = 1
                self.escapes += 1
        return self.target
