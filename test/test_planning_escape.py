"""Jam escape (:mod:`mats_ros.core.escape`): a robot that has made no progress toward its goal for
``escape_after`` steps heads for the least crowded cell it can reach around the robots it sees,
for at most ``escape_hold`` steps, until it stands there or gets closer to its goal than ever.
Off by default (``escape_after = 0``): every planner decides as before.
"""

from __future__ import annotations

import numpy as np
import pytest

from mats_ros.core.distances import CostToGo
from mats_ros.core.escape import StallWatch, escape_cell
from mats_ros.core.maps import parse_pogema_text
from mats_ros.core.observation import Observation
from mats_ros.planning.evaluators import ShortestPathEvaluator
from mats_ros.planning.mats_lp import MatsLpPlanner
from mats_ros.planning.mcts import MatsLpConfig
from mats_ros.planning.registry import make_planner

# a dead-end corridor (row 1, columns 0-5) opening on a 3 x 3 room (columns 6-8)
CORRIDOR = ("######..." "\n"
            "........." "\n"
            "######...")


def obs(t, pos, goal, others=(), k=0):
    return Observation(0, t, pos, goal, k, tuple((o, o) for o in others), 5)


def test_a_robot_facing_another_in_a_corridor_escapes_backwards_to_the_emptiest_cell():
    grid = parse_pogema_text(CORRIDOR)
    # robot at (1, 3) heading east, a robot at (1, 4) in its way, two robots in the room
    cell = escape_cell(grid, (1, 3), [(1, 4), (1, 7), (0, 7)], radius=3)
    assert cell == (1, 1)  # behind it, two moves back: the nearest cell with nobody within 2
    assert escape_cell(grid, (1, 3), [(1, 4), (1, 7), (0, 7)], radius=1) == (1, 2)


def test_ties_go_to_the_nearer_cell_then_the_one_nearer_the_goal():
    grid = parse_pogema_text("....." "\n" "....." "\n" ".....")
    # no robot in sight: every cell is as empty; the nearest ones (1 move) tie on the crowd
    field = CostToGo(grid).field((1, 4))
    assert escape_cell(grid, (1, 2), [], radius=2, goal_field=field) == (1, 3)
    assert escape_cell(grid, (1, 2), [], radius=2) == (0, 2)  # no goal: row-major


def test_a_robot_walled_in_by_robots_has_no_escape():
    grid = parse_pogema_text(CORRIDOR)
    assert escape_cell(grid, (1, 3), [(1, 2), (1, 4)], radius=5) is None


def test_the_watch_escapes_after_the_stall_and_holds_the_cell_until_reached():
    grid = parse_pogema_text(CORRIDOR)
    goal, blocker = (1, 8), (1, 4)
    watch = StallWatch(grid, after=3, radius=3, hold=8)
    d = CostToGo(grid).distance((1, 3), goal)
    got = [watch.update(obs(t, (1, 3), goal, [blocker]), d) for t in range(4)]
    assert got == [None, None, None, (1, 1)]  # 3 steps without progress, then the escape
    assert watch.escapes == 1
    # kept while walking back (the distance grows), dropped on arrival
    assert watch.update(obs(4, (1, 2), goal, [blocker]), d + 1) == (1, 1)
    assert watch.update(obs(5, (1, 1), goal, [blocker]), d + 2) is None
    assert watch.stalled == 0


def test_progress_or_a_new_goal_ends_the_escape_and_the_hold_caps_it():
    grid = parse_pogema_text(CORRIDOR)
    goal = (1, 8)
    watch = StallWatch(grid, after=1, radius=3, hold=2)
    assert watch.update(obs(0, (1, 3), goal, [(1, 4)]), 5) is None
    assert watch.update(obs(1, (1, 3), goal, [(1, 4)]), 5) == (1, 1)
    assert watch.update(obs(2, (1, 4), goal), 4) is None  # closer than ever: back to the path
    assert watch.update(obs(3, (1, 4), goal, [(1, 5)]), 4) == (1, 2)
    assert watch.update(obs(4, (1, 4), goal, [(1, 5)], k=1), 4) is None  # a new goal
    watch = StallWatch(grid, after=1, radius=3, hold=2)
    watch.update(obs(0, (1, 3), goal, [(1, 4)]), 5)
    assert [watch.update(obs(t, (1, 3), goal, [(1, 4)]), 5) for t in range(1, 4)] == [(1, 1), (1, 1), None]


@pytest.mark.parametrize("field,value", [("after", 0), ("radius", 0), ("hold", -1), ("after", 2.5), ("hold", True)])
def test_bad_watch_settings_are_refused_by_name(field, value):
    grid = parse_pogema_text(CORRIDOR)
    kwargs = {"after": 4, "radius": 3, "hold": 4, field: value}
    with pytest.raises(ValueError, match=field):
        StallWatch(grid, **kwargs)


def test_a_stalled_guided_planner_steers_its_imdp_for_the_escape_cell():
    grid = parse_pogema_text(CORRIDOR)
    cfg = MatsLpConfig(expansions=20, guidance="congestion", escape_after=2, escape_radius=3)
    planner = MatsLpPlanner(grid, 0, cfg, np.random.default_rng(0), evaluator=ShortestPathEvaluator())
    goal = (1, 8)
    for t in range(3):
        planner.decide(obs(t, (1, 3), goal, [(1, 4)]))
    assert planner.last_subgoal == (1, 1)
    assert planner.last_model.feature_goals[0] == (1, 1)
    # off (the default): the subgoal stays on the path to the goal
    plain = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=20, guidance="congestion"), np.random.default_rng(0),
                          evaluator=ShortestPathEvaluator())
    for t in range(3):
        plain.decide(obs(t, (1, 3), goal, [(1, 4)]))
    assert plain.last_subgoal == (1, 6)


def test_a_stalled_follower_ct_points_its_network_at_the_escape_cell():
    grid = parse_pogema_text(CORRIDOR)
    planner = make_planner("follower-ct", grid, 0, {"escape_after": 2, "escape_radius": 3, "lookahead": 3})
    goal = (1, 8)
    targets = [planner._inputs(obs(t, (1, 3), goal, [(1, 4)]))[0] for t in range(3)]
    assert targets[:2] == [(1, 6), (1, 6)] and targets[2] == (1, 1)


@pytest.mark.parametrize("name,key,value", [("mats-lp-congestion", "escape_after", -1),
                                            ("mats-lp", "escape_after", 8),
                                            ("mats-lp-congestion", "escape_radius", 0),
                                            ("follower-ct", "escape_hold", 0),
                                            ("follower-ct", "escape_after", 1.5)])
def test_bad_escape_options_are_refused_by_name(name, key, value):
    grid = parse_pogema_text(CORRIDOR)
    with pytest.raises(ValueError, match=key):
        make_planner(name, grid, 0, {key: value})


def test_an_episode_reports_its_escapes_only_when_the_escape_is_on():
    from mats_ros.eval.runner import run_episode

    grid = parse_pogema_text(CORRIDOR)
    on = run_episode(grid, 6, 0, "follower-ct", steps=24, planner_config={"escape_after": 2})
    off = run_episode(grid, 6, 0, "follower-ct", steps=24)
    assert on.summary()["escapes"] >= 1
    assert "escapes" not in off.summary()
