"""Congestion-aware guidance inside MATS-LP (``guidance="congestion"``, ``mats-lp-congestion``).

The planning robot counts the robots it has seen per cell, re-plans a congestion-aware path every
decision and steers its IMDP toward the path cell ``lookahead`` ahead: the cost channel of its
network input points there and (``progress="subgoal"``) its progress reward is measured there,
while its progress signal keeps its stagnation toward the real goal. The default config is the
paper's (the golden test holds its decisions bit for bit).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from mats_ros.core.distances import CostToGo
from mats_ros.core.grid import GridMap
from mats_ros.core.maps import load_map, parse_pogema_text
from mats_ros.core.observation import Observation
from mats_ros.core.congestion import CongestionPaths
from mats_ros.planning.evaluators import ShortestPathEvaluator
from mats_ros.planning.imdp import Imdp, MapContext
from mats_ros.planning.mats_lp import MatsLpPlanner, config_from_options
from mats_ros.planning.mcts import MatsLpConfig
from mats_ros.planning.registry import make_planner, planner_names
from mats_ros.policy.features import progress_signal
from test_planning_mats_lp import trajectory  # the same fleet loop, unguided there

# 3 x 7: a short way along the top row, a long way round the bottom
RING = "......." "\n" ".#####." "\n" "......."
RIGHT, DOWN, UP, LEFT, WAIT = 4, 2, 1, 3, 0
NORM = "window"  # the hand-checkable evaluators' normalisation


def obs(t, pos, goal, others=(), k=0):
    return Observation(0, t, pos, goal, k, tuple(others), 5)


def ring():
    grid = parse_pogema_text(RING)
    return grid, MapContext(grid, CostToGo(grid), 5)


def guided_planner(grid, **options):
    cfg = MatsLpConfig(expansions=30, guidance="congestion", **options)
    return MatsLpPlanner(grid, 0, cfg, np.random.default_rng(0), evaluator=ShortestPathEvaluator())


def centre_and_best_neighbour(features: np.ndarray) -> tuple[float, tuple[int, int]]:
    """``(progress signal, window offset of the neighbour with the highest cost value)``."""
    cost = features[1].copy()
    r = cost.shape[0] // 2
    centre = float(cost[r, r])
    best, best_val = None, -np.inf
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        if cost[r + dr, r + dc] > best_val:
            best, best_val = (dr, dc), cost[r + dr, r + dc]
    return centre, best


# ----------------------------------------------------------------------------- the planner

def test_a_robot_that_has_seen_its_shortest_way_crowded_steers_for_the_detour_subgoal():
    grid = parse_pogema_text(RING)
    guided = guided_planner(grid)
    plain = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=30), np.random.default_rng(0),
                          evaluator=ShortestPathEvaluator())
    assert guided.act(obs(0, (0, 0), (0, 6))) == RIGHT      # nothing seen yet: the top row
    assert guided.last_subgoal == (0, 3)
    for t in range(1, 10):  # a robot keeps standing on (0, 3), the middle of the short way
        o = obs(t, (0, 0), (0, 6), [((0, 3), (0, 3))])
        a_guided, a_plain = guided.act(o), plain.act(o)
    assert guided.last_path[:4] == [(0, 0), (1, 0), (2, 0), (2, 1)]
    assert guided.last_subgoal == (2, 1)                     # lookahead 3 along the detour
    assert a_guided == DOWN and a_plain == RIGHT
    model = guided._model(o)
    assert model.feature_goals[0] == (2, 1) and model.goals[0] == (0, 6)
    # a new goal assignment forgets the sightings: the top row again
    guided.act(obs(10, (0, 0), (0, 6), k=1))
    assert guided.last_subgoal == (0, 3)


def test_lookahead_and_dynamic_weight_shape_the_subgoal():
    grid = parse_pogema_text(RING)
    crowded = [((0, 3), (0, 3))]
    p = guided_planner(grid, lookahead=1)
    for t in range(10):
        p._model(obs(t, (0, 0), (0, 6), crowded))
    assert p.last_subgoal == (1, 0)
    p = guided_planner(grid, lookahead=100)                  # beyond the path: the goal itself
    p._model(obs(0, (0, 0), (0, 6)))
    assert p.last_subgoal == (0, 6)
    p = guided_planner(grid, dynamic_weight=0.0)             # sightings ignored: the short way
    for t in range(10):
        p._model(obs(t, (0, 0), (0, 6), crowded))
    assert p.last_subgoal == (0, 3)


def test_a_parked_robot_turns_the_subgoal_onto_the_detour_sooner_than_sightings_do():
    grid = parse_pogema_text(RING)
    crowded = [((0, 3), (0, 3))]
    parked, plain = guided_planner(grid, parked_after=3), guided_planner(grid)
    subgoals = []
    for t in range(3):
        parked._model(obs(t, (0, 0), (0, 6), crowded))
        plain._model(obs(t, (0, 0), (0, 6), crowded))
        subgoals.append((parked.last_subgoal, plain.last_subgoal))
    assert subgoals == [((0, 3), (0, 3)), ((0, 3), (0, 3)), ((2, 1), (0, 3))]
    assert MatsLpConfig().parked_after == 0 and make_planner("mats-lp-congestion", grid, 0, {}).parked is None


def test_lanes_steer_the_subgoal_onto_the_row_that_runs_the_robots_way():
    grid = GridMap("two-rows", np.zeros((2, 9), dtype=bool))
    # row 1 is a westbound lane: eastward, the path climbs to row 0 (eastbound) and the
    # subgoal 3 cells along it lies there; westward, row 1 itself is the way
    east = guided_planner(grid, lanes=1.0)
    east._model(obs(0, (1, 0), (1, 8)))
    assert east.last_subgoal[0] == 0 and east.paths.lanes == 1.0
    west = guided_planner(grid, lanes=1.0)
    west._model(obs(0, (1, 8), (1, 0)))
    assert west.last_subgoal == (1, 5)
    plain = guided_planner(grid)
    plain._model(obs(0, (1, 0), (1, 8)))
    assert plain.last_subgoal == (1, 3)


def test_guide_others_static_gives_the_other_robots_their_static_path_subgoal():
    grid = load_map("random-16-0-0")
    here, other, other_goal = (5, 5), (5, 7), (5, 14)
    p = guided_planner(grid, guide_others="static", lookahead=3)
    model = p._model(obs(0, here, (12, 5), [(other, other_goal)]))
    assert model.goals[1] == other_goal
    sub = p.paths.static_step_ahead(other, other_goal, 3)
    assert model.feature_goals[1] == sub and CostToGo(grid).distance(other, sub) in (1, 3)
    plain_others = guided_planner(grid)._model(obs(0, here, (12, 5), [(other, other_goal)]))
    assert plain_others.feature_goals[1] == other_goal


@pytest.mark.parametrize("options", [{}, {"guide_others": "static"}, {"progress": "goal"}, {"parked_after": 2}])
def test_guided_lockstep_batch_decides_exactly_as_act(options):
    grid = load_map("random-16-15-1")
    cfg = MatsLpConfig(expansions=25, guidance="congestion", **options)
    runs = [trajectory(grid, 10, 3, 6, cfg, batched)[0] for batched in (False, True)]
    np.testing.assert_array_equal(runs[0], runs[1])
    assert (runs[0][-1] != runs[0][0]).any()


# ----------------------------------------------------------------------------- the IMDP

def test_subgoal_progress_rewards_the_subgoal_and_keeps_the_goal_stagnation_in_the_signal():
    grid, ctx = ring()
    # robot 0 at (0, 0), goal (0, 6) at distance 6, best so far 4: 2 steps of stagnation
    robots = [((0, 0), (0, 6))]
    plain = Imdp(ctx, robots, d_best_self=4)
    model = Imdp(ctx, robots, d_best_self=4, subgoals=[(2, 1)], progress="subgoal")
    assert model.guided and model.root.d_best == (3,)        # the subgoal's distance
    f_plain = ctx.features(plain.situation_keys(plain.root, [0]), NORM)[0]
    f_model = ctx.features(model.situation_keys(model.root, [0]), NORM)[0]
    c_plain, toward_plain = centre_and_best_neighbour(f_plain)
    c_model, toward_model = centre_and_best_neighbour(f_model)
    assert toward_plain == (0, 1) and toward_model == (1, 0)   # right vs down
    assert c_model == c_plain == pytest.approx(float(progress_signal(6, 4)))
    s1, r, newly = model.step(model.root, (DOWN,))
    assert r == pytest.approx(0.1) and newly == ()
    s2, r, _ = model.step(s1, (DOWN,))
    s3, r3, newly = model.step(s2, (RIGHT,))                  # on the subgoal: paid, still in play
    assert r == pytest.approx(0.1) and r3 == pytest.approx(0.1) and newly == () and s3.frozen == (False,)
    s4, r, _ = model.step(s3, (RIGHT,))                      # past it: nothing more
    assert r == 0.0
    # a step closer to the subgoal keeps the signal's stagnation at the root's 2 steps
    c1, _ = centre_and_best_neighbour(ctx.features(model.situation_keys(s1, [0]), NORM)[0])
    assert c1 == pytest.approx(float(progress_signal(6, 4)))


def test_goal_progress_rewards_the_goal_and_shows_follower_ct_inputs():
    grid, ctx = ring()
    robots = [((0, 0), (0, 6))]
    model = Imdp(ctx, robots, d_best_self=4, subgoals=[(2, 1)], progress="goal")
    assert model.root.d_best == (4,)                         # the goal's, as the paper
    s1, r, _ = model.step(model.root, (DOWN,))               # away from the goal: no reward
    assert r == 0.0
    _, r, _ = model.step(model.root, (RIGHT,))               # (0, 1): distance 5, not below 4
    assert r == 0.0
    key = model.situation_keys(model.root, [0])[0]
    # follower-ct's inputs: target = the subgoal, d_best' = d_sub - (d_far - d_best_far)
    assert key[0] == ctx.flat((2, 1)) and key[2] == 3 - (6 - 4)
    centre, toward = centre_and_best_neighbour(ctx.features([key], NORM)[0])
    assert toward == (1, 0) and centre == pytest.approx(float(progress_signal(6, 4)))


def test_a_subgoal_equal_to_the_goal_or_none_is_the_papers_imdp():
    grid, ctx = ring()
    robots = [((0, 2), (0, 4)), ((0, 5), (0, 0))]
    plain = Imdp(ctx, robots, d_best_self=2)
    for subgoals in ([None, None], [(0, 4), None], [(0, 4), (0, 0)]):
        model = Imdp(ctx, robots, d_best_self=2, subgoals=subgoals)
        assert not model.guided and model.root == plain.root
        assert model.situation_keys(model.root, [0, 1]) == plain.situation_keys(plain.root, [0, 1])
        s, r, newly = model.step(model.root, (RIGHT, LEFT))
        assert (s, r, newly) == plain.step(plain.root, (RIGHT, LEFT))
    with pytest.raises(ValueError, match="one entry per robot"):
        Imdp(ctx, robots, d_best_self=2, subgoals=[None])
    with pytest.raises(ValueError, match="progress must be one of"):
        Imdp(ctx, robots, d_best_self=2, progress="far")


# ----------------------------------------------------------------------------- static subgoal

def test_static_step_ahead_walks_an_optimal_static_path():
    grid = parse_pogema_text(RING)
    paths = CongestionPaths(grid)
    assert paths.static_step_ahead((0, 0), (0, 6), 3) == (0, 3)
    assert paths.static_step_ahead((0, 0), (0, 6), 50) == (0, 6)
    assert paths.static_step_ahead((0, 6), (0, 6), 3) == (0, 6)
    grid = load_map("random-16-20-1")
    paths = CongestionPaths(grid)
    ctg = CostToGo(grid)
    rng = np.random.default_rng(1)
    free = np.argwhere(grid.free)
    for _ in range(60):
        start, goal = (tuple(int(x) for x in free[i]) for i in rng.choice(len(free), 2, replace=False))
        h = paths.heuristic(goal)
        if not np.isfinite(h[start]):
            assert paths.static_step_ahead(start, goal, 3) == start
            continue
        k = int(rng.integers(1, 6))
        cell = paths.static_step_ahead(start, goal, k)
        assert ctg.distance(start, cell) <= k
        # on an optimal static path: the way there plus the rest is the optimum
        assert paths.path_cost(paths.path(start, cell)) + h[cell] == pytest.approx(h[start])


# ----------------------------------------------------------------------------- config

def test_the_default_is_the_papers_target_and_the_variant_is_registered():
    assert MatsLpConfig().guidance == "shortest"
    grid = parse_pogema_text(RING)
    p = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=5), np.random.default_rng(0), evaluator=ShortestPathEvaluator())
    assert not p._model(obs(0, (0, 0), (0, 6), [((0, 3), (0, 3))])).guided
    assert "mats-lp-congestion" in planner_names()
    q = make_planner("mats-lp-congestion", grid, 0, {"expansions": "8", "lookahead": "2", "guide_others": "static"})
    assert (q.config.guidance, q.config.lookahead, q.config.guide_others, q.config.progress) == \
        ("congestion", 2, "static", "subgoal")
    # the guided planner's IMDP is smaller than the paper's (radius 3, not 5); an option restores it
    assert (MatsLpConfig().imdp_radius, q.config.imdp_radius) == (5, 3)
    assert make_planner("mats-lp-congestion", grid, 0, {"imdp_radius": "5"}).config.imdp_radius == 5
    assert make_planner("mats-lp", grid, 0, {}).config.imdp_radius == 5
    # the lanes variant is the guided planner plus lanes; without it there are none
    lanes = make_planner("mats-lp-lanes", grid, 0, {}).config
    assert (lanes.guidance, lanes.imdp_radius, lanes.lanes) == ("congestion", 3, 2.0)
    assert (q.config.lanes, make_planner("mats-lp-lanes", grid, 0, {"lanes": "0"}).config.lanes) == (0.0, 0.0)
    c = config_from_options({"guidance": "congestion", "dynamic_weight": "0.5", "progress": "goal"})
    assert (c.dynamic_weight, c.progress) == (0.5, "goal")


@pytest.mark.parametrize("field, value, message", [
    ("guidance", "fastest", "one of ('shortest', 'congestion')"),
    ("lookahead", 0, "an integer >= 1"),
    ("lookahead", 2.5, "an integer >= 1"),
    ("dynamic_weight", -1.0, "a number >= 0"),
    ("dynamic_weight", float("nan"), "a number >= 0"),
    ("lanes", -1.0, "a number >= 0"),
    ("lanes", float("inf"), "a number >= 0"),
    ("guide_others", "all", "one of ('goal', 'static')"),
    ("progress", "far", "one of ('subgoal', 'goal')"),
    ("parked_after", -1, "an integer >= 0"),
    ("parked_after", 3, "0 unless guidance is 'congestion'"),
    ("parked_weight", -2.0, "a number >= 0"),
])
def test_guidance_options_are_validated_by_name(field, value, message):
    with pytest.raises(ValueError, match=re.escape(f"MatsLpConfig.{field} must be {message}")):
        MatsLpConfig(**{field: value})
