"""The Follower-style planners: ``follower`` (a rule) and ``follower-ct`` (CostTracer toward the subgoal)."""

from __future__ import annotations

import numpy as np
import pytest

from mats_ros.core.instances import make_instance
from mats_ros.core.maps import load_map, parse_pogema_text
from mats_ros.core.observation import Observation
from mats_ros.core.world import LifelongWorld
from mats_ros.eval.runner import planner_rng, run_episode
from mats_ros.planning.cost_tracer_planner import CostTracerPlanner
from mats_ros.planning.follower import FollowerCTPlanner
from mats_ros.planning.registry import make_planner, planner_names
from mats_ros.policy.features import features_from_observations

RING = "......." "\n" ".#####." "\n" "......."
RIGHT, DOWN, UP, LEFT, WAIT = 4, 2, 1, 3, 0


def obs(t, pos, goal, others=(), k=0, radius=5):
    return Observation(0, t, pos, goal, k, tuple(others), radius)


def test_both_planners_are_registered_and_refuse_bad_options_by_name():
    assert {"follower", "follower-ct"} <= set(planner_names())
    grid = parse_pogema_text(RING)
    with pytest.raises(ValueError, match="dynamic_weight' must be a number >= 0"):
        make_planner("follower", grid, 0, {"dynamic_weight": "-1"})
    with pytest.raises(ValueError, match=r"yield_prob' must be a number in \[0, 1\]"):
        make_planner("follower", grid, 0, {"yield_prob": 2})
    for name in ("follower", "follower-ct"):
        with pytest.raises(ValueError, match=f"{name} config 'lanes' must be a number >= 0"):
            make_planner(name, grid, 0, {"lanes": -0.5})
        with pytest.raises(ValueError, match=f"{name} config 'parked_after' must be an integer >= 0"):
            make_planner(name, grid, 0, {"parked_after": -1})
        with pytest.raises(ValueError, match=f"{name} config 'parked_weight' must be a number >= 0"):
            make_planner(name, grid, 0, {"parked_weight": "-3"})
    with pytest.raises(ValueError, match="unknown config key.*lookahead"):
        make_planner("follower", grid, 0, {"lookahead": 2})
    with pytest.raises(ValueError, match="follower-ct config 'lookahead' must be an integer >= 1"):
        make_planner("follower-ct", grid, 0, {"lookahead": "0"})
    with pytest.raises(ValueError, match="follower-ct config 'temperature' must be a positive number"):
        make_planner("follower-ct", grid, 0, {"temperature": "-2"})


def test_follower_takes_the_next_path_cell_and_detours_after_repeated_sightings():
    grid = parse_pogema_text(RING)
    p = make_planner("follower", grid, 0, {}, np.random.default_rng(0))
    assert p.act(obs(0, (0, 0), (0, 6))) == RIGHT
    for t in range(1, 10):  # a robot keeps standing on (0, 3), far from this robot's next cell
        a = p.act(obs(t, (0, 0), (0, 6), [((0, 3), (0, 3))]))
    assert a == DOWN and p.last_path[1] == (1, 0)
    # a new goal assignment forgets the sightings
    assert p.act(obs(10, (0, 0), (0, 6), k=1)) == RIGHT


def test_follower_goes_round_a_robot_parked_on_its_way_once_it_has_stood_there_long_enough():
    grid = parse_pogema_text(RING)
    p = make_planner("follower", grid, 0, {"parked_after": 3, "parked_weight": 10}, np.random.default_rng(0))
    plain = make_planner("follower", grid, 0, {}, np.random.default_rng(0))
    standing = [((0, 3), (0, 3))]
    moves = [(p.act(obs(t, (0, 0), (0, 6), standing)), plain.act(obs(t, (0, 0), (0, 6), standing)))
             for t in range(3)]
    assert moves[:2] == [(RIGHT, RIGHT)] * 2  # not parked yet: both take the short way
    assert moves[2] == (DOWN, RIGHT) and p.last_path[1] == (1, 0)


