"""The fleet over real DDS: world and planner nodes in separate processes, each test on its own
ROS domain with loopback-only Fast DDS and its own ROS_LOG_DIR. Every process is stopped at the
end, pass or fail.

Run as a script (``python test_ros_fleet_dds.py --hostile ...``) this file is the hostile
publisher of the fuzz test.
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()


@contextmanager
def helper_node(name: str):
    """rclpy initialised and a plain node ``name`` (no rosout, no parameter services) for a test's
    helper process (this file's hostile publisher, test_ros_fake_warehouse.py's task source).
    A SIGINT (KeyboardInterrupt) ends the block quietly; the node is destroyed and rclpy shut
    down at the end in every case."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node(name, enable_rosout=False, start_parameter_services=False)
    try:
        yield node
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


# ----------------------------------------------------------------------------- out-of-contract payloads

def hostile_payloads(robot: int, robots: int, k: int, stale_step):
    """The k-th hostile payload for ``robot_<robot>/move`` and the reason the world must give.

    Each payload breaks exactly one rule, and none can ever be a valid move of the open step.
    ``stale_step`` is a step the world has surely finished, or None (no stale payloads yet).
    """
    head = '"schema":"mats_ros/move","version":1'

    def mv(r=robot, s=10**6 + k, a=1, extra=""):
        return "{" + head + f',"robot":{json.dumps(r)},"step":{json.dumps(s)},"action":{json.dumps(a)}{extra}' + "}"

    cases = [
        ("malformed_json", "{" + head), ("malformed_json", "not json at all"), ("malformed_json", ""),
        ("malformed_json", mv(s=0).replace("}", ',"decision_ms":NaN}')), ("malformed_json", "[" * 2000),
        ("not_an_object", "[1,2,3]"), ("not_an_object", "null"), ("not_an_object", '"move"'),
        ("oversize", "{" + head + ',"pad":"' + "x" * 5000 + '"}'),
        ("wrong_schema", mv().replace('"schema":"mats_ros/move"', '"schema":"mats_ros/observation"')),
        ("wrong_schema", mv().replace('"schema":"mats_ros/move",', "")),
        ("wrong_version", mv().replace('"version":1', '"version":2')),
        ("wrong_version", mv().replace('"version":1', '"version":"1"')),
        ("missing_field", "{" + head + f',"robot":{robot},"step":0' + "}"),
        ("unexpected_field", mv(s=0, extra=',"speed":3')),
        ("wrong_type", mv(s=0, a="up")), ("wrong_type", mv(s=0.5)), ("wrong_type", mv(r=str(robot), s=0)),
        ("wrong_type", mv(s=0, a=None)),
        ("out_of_range", mv(s=-3)), ("out_of_range", mv(s=0, extra=',"decision_ms":-1')),
        ("non_finite", mv(s=0, extra=',"decision_ms":1e999')),
        ("illegal_action", mv(s=0, a=5)), ("illegal_action", mv(s=0, a=-1)), ("illegal_action", mv(s=0, a=42)),
        ("unknown_robot", mv(r=robots + 990, s=0)),
        ("wrong_robot", mv(r=(robot + 1) % robots, s=0)),
        ("future_step", mv()),
    ]
    if stale_step is not None:
        cases.append(("stale_step", mv(s=stale_step)))
    return cases[k % len(cases)]


BAD_OBSERVATIONS = ["{", "[]", '{"schema":"mats_ros/move","version":1}',
                    '{"schema":"mats_ros/observation","version":1,"robot":0}']


#: Hostile payloads per move topic in one burst (the world's move readers keep 4 samples).
BURST = 2


