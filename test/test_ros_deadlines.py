"""The step deadline over real DDS: planners that answer in time whatever their search costs,
and a world that keeps serving while its fleet moves (real processes, loopback-only DDS)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mats_ros.core.actions import WAIT
from mats_ros.core.maps import load_map
from mats_ros.core.world import LifelongWorld
from mats_ros.eval.runner import planner_rng, run_episode
from mats_ros.planning.registry import make_planner
from mats_ros.ros.dds import domain_id_for
from mats_ros.ros.fleet_processes import FleetRun
from mats_ros.ros.scenario import Scenario

import support_fleets
from test_ros_fleet_dds import LineReader, WorldWatch

HERE = Path(__file__).resolve().parent


@pytest.fixture
def fleet_run(tmp_path):
    runs, extra = [], []

    def make(scenario: Scenario, domain_base: int) -> FleetRun:
        run = FleetRun(scenario, domain_id=domain_id_for(domain_base, os.getpid()), workdir=tmp_path / f"run{len(runs)}")
        run.env["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE), run.env.get("PYTHONPATH", "")) if p)
        runs.append(run)
        return run

    make.extra = extra
    yield make
    for run in runs:
        for p in extra:
            if p.poll() is None:
                run.stop(p, grace_s=3.0)
        run.stop_all(grace_s=3.0)
        assert all(p.poll() is not None for p in run.processes), "a fleet process outlived its test"


def spawn(run: FleetRun, args: list[str], log: str, stdout=None) -> subprocess.Popen:
    return run._spawn([sys.executable, *args], log, stdout=stdout)


def test_a_process_with_a_slow_search_answers_every_step_before_the_deadline(fleet_run, tmp_path):
    """8 robots in one process, an evaluator 4 ms slower per call than the real one (a 250-expansion
    search would take seconds), a 0.3 s deadline: no move is missed, the searches were cut short,
    and goal callbacks ran while the searches were busy."""
    sc = Scenario(map="warehouse", robots=8, seed=3, steps=12, deadline_s=0.3, planner="slow-mats-lp")
    run = fleet_run(sc, domain_base=31)
    log = tmp_path / "slow_planner.json"
    planners = spawn(run, [str(HERE / "support_slow_planner.py"), str(log), "--robots", "0-7",
                           "--ros-args", "--params-file", str(run.params_file)], "planner_0-7.log")
    run.planners.append(planners)
    probe = spawn(run, [str(HERE / "support_probe.py"), "goals", "3", "200", "120"], "probe.log", stdout=subprocess.PIPE)
    fleet_run.extra.append(probe)
    assert LineReader(probe.stdout).next_json(timeout=90) == {"matched": True}  # the flood reaches the planner
    world = run.start_world()
    watch = WorldWatch(world, run.workdir / "world.log")
    watch.until(lambda: watch.final is not None, timeout=120)
    assert world.wait(timeout=30) == 0
    final = watch.final
    assert final["step"] == 12 and final["missed_moves"] == 0, final["missed_by_robot"]
    assert final["rejected"].get("late_move", 0) == 0
    assert final["expansions"]["count"] == 8 * 12
    assert final["expansions"]["median"] < 250  # the deadline, not the expansion cap, ended the searches

    run.stop(planners)
    record = json.loads(log.read_text())
    busy = np.array(record["busy"])
    goals = np.array(record["goal_callbacks"])
    assert len(busy) > 20 and len(goals) > 100
    during = [(busy[:, 0] < t) & (t < busy[:, 1]) for t in goals]
    assert sum(bool(d.any()) for d in during) >= 10  # served while an evaluator call was in flight


def test_the_world_serves_topics_while_its_fleet_moves_and_gives_up_on_robots_that_never_confirm(fleet_run):
    """A fleet whose moves take 0.2 s and whose robot 2 never confirms at steps 3-5: /fleet/metrics
    heartbeats say `moving` during motion, each silent step ends at the motion timeout with robot 2
    counted as having waited, and the trajectory is the in-process one with those three moves held."""
    sc = Scenario(map="random-12-10-0", robots=4, seed=2, steps=10, deadline_s=0, planner="greedy")
    run = fleet_run(sc, domain_base=71)
    probe = spawn(run, [str(HERE / "support_probe.py"), "metrics", "120"], "probe.log", stdout=subprocess.PIPE)
    fleet_run.extra.append(probe)
    seen = LineReader(probe.stdout)
    world = run.start_world({"fleet_adapter": "support_fleets:make_slow_fleet", "motion_timeout_s": 0.6,
                             "heartbeat_s": 0.05})
    watch = WorldWatch(world, run.workdir / "world.log")
    # the world steps only once its planners are up: start them when the probe sees the world
    early = []  # metrics the probe printed before it announced the match (heartbeats while idle)
    while (m := seen.next_json(timeout=90)) != {"matched": True}:
        assert m is not None, "the probe ended before it saw the world"
        early.append(m)
    run.start_planners(0, 3)
    watch.until(lambda: watch.final is not None, timeout=120)
    assert world.wait(timeout=30) == 0
    assert watch.final["unconfirmed_moves"] == 3
    assert watch.final["motion_ms"]["median"] >= 1000 * support_fleets.MOVE_S

    heartbeats = [m for m in early if "phase_ms" in m]
    while True:
        try:
            m = seen.next_json(timeout=5)
        except TimeoutError:
            break
        if m is None or m.get("final"):
            break
        if "phase_ms" in m:
            heartbeats.append(m)
    moving = [m for m in heartbeats if m["phase"] == "moving"]
    assert len(moving) >= 3 and {m["step"] for m in moving} >= set(support_fleets.SILENT_STEPS)

    grid = load_map(sc.map)
    world_ref = LifelongWorld.for_map(grid, sc.robots, sc.seed, sc.steps, sc.obs_radius)
    planners = [make_planner("greedy", grid, i, {}, planner_rng(sc.seed, i)) for i in range(sc.robots)]
    expected = [world_ref.positions.copy()]
    while not world_ref.done:
        actions = np.array([p.act(o) for p, o in zip(planners, world_ref.observe())])
        if world_ref.t in support_fleets.SILENT_STEPS:
            actions[support_fleets.SILENT_ROBOT] = WAIT
        world_ref.step(actions)
        expected.append(world_ref.positions.copy())
    got = json.loads(run.trajectory_file.read_text())
    assert np.array_equal(np.array(got["positions"]), np.stack(expected))
    executed = np.array(got["executed"])
    assert (executed[list(support_fleets.SILENT_STEPS), support_fleets.SILENT_ROBOT] == WAIT).all()


def test_the_world_asks_again_for_a_missing_move_and_a_planner_answers_a_repeat_with_the_same_bytes(fleet_run):
    """Deadline 0, 2 robots, robot 1's planner starts late: while step 0 is open the world
    publishes robot 1's observation again every reask_s (counted in ``reasked``); robot 0's
    observation replayed by a third process makes robot 0's planner publish its move again, and
    the world takes that byte-identical copy as nothing (``resent_moves``, not a rejection). The
    trajectory is the in-process one."""
    sc = Scenario(map="random-12-10-0", robots=2, seed=2, steps=6, deadline_s=0, planner="greedy")
    run = fleet_run(sc, domain_base=201)
    probe = spawn(run, [str(HERE / "support_probe.py"), "metrics", "120"], "probe.log", stdout=subprocess.PIPE)
    replay = spawn(run, [str(HERE / "support_probe.py"), "replay", "0", "0", "120"], "replay.log",
                   stdout=subprocess.PIPE)
    fleet_run.extra += [probe, replay]
    seen, replayed = LineReader(probe.stdout), LineReader(replay.stdout)
    world = run.start_world({"reask_s": 0.3, "start_timeout_s": 1.0, "heartbeat_s": 0.1})
    watch = WorldWatch(world, run.workdir / "world.log")
    while (m := seen.next_json(timeout=90)) != {"matched": True}:
        assert m is not None, "the probe ended before it saw the world"
    run.start_planners(0, 0)
    assert replayed.next_json(timeout=60) == {"replayed": 0}
    while True:  # step 0 waits for robot 1: the world keeps asking it, robot 0's copy was taken
        m = seen.next_json(timeout=60)
        assert m is not None and m["step"] == 0, m
        if m.get("reasked", 0) >= 3 and m.get("resent_moves", 0) >= 1:
            break
    run.start_planners(1, 1)
    watch.until(lambda: watch.final is not None, timeout=120)
    assert world.wait(timeout=30) == 0
    final = watch.final
    assert final["rejected_total"] == 0 and final["missed_moves"] == 0
    assert final["reasked"] >= 3 and final["resent_moves"] >= 1
    reference = run_episode(load_map(sc.map), sc.robots, sc.seed, sc.planner, sc.steps, record=True)
    positions = np.array(json.loads(run.trajectory_file.read_text())["positions"])
    assert np.array_equal(positions, reference.positions)
