"""Collect the robots' moves for one world step, with a deadline. Plain Python, no ROS.

The world opens step ``t``, offers every incoming move payload with the time it arrived, and
closes the step once every robot has answered or the deadline has passed. A robot with no
accepted move by then waits (action 0) and counts as a missed move. A payload that does not
belong to the open step is rejected and leaves the step untouched; a robot's move that comes
after its step was closed without it is rejected as ``late_move`` (not hostile, just late).
A byte-identical copy of a move already accepted (this step's or the last closed step's: a
planner publishes its move again when the world re-publishes the observation, see
:mod:`mats_ros.ros.world_node`) changes nothing and is counted in ``resent``, not rejected.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from ..core.actions import WAIT
from .codecs import Move, Rejection, decode_move


@dataclass(frozen=True)
class ClosedStep:
    """The moves of one step. ``actions``: ``int64 [N]``; missed robots hold ``WAIT``.

    ``decision_ms``: planner-reported times of the accepted moves that carried one;
    ``response_ms``: time from opening the step to accepting each move; ``expansions``:
    planner-reported search expansions of the accepted moves that carried a count; ``budget_ms``:
    the wall time per robot their planners gave the search (moves made under a deadline).
    """

    step: int
    actions: np.ndarray
    missed: tuple[int, ...]
    decision_ms: tuple[float, ...]
    response_ms: tuple[float, ...]
    expansions: tuple[int, ...] = ()
    budget_ms: tuple[float, ...] = ()


#: How many closed steps a late move is still recognised for (older ones are ``stale_step``).
RECENT_STEPS = 8


class StepCollector:
    """Moves of ``num_robots`` robots for the open step; ``deadline_s = 0`` waits forever."""

    def __init__(self, num_robots: int, deadline_s: float, key: Optional[bytes] = None):
        """``key``: the run's key; then a move without its ``auth`` is ``bad_auth`` and never takes a robot's slot."""
        if num_robots < 1:
            raise ValueError(f"num_robots must be >= 1, got {num_robots}")
        if not deadline_s >= 0:
            raise ValueError(f"deadline_s must be >= 0 (0 = wait forever), got {deadline_s}")
        self.num_robots = int(num_robots)
        self.deadline_s = float(deadline_s)
        self.key = key
        self.step: Optional[int] = None
        self.current = 0  # the open step, or the next one to open
        self.step_deadline_s = self.deadline_s
        self._recent_missed: dict[int, set[int]] = {}  # the last few steps' missed robots
        self._opened_at = 0.0
        self._moves: dict[int, Move] = {}
        self._texts: dict[int, str] = {}  # the accepted payloads of the open step
        self._last_texts: dict[int, str] = {}  # ... and of the last closed step
        self._response_ms: list[float] = []
        self.resent = 0

    @property
    def is_open(self) -> bool:
        return self.step is not None

    def open(self, step: int, now: float, deadline_s: Optional[float] = None) -> None:
        """Start collecting moves for ``step`` (the observations of ``step`` go out now).
        ``deadline_s`` overrides the collector's deadline for this step only."""
        if self.step is not None:
            raise RuntimeError(f"step {self.step} is still open")
        if step < self.current:
            raise ValueError(f"step {step} was already collected (next is {self.current})")
        self.step, self.current, self._opened_at = int(step), int(step), float(now)
        self.step_deadline_s = self.deadline_s if deadline_s is None else float(deadline_s)
        self._moves, self._texts, self._response_ms = {}, {}, []

    def offer(self, topic_robot: int, text, now: float) -> Union[Move, Rejection]:
        """A payload that arrived on ``robot_<topic_robot>/move``; the accepted move or why not."""
        move = decode_move(text, self.key)
        if isinstance(move, Rejection):
            return move
        if move.robot == topic_robot and (text == self._texts.get(move.robot) or (
                move.step == self.current - 1 and text == self._last_texts.get(move.robot))):
            self.resent += 1  # a copy of an accepted move: nothing to change, nothing hostile
            return move
        if not 0 <= move.robot < self.num_robots:
            return Rejection("unknown_robot", "robot", f"robot {move.robot} is not in this fleet (0..{self.num_robots - 1})")
        if move.robot != topic_robot:
            return Rejection("wrong_robot", "robot", f"move of robot {move.robot} on robot {topic_robot}'s topic")
        if move.step < self.current:
            missed = self._recent_missed.get(move.step)
            if missed is not None and move.robot in missed:
                missed.discard(move.robot)
                return Rejection("late_move", "step", f"robot {move.robot}'s move for step {move.step} came after "
                                                      f"its deadline; the world is at step {self.current}")
            return Rejection("stale_step", "step", f"move for step {move.step}, the world is at step {self.current}")
        if move.step > self.current or self.step is None:
            state = "at" if self.step is not None else "about to open"
            return Rejection("future_step", "step", f"move for step {move.step}, the world is {state} step {self.current}")
        if move.robot in self._moves:
            return Rejection("duplicate_move", "robot", f"robot {move.robot} already moved in step {self.step}")
        self._moves[move.robot] = move
        self._texts[move.robot] = text
        self._response_ms.append(1000.0 * (now - self._opened_at))
        return move

    @property
    def moved(self) -> frozenset[int]:
        """Robots with an accepted move in the open step."""
        return frozenset(self._moves)

    @property
    def answered(self) -> int:
        return len(self._moves)

    @property
    def complete(self) -> bool:
        return len(self._moves) == self.num_robots

    def open_for(self, now: float) -> float:
        """Seconds since the open step was opened (0 when none is open)."""
        return now - self._opened_at if self.is_open else 0.0

    def expired(self, now: float) -> bool:
        return self.step_deadline_s > 0 and now - self._opened_at >= self.step_deadline_s

    def ready(self, now: float) -> bool:
        """True when the open step can be closed: every robot answered or the deadline passed."""
        return self.is_open and (self.complete or self.expired(now))

    def close(self) -> ClosedStep:
        if self.step is None:
            raise RuntimeError("no step is open")
        actions = np.full(self.num_robots, WAIT, dtype=np.int64)
        for robot, move in self._moves.items():
            actions[robot] = move.action
        missed = tuple(i for i in range(self.num_robots) if i not in self._moves)
        decision = tuple(m.decision_ms for m in self._moves.values() if m.decision_ms is not None)
        expansions = tuple(m.expansions for m in self._moves.values() if m.expansions is not None)
        budgets = tuple(m.budget_ms for m in self._moves.values() if m.budget_ms is not None)
        closed = ClosedStep(self.step, actions, missed, decision, tuple(self._response_ms), expansions, budgets)
        self._recent_missed[self.step] = set(missed)
        self._recent_missed.pop(self.step - RECENT_STEPS, None)
        self._last_texts, self._texts = self._texts, {}
        self.step = None
        self.current += 1
        return closed
