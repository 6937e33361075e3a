"""``planner``: one robot's planner node; many of them can share one process.

Subscribes ``/map`` and its own ``observation``/``goal``; answers each observation with one
``move`` for the same step. The planner is built exactly as the in-process runner builds it
(``make_planner(name, grid, robot, config, planner_rng(seed, robot))``), so with no missed
deadline a ROS run decides like :func:`mats_ros.eval.runner.run_episode`.

Hostile input (issue 14): the first good ``/map`` is pinned (:class:`~mats_ros.ros.input_gate.MapGate`;
a different later one is rejected, the planner is never rebuilt), observations and goals pass
:class:`~mats_ros.ros.input_gate.ObservationGate` / ``GoalGate``, and nothing a payload holds
can raise out of a callback. With the run's key (parameter ``fleet_key``, :mod:`mats_ros.ros.auth`)
observations and goals without the world's ``auth`` are ``bad_auth``, every move carries an
``auth``, and the map pinned is the one whose fingerprint the authenticated observations name
(a forged ``/map``, before or after the real one, changes nothing). Every rejection is logged
(``str(rejection)``, safe ASCII) for the first few of each reason, and counted; the counts are
logged as one line ``planner rejections robot=<i> {"<reason>": n, ...}`` (JSON) whenever they
changed, at most once a second, and at exit.

``planner --ros-args -r __ns:=/robot_3 -p robot:=3 -p planner:=greedy -p seed:=0`` runs one
robot; ``planner --robots 0-15 --ros-args -p planner:=greedy -p seed:=0`` runs robots 0..15
in one process (one DDS participant), each in its namespace ``robot_<i>``.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections import Counter
from typing import Optional

from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import String

from ..core.config import parse_int_ranges
from ..core.distances import CostToGo
from ..core.grid import GridMap
from ..planning.protocol import planner_rng
from ..planning.registry import make_planner, planner_names
from . import qos, topics
from .auth import parse_key
from .codecs import Rejection, decode_goal, decode_observation_payload, encode_move, safe_text
from .input_gate import GoalGate, MapGate, ObservationGate
from .map_codec import decode_map
from .decision_loop import Decision, DecisionLoop
from .scenario import parse_planner_config
from .spin import run_nodes, spin_forever


class SharedMaps:
    """Per process: one grid and one cost-to-go cache per distinct map, shared by its robots."""

    def __init__(self):
        self._maps: dict[str, tuple[GridMap, CostToGo]] = {}

    def get(self, grid: GridMap) -> tuple[GridMap, CostToGo]:
        key = grid.fingerprint()
        if key not in self._maps:
            self._maps[key] = (grid, CostToGo(grid))
        return self._maps[key]


#: Rejections of one reason logged one by one per robot; later ones are only counted.
LOG_FIRST = 5
#: Distinct candidate maps a planner with a key holds until an observation names one.
MAX_CANDIDATE_MAPS = 16


class PlannerNode(Node):
    def __init__(self, robot: Optional[int] = None, shared: Optional[SharedMaps] = None,
                 loop: Optional[DecisionLoop] = None, **kwargs):
        overrides = [] if robot is None else [Parameter("robot", value=int(robot))]
        namespace = kwargs.pop("namespace", None) or (topics.robot_namespace(robot) if robot is not None else None)
        super().__init__("planner", namespace=namespace, parameter_overrides=overrides,
                         start_parameter_services=False, enable_rosout=False, **kwargs)
        any_type = ParameterDescriptor(dynamic_typing=True)
        values = {k: self.declare_parameter(k, v, any_type).value
                  for k, v in (("robot", -1), ("planner", "greedy"), ("seed", 0), ("planner_config", "{}"),
                               ("obs_radius", 5), ("fleet_key", ""))}
        for key in ("robot", "seed", "obs_radius"):
            if isinstance(values[key], bool) or not isinstance(values[key], int) or values[key] < 0:
                raise ValueError(f"parameter '{key}' must be an integer >= 0 (robot: this robot's id), got {values[key]!r}")
        self.robot, self.seed = int(values["robot"]), int(values["seed"])
        self.planner_name = str(values["planner"])
        self.config = parse_planner_config(values["planner_config"])
        if self.planner_name not in planner_names():
            raise ValueError(f"parameter 'planner': unknown planner {self.planner_name!r}; "
                             f"known: {', '.join(sorted(planner_names()))}")
        self.key = parse_key(values["fleet_key"])
        self.obs_radius = int(values["obs_radius"])
        self.map_gate = MapGate(min_free_cells=self.robot + 1)
        self.obs_gate = ObservationGate(self.robot, self.obs_radius)
        self.goal_gate = GoalGate(self.robot)
        self.candidates: dict[str, GridMap] = {}  # with a key: good maps seen, by fingerprint, until one is named
        self.counts: Counter = Counter()  # rejections by reason (and planner_error)
        self._counts_logged: dict = {}
        self.pending_goal: Optional[dict] = None
        self.shared = shared or SharedMaps()
        self.loop = loop
        # Relative names resolve in the node's namespace; without one, use robot_<i>/...
        prefix = "" if self.get_namespace() != "/" else topics.robot_namespace(self.robot) + "/"
        self.move_pub = self.create_publisher(String, prefix + "move", qos.MOVE_WRITER)
        self.create_subscription(OccupancyGrid, topics.MAP, self._on_map, qos.LATCHED_READER)
        self.create_subscription(String, prefix + "observation", self._on_observation, qos.LATCHED_READER)
        self.create_subscription(String, prefix + "goal", self._on_goal, qos.LATCHED_READER)
        self.grid: Optional[GridMap] = None
        self.planner = None
        self.pending: Optional[str] = None  # the latest observation that came before its map
        self.outbox: Optional[tuple[int, String]] = None  # (step, message) not published yet
        self._outbox_lock = threading.Lock()
        self.last_move: Optional[tuple[int, String]] = None  # (step, message) last published
        self.resent = 0

    @property
    def rejected(self) -> int:
        return int(sum(self.counts.values()))

    @property
    def last_step(self) -> int:
        return -1 if self.obs_gate.last_step is None else self.obs_gate.last_step

    def _reject(self, what: str, rejection: Rejection) -> None:
        self.counts[rejection.reason] += 1
        n = self.counts[rejection.reason]
        if n <= LOG_FIRST:
            more = "; later ones of this reason are only counted" if n == LOG_FIRST else ""
            self.get_logger().warning(f"rejected {what}: {rejection}{more}")

    def log_counts(self, force: bool = False) -> None:
        """Log the rejection counts if they changed (or ``force``), as one JSON line."""
        counts = dict(sorted(self.counts.items()))
        if counts != self._counts_logged or (force and counts):
            self._counts_logged = counts
            self.get_logger().info(f"planner rejections robot={self.robot} {json.dumps(counts)}")

    def _guard(self, what: str, fn, *args) -> None:
        """Run a callback's body; anything it raises is counted (``planner_error``) and logged,
        never raised into the executor (which would end the process and all its robots)."""
        try:
            fn(*args)
        except Exception as exc:
            self.counts["planner_error"] += 1
            if self.counts["planner_error"] <= LOG_FIRST:
                self.get_logger().error(f"handling {what} failed: {type(exc).__name__}: {safe_text(exc)}")

    # ------------------------------------------------------------------ map

    def _on_map(self, msg: OccupancyGrid) -> None:
        self._guard("a /map", self._map, msg)

    def _map(self, msg: OccupancyGrid) -> None:
        if self.key is not None:
            # Authenticated run: any writer can publish /map, so a map is only a candidate until
            # an authenticated observation names its fingerprint.
            if self.grid is not None:
                verdict = decode_map(msg, max_cells=self.map_gate.max_cells)
                if isinstance(verdict, Rejection) or verdict.fingerprint() != self.map_gate.fingerprint:
                    self._reject("a /map", verdict if isinstance(verdict, Rejection) else Rejection(
                        "map_changed", "", f"map {verdict.fingerprint()} is not the pinned {self.map_gate.fingerprint}"))
                return
            verdict = MapGate(self.map_gate.min_free_cells, self.map_gate.max_cells).offer(msg)
            if isinstance(verdict, Rejection):
                self._reject("a /map", verdict)
                return
            fp = verdict.fingerprint()
            if fp not in self.candidates and len(self.candidates) < MAX_CANDIDATE_MAPS:
                self.candidates[fp] = verdict
            if self.pending is not None:
                text, self.pending = self.pending, None
                self._decide(text)
            return
        verdict = self.map_gate.offer(msg)
        if isinstance(verdict, Rejection):
            self._reject("a /map", verdict)
            return
        if self.grid is None:
            self._pin(verdict)

    def _pin(self, grid: GridMap) -> None:
        """Build the planner on ``grid`` (once), then handle what waited for a map."""
        self.map_gate.grid, self.map_gate.fingerprint = grid, grid.fingerprint()
        self.candidates.clear()
        grid, ctg = self.shared.get(grid)
        self.grid = grid
        self.planner = make_planner(self.planner_name, grid, self.robot, self.config,
                                    planner_rng(self.seed, self.robot), cost_to_go=ctg)
        if self.pending_goal is not None:
            goal, self.pending_goal = self.pending_goal, None
            self._goal_checked(goal)
        if self.pending is not None:
            text, self.pending = self.pending, None
            self._decide(text)

    # ------------------------------------------------------------------ observations

    def _on_observation(self, msg: String) -> None:
        self._guard("an observation", self._decide, msg.data)

    def _decide(self, text: str) -> None:
        decoded = decode_observation_payload(text, self.robot, None, self.key)
        if isinstance(decoded, Rejection):
            self._reject("an observation", decoded)
            return
        obs, deadline_s, fingerprint = decoded
        if self.key is not None and self.grid is None:
            grid = self.candidates.get(fingerprint) if fingerprint is not None else None
            if grid is None:
                self.pending = text  # decide once the map it names is here
                return
            self._pin(grid)  # handles nothing pending: this observation goes on below
        if self.grid is None:
            self.pending = text  # decide once the map is here
            return
        if self.key is not None and fingerprint is not None and fingerprint != self.map_gate.fingerprint:
            self._reject("an observation", Rejection("map_changed", "map_fingerprint", f"observation names map "
                                                     f"{fingerprint}, the pinned one is {self.map_gate.fingerprint}"))
            return
        if obs.step == self.obs_gate.last_step:
            self._resend(obs.step)  # the world asks again: our move may have been lost
            return
        verdict = self.obs_gate.check(obs, self.grid)
        if verdict is not None:
            self._reject("an observation", verdict)
            return
        self.obs_gate.accept(obs.step)
        if self.loop is not None:
            self.loop.submit(self.robot, self.planner, obs, deadline_s)
            return
        t0 = time.perf_counter()
        try:
            action = int(self.planner.act(obs))
        except Exception as exc:  # a hostile but valid observation the planner cannot handle: wait
            self.counts["planner_error"] += 1
            self.get_logger().error(f"step {obs.step}: the planner failed ({type(exc).__name__}: {safe_text(exc)}); "
                                    f"this robot waits")
            action = 0
        self.send(Decision(self.robot, obs.step, action, 1000.0 * (time.perf_counter() - t0), None, None))

    def send(self, d: Decision) -> None:
        """Publish a move (any thread). Held in the outbox until the writer has matched a reader:
        a volatile sample written before matching is lost, and at step 0 the world may already
        see our writer while ours does not see its reader yet (:meth:`flush` retries)."""
        text = encode_move(self.robot, d.step, d.action, d.decision_ms, d.expansions, d.budget_ms, self.key)
        with self._outbox_lock:
            self.outbox = (d.step, String(data=text))
        self.flush()

    def flush(self) -> None:
        with self._outbox_lock:
            if self.outbox is None or self.move_pub.get_subscription_count() == 0:
                return
            move, self.outbox = self.outbox, None
            self.last_move = move
        self.move_pub.publish(move[1])

    def _resend(self, step: int) -> None:
        """The world published step ``step``'s observation again: it has no move from this robot
        (the world's reader may have dropped it in a flood: it keeps only a few samples). Publish
        the same move again, byte for byte (the world ignores a copy of a move it has); nothing
        if this step's move is not decided yet."""
        with self._outbox_lock:
            last = self.last_move
        if last is not None and last[0] == step:
            self.resent += 1
            self.move_pub.publish(last[1])

    # ------------------------------------------------------------------ goals

    @property
    def goal_index(self) -> int:
        return self.goal_gate.goal_index

    def _on_goal(self, msg: String) -> None:
        self._guard("a goal assignment", self._goal, msg.data)

    def _goal(self, text: str) -> None:
        goal = decode_goal(text, self.robot, self.key)
        if isinstance(goal, Rejection):
            self._reject("a goal assignment", goal)
            return
        if self.grid is None:
            self.pending_goal = goal  # checked once the map is pinned
            return
        self._goal_checked(goal)

    def _goal_checked(self, goal: dict) -> None:
        verdict = self.goal_gate.check(goal, self.grid)
        if verdict is not None:
            self._reject("a goal assignment", verdict)


def watch_collections(warn, slow_s: float = 0.05) -> None:
    """Log every cyclic garbage collection of this process that takes longer than ``slow_s``
    (it stops every thread, the searches included)."""
    import gc

    started = [0.0]

    def on_gc(phase, info):
        if phase == "start":
            started[0] = time.perf_counter()
        elif time.perf_counter() - started[0] > slow_s:
            warn(f"garbage collection of generation {info['generation']} took "
                 f"{1000 * (time.perf_counter() - started[0]):.0f} ms ({info['collected']} objects freed)")

    gc.callbacks.append(on_gc)


def parse_robots(spec: str) -> list[int]:
    """``"0-3,7"`` -> ``[0, 1, 2, 3, 7]``; ValueError naming ``--robots`` and the bad part."""
    return parse_int_ranges(spec, "--robots")


def main(args=None) -> int:
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog="planner", description="planner node(s) of the mats_ros fleet")
    parser.add_argument("--robots", help="host these robots in this process, e.g. 0-15 (default: one node, "
                                         "robot from the 'robot' parameter)")
    opts = parser.parse_args(remove_ros_args(argv)[1:])
    nodes: list[PlannerNode] = []
    loops: list[DecisionLoop] = []

    def build() -> list[PlannerNode]:
        shared = SharedMaps()
        robots = parse_robots(opts.robots) if opts.robots else [None]
        by_robot: dict[int, PlannerNode] = {}
        loop = DecisionLoop(len(robots), lambda d: by_robot[d.robot].send(d))
        loops.append(loop)
        nodes.extend([PlannerNode(robot=r, shared=shared, loop=loop) for r in robots])
        loop.warn = nodes[0].get_logger().warning
        watch_collections(loop.warn)
        by_robot.update((n.robot, n) for n in nodes)
        # Moves decided before their writer matched a reader wait in an outbox; retry them here.
        nodes[0].create_timer(0.02, lambda: [n.flush() for n in nodes if n.outbox is not None])
        nodes[0].create_timer(1.0, lambda: [n.log_counts() for n in nodes])
        return nodes

    def run(executor) -> int:
        loops[0].start()
        return spin_forever(executor)

    def close() -> None:
        if loops:
            loops[0].stop()
            if nodes:
                nodes[0].get_logger().info(f"planner process: {loops[0].summary()}")
        for node in nodes:
            node.log_counts(force=True)

    return run_nodes("planner", build, argv, run=run, close=close)


if __name__ == "__main__":
    sys.exit(main())