def hostile_main(robots: int, phase1: int, phase2: int) -> int:
    """Publish ``phase1`` payloads before stepping starts and ``phase2`` while the world steps."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64, String

    with helper_node("hostile") as node:
        deep = QoSProfile(depth=4000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        pubs = [node.create_publisher(String, f"/robot_{i}/move", deep) for i in range(robots)]
        obs_pubs = [node.create_publisher(String, f"/robot_{i}/observation", deep) for i in range(robots)]
        seen = {"metrics": None, "throughput": None}
        node.create_subscription(String, "/fleet/metrics",
                                 lambda m: seen.__setitem__("metrics", json.loads(m.data)), latched)
        node.create_subscription(Float64, "/fleet/throughput",
                                 lambda m: seen.__setitem__("throughput", m.data), latched)

        def spin_until(cond, timeout):
            end = time.monotonic() + timeout
            while not cond() and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            return cond()

        sent: dict[str, int] = {}

        def send(k):
            robot = k % robots
            m = seen["metrics"]
            stale = m["step"] - 1 if m is not None and m["step"] >= 1 else None
            reason, text = hostile_payloads(robot, robots, k // robots, stale)
            pubs[robot].publish(String(data=text))
            sent[reason] = sent.get(reason, 0) + 1

        if not spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), 30):
            print(json.dumps({"error": "the world's move subscriptions never matched"}), flush=True)
            return 1
        def taken():  # the world counted every payload sent so far
            return seen["metrics"] is not None and seen["metrics"]["rejected_total"] >= sum(sent.values())

        # Bursts of at most BURST per move topic, each once the world has counted the last: its
        # readers keep only a few samples (qos.MOVE_READER), and what DDS drops unseen no one can count.
        for k in range(phase1):
            send(k)
            if k % (BURST * robots) == BURST * robots - 1:
                spin_until(taken, 10)
        print(json.dumps({"phase1_sent": phase1}), flush=True)
        if not spin_until(lambda: seen["metrics"] is not None and seen["metrics"]["step"] >= 2, 60):
            print(json.dumps({"error": "the world never stepped"}), flush=True)
            return 1
        for k in range(phase1, phase1 + phase2):
            send(k)
            if k % (BURST * robots) == BURST * robots - 1:
                spin_until(taken, 10)
        for i, p in enumerate(obs_pubs):
            for text in BAD_OBSERVATIONS:
                p.publish(String(data=text))
        from rclpy.duration import Duration

        for p in pubs + obs_pubs:
            p.wait_for_all_acked(Duration(seconds=10))
        print(json.dumps({"sent": sent, "world_step_when_done": seen["metrics"]["step"]}), flush=True)
        spin_until(lambda: seen["metrics"] is not None and seen["metrics"]["final"], 120)
        spin_until(lambda: seen["throughput"] is not None
                   and abs(seen["throughput"] - seen["metrics"]["throughput"]) < 1e-6, 5)
        print(json.dumps({"final_seen": seen["metrics"], "throughput_seen": seen["throughput"]}), flush=True)
        return 0
    return 0  # stopped by SIGINT


if __name__ == "__main__" and "--hostile" in sys.argv:
    a = sys.argv[sys.argv.index("--hostile") + 1:]
    sys.exit(hostile_main(int(a[0]), int(a[1]), int(a[2])))


# ----------------------------------------------------------------------------- fixtures and helpers

import pytest  # noqa: E402

from mats_ros.core.maps import load_map  # noqa: E402
from mats_ros.eval.runner import run_episode  # noqa: E402
from mats_ros.ros.codecs import MOVE_REASONS, REASONS  # noqa: E402
from mats_ros.ros.dds import domain_id_for  # noqa: E402
from mats_ros.ros.fleet_processes import FleetRun  # noqa: E402
from mats_ros.ros.scenario import Scenario  # noqa: E402
from mats_ros.ros.step_collector import StepCollector  # noqa: E402


class LineReader:
    """Reads a child's stdout lines on a thread so waits can time out."""

    def __init__(self, stream):
        self.lines: queue.Queue = queue.Queue()
        self.thread = threading.Thread(target=self._pump, args=(stream,), daemon=True)
        self.thread.start()

    def _pump(self, stream):
        for line in stream:
            self.lines.put(line.decode() if isinstance(line, bytes) else line)
        self.lines.put(None)

    def next_json(self, timeout: float):
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError("no output in time")
            line = self.lines.get(timeout=left)
            if line is None:
                return None
            try:
                return json.loads(line)
            except ValueError:
                continue