def test_follower_follows_a_robot_that_leaves_and_yields_to_one_that_comes_head_on():
    grid = load_map("random-16-0-0")  # open 16x16
    here, goal = (5, 5), (5, 12)
    leaving = [((5, 6), (5, 14))]  # on the next cell, heading the same way
    coming = [((5, 6), (5, 0))]    # on the next cell, heading into this robot's cell
    for seed in range(10):
        p = make_planner("follower", grid, 0, {"yield_prob": 1.0}, np.random.default_rng(seed))
        assert p.act(obs(0, here, goal, leaving)) == RIGHT
        p = make_planner("follower", grid, 0, {"yield_prob": 1.0}, np.random.default_rng(seed))
        assert p.act(obs(0, here, goal, coming)) in (UP, DOWN, LEFT, WAIT)  # anything but into it
        p = make_planner("follower", grid, 0, {"yield_prob": 0.0}, np.random.default_rng(seed))
        assert p.act(obs(0, here, goal, coming)) == RIGHT
    # yielding steps aside (or waits) with both outcomes seen over seeds: the rng breaks the symmetry
    moves = {make_planner("follower", grid, 0, {"yield_prob": 1.0}, np.random.default_rng(s)).act(
        obs(0, here, goal, coming)) for s in range(40)}
    assert WAIT in moves and moves & {UP, DOWN, LEFT} and RIGHT not in moves


def test_follower_episodes_are_deterministic_and_deliver():
    grid = load_map("random-16-10-0")
    a = run_episode(grid, 16, 0, "follower", steps=32, record=True)
    b = run_episode(grid, 16, 0, "follower", steps=32, record=True)
    np.testing.assert_array_equal(a.positions, b.positions)
    greedy = run_episode(grid, 16, 0, "greedy", steps=32)
    assert a.goals_reached > 0 and a.goals_reached >= greedy.goals_reached // 2


def test_follower_ct_with_a_far_lookahead_sees_exactly_what_cost_tracer_sees():
    grid = load_map("random-16-0-0")
    o = obs(0, (5, 5), (5, 9), [((4, 6), (0, 0)), ((7, 5), (9, 9))])
    ft = make_planner("follower-ct", grid, 0, {"lookahead": 64, "sample": False}, np.random.default_rng(0))
    ct = make_planner("cost-tracer", grid, 0, {"sample": False}, np.random.default_rng(0))
    sub, d_best = ft._inputs(o)
    assert sub == (5, 9) and d_best == 4
    np.testing.assert_array_equal(features_from_observations(ft._ctx, [o], [d_best], goals=[sub]),
                                  features_from_observations(ct._context(o), [o], [ct._remember(o)]))
    assert ft.act(o) == ct.act(o)


def test_follower_ct_cost_channel_points_at_the_subgoal_and_progress_at_the_far_goal():
    grid = parse_pogema_text(RING)
    p = make_planner("follower-ct", grid, 0, {"sample": False}, np.random.default_rng(0))
    for t in range(10):  # robots keep standing on (0, 3): the path goes round the bottom
        o = obs(t, (0, 0), (0, 6), [((0, 3), (0, 3))])
        sub, d_best = p._inputs(o)
    assert p.last_path[1] == (1, 0) and sub == (1, 0)
    feats = features_from_observations(p._ctx, [o], [d_best], goals=[sub])[0]
    cost = feats[1].copy()
    r = p.obs_radius
    centre = cost[r, r]
    cost[r, r] = -np.inf
    assert np.unravel_index(np.argmax(cost), cost.shape) == (r + 1, r)  # the cell below the robot
    ct = make_planner("cost-tracer", grid, 0, {}, np.random.default_rng(0))
    far = features_from_observations(ct._context(o), [o], [ct._remember(o)])[0]
    assert centre == far[1, r, r]  # the progress signal is the far goal's


def test_follower_ct_act_batch_decides_like_act():
    grid = load_map("random-16-20-1")
    n = 12
    worlds = [LifelongWorld(make_instance(grid, n, 5), 20, 5) for _ in range(2)]
    one = [make_planner("follower-ct", grid, i, {}, planner_rng(5, i)) for i in range(n)]
    many = [make_planner("follower-ct", grid, i, {}, planner_rng(5, i)) for i in range(n)]
    assert isinstance(one[0], CostTracerPlanner) and isinstance(one[0], FollowerCTPlanner)
    while not worlds[0].done:
        a1 = [p.act(o) for p, o in zip(one, worlds[0].observe())]
        a2 = FollowerCTPlanner.act_batch(many, worlds[1].observe())
        assert a1 == a2
        for w, a in zip(worlds, (a1, a2)):
            w.step(np.array(a))
    assert worlds[0].total_reached > 0
