"""One episode's step protocol over any :class:`FleetAdapter`. Plain Python, no ROS.

Per step ``t``: :meth:`begin_step` gives the goal assignments that changed and every robot's
observation for ``t``; the node publishes them and feeds incoming moves to :meth:`offer`; when
:meth:`ready` says so the node calls :meth:`start_motion`, which sends the moves to the fleet
(missed robots wait) and returns at once, then :meth:`poll_motion` until it returns the step's
metrics (the fleet finished, or ``motion_timeout_s`` passed and the robots that did not confirm
count as having waited). :meth:`finish_step` does both for fleets that finish at once.
Rejected payloads are counted and never change the state. After every step the positions
before and after are checked against POGEMA's invariants (:func:`mats_ros.core.rules.check_step`:
at most one cell per step, free cells, no shared cell, no swap; O(N log N)):
:meth:`poll_motion` raises :class:`~mats_ros.core.rules.InvariantViolation` naming the step, and
``violation`` keeps it for the final metrics. With ``key`` (the run's key, :mod:`mats_ros.ros.auth`)
every goal and observation carries ``auth`` and only authenticated moves are accepted;
``map_fingerprint`` goes into every observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from ..core.observation import observe_all
from ..core.rules import InvariantViolation, check_step
from .codecs import Move, Rejection, encode_goal, encode_metrics, encode_observation
from .fleet_adapter import FleetAdapter
from .metrics import FleetMetrics
from .step_collector import ClosedStep, StepCollector
from ..core.observation import DEFAULT_OBS_RADIUS


@dataclass(frozen=True)
class Outbox:
    """Payloads to publish at the start of a step: ``(robot, json)`` pairs."""

    step: int
    goals: list[tuple[int, str]]
    observations: list[tuple[int, str]]


class FleetCoordinator:
    """Drives ``adapter`` step by step. With ``record``, ``trajectory`` holds ``positions`` before
    every step and after the last, ``goals`` the goals at the same instants and ``executed`` each
    step's executed actions; without it they stay empty (memory stays flat on long runs). ``motion_timeout_s``: how long a step's motion may take before the world
    gives up on the robots that have not confirmed (0 = wait forever)."""

    def __init__(self, adapter: FleetAdapter, steps: int, deadline_s: float,
                 obs_radius: int = DEFAULT_OBS_RADIUS, motion_timeout_s: float = 10.0, record: bool = True,
                 key: Optional[bytes] = None, map_fingerprint: Optional[str] = None):
        if not motion_timeout_s >= 0 or motion_timeout_s == float("inf"):
            raise ValueError(f"motion_timeout_s must be a finite number >= 0 (0 = forever), got {motion_timeout_s}")
        self.adapter = adapter
        self.obs_radius = int(obs_radius)
        self.motion_timeout_s = float(motion_timeout_s)
        self.key = key
        self.map_fingerprint = map_fingerprint
        self.violation: Optional[InvariantViolation] = None
        #: topic -> writers seen on it beyond the one expected (the node's graph check fills it)
        self.extra_writers: dict[str, int] = {}
        self.reasked = 0  # robot-steps whose observation the world published again (world_node.reask_s)
        self.collector = StepCollector(adapter.num_robots, deadline_s, key=key)
        self.metrics = FleetMetrics(adapter.num_robots, steps)
        self.record = bool(record)
        first = adapter.state()
        self.trajectory: list[np.ndarray] = [first.positions.copy()] if record else []
        self.goals: list[np.ndarray] = [first.goals.copy()] if record else []
        self.executed: list[np.ndarray] = []
        self._goal_index: Optional[np.ndarray] = None
        self._opened_at = 0.0
        self._closed: Optional[ClosedStep] = None  # the step whose motion is under way
        self._motion_started = 0.0
        self._before: Optional[np.ndarray] = None  # positions when the step's motion started

    @property
    def done(self) -> bool:
        return self.adapter.done

    @property
    def phase(self) -> str:
        """``collecting`` (a step is open for moves), ``moving`` (the fleet carries out a step),
        ``done`` or ``idle`` (between steps, e.g. before step 0)."""
        if self.collector.is_open:
            return "collecting"
        if self._closed is not None:
            return "moving"
        return "done" if self.done else "idle"

    def begin_step(self, now: float, deadline_s: Optional[float] = None) -> Outbox:
        """``deadline_s`` overrides the deadline for this step only (the world gives step 0 longer)."""
        s = self.adapter.state()
        changed = range(len(s.goals)) if self._goal_index is None else np.flatnonzero(s.goal_index != self._goal_index)
        self._goal_index = s.goal_index.copy()
        goals = [(int(i), encode_goal(i, s.step, s.goals[i], s.goal_index[i], self.key)) for i in changed]
        deadline = self.collector.deadline_s
        observations = [(o.robot, encode_observation(o, deadline, self.key, self.map_fingerprint))
                        for o in observe_all(s.step, s.positions, s.goals, s.goal_index, self.obs_radius)]
        self.collector.open(s.step, now, deadline_s)
        self._opened_at = now
        return Outbox(s.step, goals, observations)

    def offer(self, topic_robot: int, text, now: float) -> Union[Move, Rejection]:
        """A payload on ``robot_<topic_robot>/move`` (its text, or the Rejection its bytes got
        already, e.g. from :func:`~mats_ros.ros.codecs.string_from_cdr`); rejections are counted."""
        verdict = text if isinstance(text, Rejection) else self.collector.offer(topic_robot, text, now)
        if isinstance(verdict, Rejection):
            self.metrics.reject(verdict)
        return verdict

    def ready(self, now: float) -> bool:
        return self.collector.ready(now)

    def start_motion(self, now: float) -> ClosedStep:
        """Close the open step and send its moves to the fleet (returns at once)."""
        closed = self.collector.close()
        self._closed, self._motion_started = closed, now
        self._before = self.adapter.state().positions.copy()
        self.adapter.start_step(closed.actions)
        return closed

    def motion_expired(self, now: float) -> bool:
        return (self._closed is not None and self.motion_timeout_s > 0
                and now - self._motion_started >= self.motion_timeout_s)

    def poll_motion(self, now: float) -> Optional[dict]:
        """The ``fleet_metrics`` body once the step's motion is over (finished, or given up on
        after ``motion_timeout_s``), else None."""
        if self._closed is None:
            raise RuntimeError("no step is in motion")
        applied = self.adapter.poll()
        if applied is None:
            if not self.motion_expired(now):
                return None
            applied = self.adapter.give_up()
        closed, self._closed = self._closed, None
        state = self.adapter.state()
        try:
            check_step(self._before, state.positions, self.adapter.grid.obstacles, step=closed.step)
        except InvariantViolation as exc:
            self.violation = exc
            raise
        if self.record:
            self.trajectory.append(state.positions.copy())
            self.goals.append(state.goals.copy())
            self.executed.append(np.asarray(applied.executed, dtype=np.int64).copy())
        self.metrics.record_step(state.step, int(state.goal_index.sum()), closed.missed, closed.decision_ms,
                                 closed.response_ms, 1000.0 * (now - self._opened_at),
                                 unconfirmed=applied.unconfirmed, offline=applied.offline,
                                 motion_ms=1000.0 * (now - self._motion_started), expansions=closed.expansions,
                                 budget_ms=closed.budget_ms)
        return self.metrics.snapshot(final=False)

    def finish_step(self, now: float) -> dict:
        """:meth:`start_motion` and :meth:`poll_motion` for a fleet that finishes at once (the
        simulator); the ``fleet_metrics`` body after this step."""
        self.start_motion(now)
        metrics = self.poll_motion(now)
        if metrics is None:
            raise RuntimeError("the fleet is still moving: drive it with start_motion/poll_motion")
        return metrics

    def summary(self) -> dict:
        return self.metrics.snapshot(final=True)

    def metrics_json(self, final: bool = False, now: Optional[float] = None) -> str:
        """The metrics payload; ``now`` adds how long the current phase has lasted."""
        body = self.metrics.snapshot(final=final)
        body["phase"] = self.phase
        body["extra_writers"] = dict(self.extra_writers)
        body["reasked"] = self.reasked
        body["resent_moves"] = self.collector.resent
        if self.violation is not None:
            body["invariant_violation"] = str(self.violation)[:400]
        if now is not None and self.phase == "moving":
            body["phase_ms"] = round(1000.0 * (now - self._motion_started), 3)
        elif now is not None and self.phase == "collecting":
            body["phase_ms"] = round(1000.0 * (now - self._opened_at), 3)
        return encode_metrics(body)
