"""The greedy baseline, the in-process runner and the bench command."""

import json
import subprocess
import sys

import numpy as np

from mats_ros.core.grid import GridMap
from mats_ros.core.maps import load_map, parse_pogema_text
from mats_ros.core.observation import Observation
from mats_ros.eval.runner import run_episode
from mats_ros.planning.registry import make_planner


def test_greedy_steps_along_the_shortest_path_and_waits_when_blocked():
    grid = parse_pogema_text("....\n.##.\n....")
    planner = make_planner("greedy", grid, 0, {}, np.random.default_rng(0))
    alone = Observation(0, 0, (0, 0), (0, 3), 0, ())
    assert planner.act(alone) == 4  # right
    blocked = Observation(0, 0, (0, 0), (0, 3), 0, (((0, 1), (0, 0)),))
    assert planner.act(blocked) == 0  # the only shortest move is occupied
    # two shortest moves: the seeded tie-break picks among them, never a detour
    choices = {make_planner("greedy", grid, 0, {}, np.random.default_rng(s)).act(
        Observation(0, 0, (0, 0), (2, 3), 0, ())) for s in range(20)}
    assert choices == {2, 4}


def test_greedy_alone_reaches_goals_at_the_shortest_path_rate():
    grid = GridMap("line", np.zeros((1, 6), dtype=bool))
    result = run_episode(grid, 1, 0, "greedy", steps=100)
    assert result.goals_reached >= 100 // 5  # at most 5 steps between any two cells of a 1x6 line


def test_runner_is_deterministic_and_records_the_trajectory():
    grid = load_map("random-16-10-0")
    a = run_episode(grid, 16, 3, "greedy", steps=40, record=True)
    b = run_episode(grid, 16, 3, "greedy", steps=40, record=True)
    assert a.positions.shape == (41, 16, 2)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.throughput == a.goals_reached / 40


def test_bench_command_prints_one_json_object():
    out = subprocess.run([sys.executable, "-m", "mats_ros.cli", "bench", "--map", "warehouse", "--agents", "16",
                          "--seed", "0", "--steps", "32", "--planner", "greedy", "--json"],
                         capture_output=True, text=True, check=True)
    record = json.loads(out.stdout)
    for key in ("map", "agents", "seed", "steps", "planner", "throughput", "goals_reached", "ms_per_decision", "wall_s"):
        assert key in record
    assert record["agents"] == 16 and record["planner"] == "greedy"


def test_bench_command_reports_bad_input_clearly():
    out = subprocess.run([sys.executable, "-m", "mats_ros.cli", "bench", "--map", "nowhere", "--planner", "greedy"],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "unknown map 'nowhere'" in out.stderr
    out = subprocess.run([sys.executable, "-m", "mats_ros.cli", "bench", "--map", "warehouse", "--planner", "nope"],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "unknown planner 'nope'" in out.stderr