class WorldWatch:
    """The world's per-step metrics lines, as they come."""

    def __init__(self, proc, log: Path | None = None):
        self.proc, self.log = proc, log
        self.reader = LineReader(proc.stdout)
        self.metrics: list[dict] = []
        self.final = None

    def until(self, cond, timeout: float) -> None:
        end = time.monotonic() + timeout
        while not cond():
            m = self.reader.next_json(max(0.01, end - time.monotonic()))
            if m is None:
                tail = self.log.read_text()[-3000:] if self.log is not None and self.log.exists() else ""
                raise AssertionError(f"the world's output ended early (exit code {self.proc.poll()}); "
                                     f"last steps seen {[x['step'] for x in self.metrics[-3:]]}, "
                                     f"final {self.final is not None}; world log tail:\n{tail}")
            if m.get("final"):
                self.final = m
            else:
                self.metrics.append(m)

    @property
    def step(self) -> int:
        return self.metrics[-1]["step"] if self.metrics else 0


def watch_to_the_end(world, timeout: float, log: Path | None = None) -> WorldWatch:
    """Watch the world process until its final metrics line (``timeout`` s) and a clean exit (0)."""
    watch = WorldWatch(world, log)
    watch.until(lambda: watch.final is not None, timeout=timeout)
    assert world.wait(timeout=30) == 0
    return watch


@pytest.fixture
def fleet_run(tmp_path, request):
    runs = []

    def make(scenario: Scenario, domain_base: int, authenticate: bool = True) -> FleetRun:
        run = FleetRun(scenario, domain_id=domain_id_for(domain_base, os.getpid()), workdir=tmp_path / f"run{len(runs)}",
                       authenticate=authenticate)
        runs.append(run)
        return run

    yield make
    for run in runs:
        run.stop_all(grace_s=3.0)
        assert all(p.poll() is not None for p in run.processes), "a fleet process outlived its test"


def load_trajectory(run: FleetRun) -> dict:
    return json.loads(run.trajectory_file.read_text())


def assert_no_collisions(positions: np.ndarray, grid) -> None:
    """``positions [T+1, N, 2]``: one cell per robot, unit moves onto free cells, no swaps."""
    for t in range(len(positions)):
        cells = [tuple(p) for p in positions[t]]
        assert len(set(cells)) == len(cells), f"two robots share a cell at step {t}"
        assert all(grid.is_free(r, c) for r, c in cells), f"a robot is on an obstacle at step {t}"
        if t:
            prev = [tuple(p) for p in positions[t - 1]]
            assert np.abs(positions[t] - positions[t - 1]).sum(axis=1).max() <= 1, f"a jump at step {t}"
            where = {c: i for i, c in enumerate(prev)}
            for i, c in enumerate(cells):
                j = where.get(c)
                assert j is None or j == i or cells[j] != prev[i], f"robots {i} and {j} swapped at step {t}"


# ----------------------------------------------------------------------------- 1. same trajectory as in process

