"""The observation model: what one robot may know at one step, and nothing else.

A robot knows the static map (sent once), its own cell and current goal, how many goals it has
been given so far, and the cells and *current* goals of the robots inside its
``(2R+1) x (2R+1)`` field of view (Chebyshev distance ``<= R``). Other robots carry no ids;
they are listed in row-major order of their cells.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from .grid import Cell


@dataclass(frozen=True)
class Observation:
    """One robot's view at step ``step``.

    Attributes:
        robot: the observing robot's own id (its name on the fleet, not a secret of others).
        step: the world step this observation is for (moves answer it).
        position: own cell ``(row, col)``.
        goal: own current goal.
        goal_index: how many goals this robot was assigned before the current one
            (so a planner can tell a new goal from the old one even if they coincide).
        others: ``((cell, goal), ...)`` for the other robots in view, row-major by cell.
        obs_radius: ``R``.
    """

    robot: int
    step: int
    position: Cell
    goal: Cell
    goal_index: int
    others: tuple[tuple[Cell, Cell], ...]
    obs_radius: int = 5

    @property
    def other_positions(self) -> np.ndarray:
        """``int64 [k, 2]``."""
        return np.array([p for p, _ in self.others], dtype=np.int64).reshape(-1, 2)

    @property
    def other_goals(self) -> np.ndarray:
        """``int64 [k, 2]``."""
        return np.array([g for _, g in self.others], dtype=np.int64).reshape(-1, 2)

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "step": self.step,
            "position": list(self.position),
            "goal": list(self.goal),
            "goal_index": self.goal_index,
            "others": [{"position": list(p), "goal": list(g)} for p, g in self.others],
            "obs_radius": self.obs_radius,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Observation":
        return cls(
            robot=int(d["robot"]),
            step=int(d["step"]),
            position=_cell(d["position"]),
            goal=_cell(d["goal"]),
            goal_index=int(d["goal_index"]),
            others=tuple((_cell(o["position"]), _cell(o["goal"])) for o in d["others"]),
            obs_radius=int(d.get("obs_radius", 5)),
        )

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> "Observation":
        return cls.from_dict(json.loads(text))


def _cell(v) -> Cell:
    r, c = v
    return int(r), int(c)


def observe_all(step: int, positions: np.ndarray, goals: np.ndarray, goal_counts: np.ndarray,
                obs_radius: int) -> list[Observation]:
    """Observations of every robot. ``positions``/``goals``: ``int [N, 2]``; ``goal_counts``: ``int [N]``."""
    positions = np.asarray(positions, dtype=np.int64)
    n = len(positions)
    diff = np.abs(positions[:, None, :] - positions[None, :, :]).max(axis=2)  # [N, N] Chebyshev
    visible = diff <= obs_radius
    np.fill_diagonal(visible, False)
    order = np.lexsort((positions[:, 1], positions[:, 0]))  # row-major
    pos_t = [(int(r), int(c)) for r, c in positions]
    goal_t = [(int(r), int(c)) for r, c in goals]
    out = []
    for i in range(n):
        seen = order[visible[i, order]]
        out.append(Observation(i, step, pos_t[i], goal_t[i], int(goal_counts[i]),
                               tuple((pos_t[j], goal_t[j]) for j in seen), obs_radius))
    return out
