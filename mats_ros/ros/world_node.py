"""``world_simulator``: the world node. Publishes the map, each robot's goal and observation,
collects the moves of every step until the deadline, applies them, publishes fleet metrics.

The step protocol lives in :class:`~mats_ros.ros.coordinator.FleetCoordinator` (plain Python);
this file only wires it to topics. See docs/FLEET.md.

A step that breaks a POGEMA invariant (checked after every step) ends the run: the error is
logged with its step, the final metrics carry it (``invariant_violation``) and the process
exits with code 3. With the parameter ``fleet_key`` (the run's key, :mod:`mats_ros.ros.auth`)
goals and observations are authenticated, observations name the ``/map`` fingerprint, and
only authenticated moves count.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import Float64, String

from ..core.maps import load_map
from . import map_codec, qos, topics
from ..core.rules import InvariantViolation
from .auth import parse_key
from .codecs import Rejection, string_from_cdr
from .coordinator import FleetCoordinator
from .fleet_adapter import adapter_frame, make_adapter
from .writer_watch import WriterWatch, fleet_topics
from .fleet_view import FleetView  # viz (issue 17)
from .scenario import Scenario
from .spin import spin_until

SCENARIO_DEFAULTS = Scenario().ros_parameters()
#: ``heartbeat_s``: while a step lasts longer than this (collecting moves or waiting for the
#: fleet), the world republishes ``/fleet/metrics`` this often, ``phase`` saying what it waits for.
#: ``step_period_s``: a step begins no sooner than this after the previous one began (a fleet's
#: control period; 0 = as soon as the previous step is done).
#: ``writer_check_s``: how often the ROS graph is checked for a second writer on a fleet topic
#: (:mod:`mats_ros.ros.writer_watch`; reported as ``extra_writers`` on ``/fleet/metrics``; 0 = never).
#: ``reask_s``: while a step is open, every this many seconds the world publishes the step's
#: observation again to each robot it has no move from (counted as ``reasked``); a planner that
#: has answered then publishes its move again (the move readers keep only a few samples, so a
#: flood on a move topic can push a real move out; with ``deadline_s`` 0 that would stall the
#: fleet for good). 0 = never.
NODE_DEFAULTS = {"fleet_adapter": "simulator", "start_timeout_s": 60.0, "motion_timeout_s": 10.0,
                 "heartbeat_s": 0.5, "step_period_s": 0.0, "writer_check_s": 2.0, "reask_s": 1.0, "trajectory_file": "", "metrics_stdout": False,
                 "min_observers": 0, "fleet_key": ""}  # viz (issue 17): wait for this many /fleet/state readers (a recorder)
#: Fleet topics whose writers one graph check counts (the rest wait for the next tick).
WRITER_CHECK_CHUNK = 64
#: How often the world polls a fleet whose step is under way.
MOTION_POLL_S = 0.005
#: Step 0 waits at least this long when every planner is connected: a planner sends its first
#: move only once its own writer has matched the world's reader, which can lag the world's view.
FIRST_STEP_DEADLINE_S = 10.0


def seconds_param(values: dict, name: str, minimum: float, note: str = "") -> float:
    """``values[name]`` as a finite number of seconds >= ``minimum``; ValueError names it."""
    v = values[name]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not minimum <= v < float("inf"):
        raise ValueError(f"{name} must be a finite number of seconds >= {minimum:g}{note}, got {v!r}")
    return float(v)


class WorldSimulator(Node):
    def __init__(self, **kwargs):
        super().__init__("world_simulator", **kwargs)
        any_type = ParameterDescriptor(dynamic_typing=True)  # validated by Scenario, e.g. deadline_s: 2
        values = {k: self.declare_parameter(k, v, any_type).value
                  for k, v in {**SCENARIO_DEFAULTS, **NODE_DEFAULTS}.items()}
        self.scenario = Scenario.from_params({k: values[k] for k in SCENARIO_DEFAULTS})
        self.start_timeout_s = float(values["start_timeout_s"])
        motion_timeout_s = values["motion_timeout_s"]
        if isinstance(motion_timeout_s, bool) or not isinstance(motion_timeout_s, (int, float)):
            raise ValueError(f"motion_timeout_s must be a number >= 0 (0 = forever), got {motion_timeout_s!r}")
        self.heartbeat_s = seconds_param(values, "heartbeat_s", 0.01)
        self.step_period_s = seconds_param(values, "step_period_s", 0.0)
        self.trajectory_file = str(values["trajectory_file"])
        self.metrics_stdout = bool(values["metrics_stdout"])
        sc = self.scenario
        grid = load_map(sc.map)
        adapter = make_adapter(str(values["fleet_adapter"]), grid, sc.robots, sc.seed, sc.steps, sc.obs_radius,
                               node=self)
        frame = adapter_frame(adapter)  # the fleet's metres (the simulator: 1 m cells at the origin)
        map_msg = map_codec.to_msg(adapter.grid, frame=frame)
        # the fingerprint of the map as planners decode it from /map (the message has no start/goal markers)
        fingerprint = map_codec.from_msg(map_msg).fingerprint()
        self.coordinator = FleetCoordinator(adapter, sc.steps, sc.deadline_s, sc.obs_radius, float(motion_timeout_s),
                                            record=bool(self.trajectory_file), key=parse_key(values["fleet_key"]),
                                            map_fingerprint=fingerprint)
        self.exit_code = 0
        self.finished = False
        n = sc.robots
        self.map_pub = self.create_publisher(OccupancyGrid, topics.MAP, qos.MAP)
        self.throughput_pub = self.create_publisher(Float64, topics.THROUGHPUT, qos.FLEET)
        self.metrics_pub = self.create_publisher(String, topics.METRICS, qos.FLEET)
        self.obs_pubs = [self.create_publisher(String, topics.robot_topic(i, "observation"), qos.LATCHED) for i in range(n)]
        self.goal_pubs = [self.create_publisher(String, topics.robot_topic(i, "goal"), qos.LATCHED) for i in range(n)]
        self.move_subs = [self.create_subscription(String, topics.robot_topic(i, "move"),
                                                   lambda raw, i=i: self._on_move(i, raw), qos.MOVE_READER,
                                                   raw=True)
                          for i in range(n)]
        self.map_pub.publish(map_msg)
        # --- viz (issue 17): observer topics /fleet/robots and /fleet/state, step 0 now
        self.min_observers = int(values["min_observers"])
        self.fleet_view = FleetView(self, frame, sc.steps)
        # --- end viz
        self._started_waiting = time.monotonic()
        self._last_report = 0.0
        self._wait_timer = self.create_timer(0.1, self._wait_for_planners)
        self._deadline_timer = self._first_timer = None
        if sc.deadline_s > 0:
            self._deadline_timer = self.create_timer(sc.deadline_s, self._on_deadline)
            self._deadline_timer.cancel()
        self._watchdog = self.create_timer(5.0, self._report_waiting)
        self._motion_timer = self.create_timer(MOTION_POLL_S, self._poll_motion)
        self._motion_timer.cancel()
        self._step_began = 0.0
        self._pace_timer = self.create_timer(MOTION_POLL_S, self._begin_paced_step)
        self._pace_timer.cancel()
        writer_check_s = seconds_param(values, "writer_check_s", 0.0, " (0 = never)")
        self.writer_watch = WriterWatch(fleet_topics(n), self.count_publishers, chunk=WRITER_CHECK_CHUNK)
        if writer_check_s > 0:  # every topic once per writer_check_s, a chunk at a time
            ticks = -(-len(self.writer_watch.topics) // WRITER_CHECK_CHUNK)
            self.create_timer(float(writer_check_s) / ticks, self._check_writers)
        self.reask_s = seconds_param(values, "reask_s", 0.0, " (0 = never)")
        self._step_observations: dict[int, str] = {}
        self._last_reask = 0.0
        if self.reask_s > 0:
            self.create_timer(min(self.reask_s, 1.0) / 4, self._reask)
        self._last_metrics = time.monotonic()
        self._heartbeat = self.create_timer(self.heartbeat_s / 2, self._beat)
        self.get_logger().info(f"{sc.robots} robots on {grid.name} ({grid.height}x{grid.width}), {sc.steps} steps, "
                               f"seed {sc.seed}, deadline {sc.deadline_s or 'none'}; waiting for planners")

    def _wait_for_planners(self) -> None:
        ready = sum(1 for pub, sub in zip(self.obs_pubs, self.move_subs)
                    if pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0)
        waited = time.monotonic() - self._started_waiting
        timed_out = self.start_timeout_s > 0 and waited >= self.start_timeout_s
        observers_missing = self.fleet_view.observers() < self.min_observers  # viz (issue 17)
        if (ready < len(self.obs_pubs) or observers_missing) and not timed_out:
            if waited - self._last_report >= 2.0:
                self._last_report = waited
                self.get_logger().info(f"{ready}/{len(self.obs_pubs)} planners connected")
            return
        self._wait_timer.cancel()
        first_deadline = None
        if ready < len(self.obs_pubs):
            self.get_logger().warning(f"starting with {ready}/{len(self.obs_pubs)} planners after {waited:.1f} s")
        elif self.scenario.deadline_s > 0:
            first_deadline = max(self.scenario.deadline_s, FIRST_STEP_DEADLINE_S)
            self._first_timer = self.create_timer(first_deadline, self._on_deadline)
        self._begin_step(first_deadline)
        self._publish_view()  # viz (issue 17): step 0, once the observers are matched

    def _report_waiting(self) -> None:
        c = self.coordinator.collector
        if c.is_open and c.deadline_s == 0 and c.open_for(time.monotonic()) >= 5.0:
            missing = [i for i in range(c.num_robots) if i not in c.moved]
            self.get_logger().info(f"step {c.step}: still waiting for robot(s) {missing[:20]}"
                                   f"{' ...' if len(missing) > 20 else ''} (deadline 0 waits forever)")

    def _reask(self) -> None:
        c = self.coordinator.collector
        now = time.monotonic()
        if not c.is_open or self.coordinator.phase != "collecting" or now - self._last_reask < self.reask_s:
            return
        if c.step_deadline_s > 0 and c.open_for(now) + self.reask_s / 4 >= c.step_deadline_s:
            return  # the step closes before an answer could come back
        self._last_reask = now
        for robot, text in self._step_observations.items():
            if robot not in c.moved:
                self.obs_pubs[robot].publish(String(data=text))
                self.coordinator.reasked += 1

    def _begin_step(self, deadline_s=None) -> None:
        self._step_began = time.monotonic()
        out = self.coordinator.begin_step(self._step_began, deadline_s)
        for robot, text in out.goals:
            self.goal_pubs[robot].publish(String(data=text))
        self._step_observations = dict(out.observations)
        self._last_reask = self._step_began
        for robot, text in out.observations:
            self.obs_pubs[robot].publish(String(data=text))
        if self._deadline_timer is not None and deadline_s is None:
            self._deadline_timer.reset()

    def _on_move(self, robot: int, raw: bytes) -> None:
        # raw: the serialised String, so an oversized sample is rejected by its length, uncopied
        verdict = self.coordinator.offer(robot, string_from_cdr(raw, "move"), time.monotonic())
        if isinstance(verdict, Rejection):
            self.get_logger().warning(f"rejected a payload on {topics.robot_topic(robot, 'move')}: {verdict}")
        elif self.coordinator.collector.complete:
            self._close_step()

    def _on_deadline(self) -> None:
        self._cancel_deadlines()
        if self.coordinator.ready(time.monotonic()):
            self._close_step()

    def _cancel_deadlines(self) -> None:
        for timer in (self._deadline_timer, self._first_timer):
            if timer is not None:
                timer.cancel()

    def _close_step(self) -> None:
        """Send the step's moves to the fleet; the step ends when the fleet is done (polled)."""
        self._cancel_deadlines()
        self.coordinator.start_motion(time.monotonic())
        self._poll_motion()

    def _poll_motion(self) -> None:
        if self.coordinator.phase != "moving":
            self._motion_timer.cancel()
            return
        try:
            metrics = self.coordinator.poll_motion(time.monotonic())
        except InvariantViolation as exc:
            self._motion_timer.cancel()
            self.get_logger().error(f"invariant violated, stopping the run: {exc}")
            self._publish_metrics(final=True)
            self.write_trajectory()
            self.exit_code = 3
            self.finished = True
            return
        if metrics is None:
            if self._motion_timer.is_canceled():
                self._motion_timer.reset()
            return
        self._motion_timer.cancel()
        self._step_done(metrics)

    def _check_writers(self) -> None:
        changed = self.writer_watch.check()
        self.coordinator.extra_writers = self.writer_watch.extra
        for topic, more in sorted(changed.items()):
            if more:
                self.get_logger().warning(f"{more} writer(s) besides the fleet's own on {topic}: another process "
                                          f"publishes there (payloads without the run key are rejected)")
            else:
                self.get_logger().info(f"{topic} has a single writer again")

    def _beat(self) -> None:
        if not self.finished and time.monotonic() - self._last_metrics >= self.heartbeat_s:
            self._publish_metrics(final=False, heartbeat=True)

    def _step_done(self, metrics: dict) -> None:
        if metrics["unconfirmed_last_step"]:
            self.get_logger().warning(f"step {metrics['step'] - 1}: the fleet did not confirm robot(s) "
                                      f"{metrics['unconfirmed_last_step']} within {self.coordinator.motion_timeout_s} s; "
                                      f"they count as having waited")
        if metrics["missed_last_step"]:
            self.get_logger().warning(f"step {metrics['step'] - 1}: no move from robot(s) "
                                      f"{metrics['missed_last_step']} by the deadline; they wait")
        self._publish_metrics(final=False)
        if self.coordinator.done:
            self._publish_view()  # viz (issue 17)
            self._publish_metrics(final=True)
            self.write_trajectory()
            self.finished = True
        else:
            self._begin_paced_step()

    def _begin_paced_step(self) -> None:
        """Begins the next step, or (within ``step_period_s`` of the last one) polls until it may."""
        if time.monotonic() < self._step_began + self.step_period_s:
            if self._pace_timer.is_canceled():
                self._pace_timer.reset()
            return
        self._pace_timer.cancel()
        self._begin_step()
        self._publish_view()  # after the observations: observers never delay the planners

    def _publish_view(self) -> None:  # viz (issue 17)
        s = self.coordinator.adapter.state()
        self.fleet_view.publish(s.step, s.positions, s.goals, s.goal_index)

    def _publish_metrics(self, final: bool, heartbeat: bool = False) -> None:
        now = time.monotonic()
        self._last_metrics = now
        text = self.coordinator.metrics_json(final=final, now=now if heartbeat else None)
        self.metrics_pub.publish(String(data=text))
        if heartbeat:
            return
        self.throughput_pub.publish(Float64(data=float(self.coordinator.metrics.throughput)))
        if self.metrics_stdout:
            try:
                print(text, flush=True)
            except (BrokenPipeError, ValueError):  # whoever read our stdout is gone (e.g. a killed `mats-ros fleet`)
                self.metrics_stdout = False
                sys.stdout = open(os.devnull, "w")
                self.get_logger().warning("stdout is closed: metrics go to /fleet/metrics only")

    def write_trajectory(self) -> None:
        if not self.trajectory_file:
            return
        c = self.coordinator
        doc = {"scenario": self.scenario.ros_parameters(), "positions": [p.tolist() for p in c.trajectory],
               "goals": [g.tolist() for g in c.goals],
               "executed": [a.tolist() for a in c.executed], "summary": c.summary()}
        path = Path(self.trajectory_file)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(doc, separators=(",", ":")))
        tmp.replace(path)


def main(args=None) -> int:
    from .spin import run_nodes

    world: list[WorldSimulator] = []

    def build() -> list[WorldSimulator]:
        world.append(WorldSimulator())
        return world

    def run(executor) -> int:
        node = world[0]
        spin_until(executor, lambda: node.finished)
        spin_until(executor, lambda: False, timeout_s=0.3, tick_s=0.05)  # let the final messages out
        return node.exit_code if node.finished else 1

    def on_stop(stop: BaseException) -> int:
        if not world or world[0].finished:
            return 0
        node = world[0]
        print(f"world_simulator: stopped ({stop or 'shutdown'}) at step {node.coordinator.metrics.step}; "
              f"trajectory so far in {node.trajectory_file or '(no trajectory_file)'}", file=sys.stderr)
        node.write_trajectory()
        return 130

    # a ValueError is a bad scenario parameter or map
    return run_nodes("world_simulator", build, args, run=run, on_stop=on_stop)


if __name__ == "__main__":
    sys.exit(main())