def test_ros_fleet_reproduces_the_in_process_run_step_for_step(fleet_run):
    sc = Scenario(map="warehouse", robots=8, seed=5, steps=64, deadline_s=0, planner="greedy")
    run = fleet_run(sc, domain_base=11)
    run.start_planners(0, 3)
    run.start_planners(4, 7)
    watch = watch_to_the_end(run.start_world(), timeout=90)

    reference = run_episode(load_map("warehouse"), 8, 5, "greedy", 64, record=True)
    got = load_trajectory(run)
    positions = np.array(got["positions"])
    assert positions.shape == reference.positions.shape == (65, 8, 2)
    for t in range(65):
        assert np.array_equal(positions[t], reference.positions[t]), f"trajectories differ at step {t}"
    assert [m["step"] for m in watch.metrics] == list(range(1, 65))
    final = watch.final
    assert final["goals_reached"] == reference.goals_reached
    assert final["throughput"] == pytest.approx(reference.throughput, abs=1e-6)
    assert final["missed_moves"] == 0 and final["rejected_total"] == 0
    assert final["extra_writers"] == {}  # one writer per fleet topic: nobody else spoke
    assert final["decision_ms"]["count"] == 64 * 8


# ----------------------------------------------------------------------------- 2. a planner process dies

def test_world_keeps_stepping_when_a_planner_process_is_killed_and_replaced(fleet_run):
    steps, deadline = 40, 0.6
    sc = Scenario(map="random-16-10-1", robots=8, seed=1, steps=steps, deadline_s=deadline, planner="greedy")
    run = fleet_run(sc, domain_base=61)
    run.start_planners(0, 3)
    victim = run.start_planners(4, 7)
    world = run.start_world()
    watch = WorldWatch(world, run.workdir / "world.log")
    watch.until(lambda: watch.step >= 8, timeout=60)
    victim.kill()  # SIGKILL: no goodbye to DDS
    victim.wait(timeout=10)
    killed_at = watch.step
    watch.until(lambda: watch.step >= killed_at + 8, timeout=60)
    run.start_planners(4, 7)
    restarted_at = watch.step
    watch.until(lambda: watch.final is not None, timeout=90)
    assert world.wait(timeout=30) == 0

    final = watch.final
    assert final["step"] == steps
    missed = {int(k): v for k, v in final["missed_by_robot"].items()}
    assert set(missed) == {4, 5, 6, 7}, "only the killed process's robots miss moves"
    assert all(v >= 6 for v in missed.values())
    assert final["missed_moves"] == sum(missed.values())
    per_step = {m["step"]: m["missed_last_step"] for m in watch.metrics}
    assert per_step[killed_at + 4] == [4, 5, 6, 7]
    # the replacement picks up from the next observation: the last steps have no misses
    assert restarted_at + 5 < steps
    assert all(per_step[t] == [] for t in range(steps - 5, steps + 1))
    positions = np.array(load_trajectory(run)["positions"])
    assert positions.shape == (steps + 1, 8, 2)
    assert_no_collisions(positions, load_map("random-16-10-1"))
    assert final["throughput"] == pytest.approx(final["goals_reached"] / steps, abs=1e-6)
    assert final["goals_reached"] > 0


# ----------------------------------------------------------------------------- 3. a hostile publisher

def test_hostile_payloads_are_all_rejected_counted_and_change_nothing(fleet_run):
    robots, steps = 8, 256
    sc = Scenario(map="warehouse", robots=robots, seed=2, steps=steps, deadline_s=0, planner="greedy")
    run = fleet_run(sc, domain_base=111, authenticate=False)  # the payload checks, not the key
    world = run.start_world()
    watch = WorldWatch(world)
    run.start_planners(0, robots - 2)
    hostile = subprocess.Popen([sys.executable, str(HERE), "--hostile", str(robots), "600", "600"], env=run.env,
                               stdout=subprocess.PIPE, stderr=open(run.workdir / "hostile.log", "wb"),
                               stdin=subprocess.DEVNULL, start_new_session=True)
    run.planners.append(hostile)  # stopped with the fleet
    hostile_out = LineReader(hostile.stdout)
    assert hostile_out.next_json(timeout=60) == {"phase1_sent": 600}
    run.start_planners(robots - 1, robots - 1)  # the world may start stepping now
    report = hostile_out.next_json(timeout=90)
    assert "sent" in report, report
    seen = hostile_out.next_json(timeout=120)
    watch.until(lambda: watch.final is not None, timeout=120)
    assert world.wait(timeout=30) == 0
    assert hostile.wait(timeout=30) == 0

    sent = report["sent"]
    assert sum(sent.values()) == 1200
    assert report["world_step_when_done"] < steps, "the payloads must arrive during the run"
    assert set(sent) <= set(REASONS) and "stale_step" in sent
    final = watch.final
    assert final["rejected"] == sent
    assert final["rejected_total"] == 1200
    reference = run_episode(load_map("warehouse"), robots, 2, "greedy", steps, record=True)
    assert np.array_equal(np.array(load_trajectory(run)["positions"]), reference.positions)
    assert final["missed_moves"] == 0
    # what a subscriber saw on /fleet/metrics and /fleet/throughput over DDS
    assert seen["final_seen"] == {k: v for k, v in final.items()}
    assert seen["throughput_seen"] == pytest.approx(reference.throughput, abs=1e-6)


