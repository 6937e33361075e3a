"""One episode's step protocol over any :class:`FleetAdapter`. Plain Python, no ROS.

Per step ``t``: :meth:`begin_step` gives the goal assignments that changed and every robot's
observation for ``t``; the node publishes them and feeds incoming moves to :meth:`offer`; when
:meth:`ready` says so the node calls :meth:`finish_step`, which applies the moves (missed robots
wait) and returns the metrics. Rejected payloads are counted and never change the state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from ..core.observation import observe_all
from .codecs import Move, Rejection, encode_goal, encode_metrics, encode_observation
from .fleet_adapter import FleetAdapter
from .metrics import FleetMetrics
from .step_collector import StepCollector


@dataclass(frozen=True)
class Outbox:
    """Payloads to publish at the start of a step: ``(robot, json)`` pairs."""

    step: int
    goals: list[tuple[int, str]]
    observations: list[tuple[int, str]]


class FleetCoordinator:
    """Drives ``adapter`` step by step. ``trajectory`` holds ``positions`` before every step and after the last."""

    def __init__(self, adapter: FleetAdapter, steps: int, deadline_s: float, obs_radius: int = 5):
        self.adapter = adapter
        self.obs_radius = int(obs_radius)
        self.collector = StepCollector(adapter.num_robots, deadline_s)
        self.metrics = FleetMetrics(adapter.num_robots, steps)
        self.trajectory: list[np.ndarray] = [adapter.state().positions.copy()]
        self.executed: list[np.ndarray] = []
        self._goal_index: Optional[np.ndarray] = None
        self._opened_at = 0.0

    @property
    def done(self) -> bool:
        return self.adapter.done

    @property
    def step_open(self) -> bool:
        return self.collector.is_open

    def begin_step(self, now: float, deadline_s: Optional[float] = None) -> Outbox:
        """``deadline_s`` overrides the deadline for this step only (the world gives step 0 longer)."""
        s = self.adapter.state()
        changed = range(len(s.goals)) if self._goal_index is None else np.flatnonzero(s.goal_index != self._goal_index)
        self._goal_index = s.goal_index.copy()
        goals = [(int(i), encode_goal(i, s.step, s.goals[i], s.goal_index[i])) for i in changed]
        deadline = self.collector.deadline_s
        observations = [(o.robot, encode_observation(o, deadline))
                        for o in observe_all(s.step, s.positions, s.goals, s.goal_index, self.obs_radius)]
        self.collector.open(s.step, now, deadline_s)
        self._opened_at = now
        return Outbox(s.step, goals, observations)

    def offer(self, topic_robot: int, text, now: float) -> Union[Move, Rejection]:
        verdict = self.collector.offer(topic_robot, text, now)
        if isinstance(verdict, Rejection):
            self.metrics.reject(verdict)
        return verdict

    def ready(self, now: float) -> bool:
        return self.collector.ready(now)

    def finish_step(self, now: float) -> dict:
        """Apply the collected moves; the ``fleet_metrics`` body after this step."""
        closed = self.collector.close()
        applied = self.adapter.apply(closed.actions)
        state = self.adapter.state()
        self.trajectory.append(state.positions.copy())
        self.executed.append(np.asarray(applied.executed, dtype=np.int64).copy())
        self.metrics.record_step(state.step, int(state.goal_index.sum()), closed.missed, closed.decision_ms,
                                 closed.response_ms, 1000.0 * (now - self._opened_at))
        return self.metrics.snapshot(final=False)

    def summary(self) -> dict:
        return self.metrics.snapshot(final=True)

    def metrics_json(self, final: bool = False) -> str:
        return encode_metrics(self.metrics.snapshot(final=final))
