"""The static map: obstacles plus optional start/goal cell markers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

Cell = tuple[int, int]


@dataclass(frozen=True, eq=False)
class GridMap:
    """A 4-connected grid map.

    Attributes:
        name: a label for tables and logs.
        obstacles: ``bool [H, W]``, True where a cell is blocked.
        start_cells: with cell markers, the cells a robot may start on, in row-major order
            (POGEMA's ``possible_agents_xy``); ``None`` on a plain map (every free cell).
        goal_cells: with cell markers, the cells a goal may be drawn from, row-major
            (POGEMA's ``possible_targets_xy``); ``None`` on a plain map.
    """

    name: str
    obstacles: np.ndarray
    start_cells: Optional[tuple[Cell, ...]] = None
    goal_cells: Optional[tuple[Cell, ...]] = None

    def __post_init__(self) -> None:
        obstacles = np.ascontiguousarray(self.obstacles, dtype=bool)
        if obstacles.ndim != 2 or obstacles.size == 0:
            raise ValueError(f"map {self.name!r}: obstacles must be a non-empty 2-D array")
        obstacles.setflags(write=False)
        object.__setattr__(self, "obstacles", obstacles)
        if (self.start_cells is None) != (self.goal_cells is None):
            raise ValueError(f"map {self.name!r}: start_cells and goal_cells go together")
        for label, cells in (("start", self.start_cells), ("goal", self.goal_cells)):
            for r, c in cells or ():
                if not self.is_free(r, c):
                    raise ValueError(f"map {self.name!r}: {label} cell {(r, c)} is not free")

    @property
    def height(self) -> int:
        return int(self.obstacles.shape[0])

    @property
    def width(self) -> int:
        return int(self.obstacles.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        return self.height, self.width

    @property
    def has_markers(self) -> bool:
        return self.start_cells is not None

    @property
    def free(self) -> np.ndarray:
        """``bool [H, W]``, True where a robot may stand."""
        return ~self.obstacles

    @property
    def num_free(self) -> int:
        return int(self.free.sum())

    def in_bounds(self, row: int, col: int) -> bool:
        return 0 <= row < self.height and 0 <= col < self.width

    def is_free(self, row: int, col: int) -> bool:
        return self.in_bounds(row, col) and not self.obstacles[row, col]

    def fingerprint(self) -> str:
        """A short stable hash of the obstacles and markers (for caches and message headers)."""
        import hashlib

        h = hashlib.sha1(np.packbits(self.obstacles).tobytes())
        h.update(str(self.shape).encode())
        h.update(repr((self.start_cells, self.goal_cells)).encode())
        return h.hexdigest()[:16]

    def to_text(self) -> str:
        """The map in POGEMA's text format (``#`` blocked, ``.`` free, markers kept)."""
        rows = [["#" if b else "." for b in row] for row in self.obstacles]
        if self.has_markers:
            starts, goals = set(self.start_cells), set(self.goal_cells)
            for r in range(self.height):
                for c in range(self.width):
                    if self.obstacles[r, c]:
                        continue
                    s, g = (r, c) in starts, (r, c) in goals
                    rows[r][c] = "." if (s and g) else "@" if s else "$" if g else "!"
        return "\n".join("".join(row) for row in rows)