def test_every_hostile_payload_is_rejected_for_its_stated_reason_offline():
    robots = 8
    c = StepCollector(robots, deadline_s=0)
    c.open(0, 0.0)
    for _ in range(5):  # steps every robot answered: an old step number is stale, not late
        for r in range(robots):
            c.offer(r, json.dumps({"schema": "mats_ros/move", "version": 1, "robot": r, "step": c.step, "action": 0}), 0.0)
        c.close()
        c.open(c.current, 0.0)
    reasons = set()
    for k in range(robots * 40):
        robot = k % robots
        reason, text = hostile_payloads(robot, robots, k // robots, stale_step=c.current - 1)
        verdict = c.offer(robot, text, 0.0)
        assert getattr(verdict, "reason", None) == reason, (reason, text[:80], verdict)
        reasons.add(reason)
    assert c.answered == 0
    # bad_auth needs the run key: test_ros_hostile.py and test_ros_wiring_offline.py; bad_encoding is
    # a property of the serialised bytes: test_ros_hostile_decoders.py
    assert reasons == set(MOVE_REASONS) - {"duplicate_move", "late_move", "bad_auth", "bad_encoding"}


# ----------------------------------------------------------------------------- ros2-run style single nodes

def test_single_planner_nodes_started_like_ros2_run_drive_the_world(fleet_run):
    sc = Scenario(map="random-10-10-2", robots=2, seed=8, steps=16, deadline_s=0, planner="greedy")
    run = fleet_run(sc, domain_base=151)
    world = run.start_world()
    base = [sys.executable, "-m", "mats_ros.ros.planner_node", "--ros-args", "--params-file", str(run.params_file)]
    for extra in (["-r", "__ns:=/robot_0", "-p", "robot:=0"], ["-p", "robot:=1"]):  # namespaced, and bare
        run.planners.append(subprocess.Popen(base + extra, env=run.env, stdout=subprocess.DEVNULL,
                                             stderr=open(run.workdir / f"single{extra[-1]}.log", "wb"),
                                             start_new_session=True))
    watch_to_the_end(world, timeout=60)
    reference = run_episode(load_map("random-10-10-2"), 2, 8, "greedy", 16, record=True)
    assert np.array_equal(np.array(load_trajectory(run)["positions"]), reference.positions)


def test_mats_lp_planners_batched_per_process_decide_like_the_in_process_run(fleet_run):
    """The paper's planner: each planner process decides its robots together (act_batch, deadline 0)."""
    sc = Scenario(map="random-16-10-1", robots=6, seed=3, steps=8, deadline_s=0, planner="mats-lp")
    run = fleet_run(sc, domain_base=181)
    run.start_planners(0, 2)
    run.start_planners(3, 5)
    watch_to_the_end(run.start_world(), timeout=120)
    reference = run_episode(load_map("random-16-10-1"), 6, 3, "mats-lp", 8, record=True)
    assert np.array_equal(np.array(load_trajectory(run)["positions"]), reference.positions)
