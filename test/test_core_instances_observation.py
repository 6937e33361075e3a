"""Instances, cost-to-go and the observation model on hand-built scenes."""

import numpy as np
import pytest

from mats_ros.core.distances import UNREACHABLE, CostToGo
from mats_ros.core.grid import GridMap
from mats_ros.core.instances import InstanceError, make_instance
from mats_ros.core.maps import load_map, parse_pogema_text
from mats_ros.core.observation import Observation, observe_all
from mats_ros.core.world import LifelongWorld


def test_cost_to_go_on_a_hand_built_map():
    grid = parse_pogema_text("...\n##.\n...\n#..")
    field = CostToGo(grid).field((0, 0))
    expected = np.array([[0, 1, 2], [UNREACHABLE, UNREACHABLE, 3], [6, 5, 4], [UNREACHABLE, 6, 5]])
    np.testing.assert_array_equal(field, expected)


def test_cost_to_go_separates_components_and_all_fields_agree():
    grid = parse_pogema_text("..#..\n..#..")
    ctg = CostToGo(grid)
    assert ctg.num_components == 2
    assert ctg.distance((0, 4), (0, 0)) == UNREACHABLE
    every = ctg.all_fields()
    cells = np.argwhere(grid.free)
    for k, (r, c) in enumerate(cells):
        f = ctg.field((int(r), int(c))).astype(np.int64)
        f[f >= UNREACHABLE] = -1
        np.testing.assert_array_equal(every[k], f)
    with pytest.raises(ValueError, match="not a free cell"):
        ctg.field((0, 2))


def test_instances_are_seeded_distinct_and_reject_overfull_maps():
    grid = load_map("random-16-20-1")
    a, b = make_instance(grid, 20, 5), make_instance(grid, 20, 5)
    np.testing.assert_array_equal(a.starts, b.starts)
    np.testing.assert_array_equal(a.first_goals, b.first_goals)
    assert len({tuple(s) for s in a.starts}) == 20
    assert not np.array_equal(a.starts, make_instance(grid, 20, 6).starts)
    with pytest.raises(InstanceError, match="at most"):
        make_instance(GridMap("tiny", np.zeros((2, 2), bool)), 3, 0)
    with pytest.raises(InstanceError, match="not enough"):
        make_instance(load_map("warehouse"), 193, 0)
    with pytest.raises(ValueError, match="num_agents"):
        make_instance(grid, 0, 0)


def test_observation_holds_exactly_the_robots_in_view():
    positions = np.array([[5, 5], [0, 0], [10, 10], [11, 10], [5, 0], [0, 5]])
    goals = positions[::-1].copy()
    obs = observe_all(3, positions, goals, np.array([2, 0, 0, 0, 0, 0]), obs_radius=5)
    me = obs[0]
    assert me.robot == 0 and me.step == 3 and me.position == (5, 5) and me.goal == (0, 5) and me.goal_index == 2
    # (11, 10) is 6 rows away: outside. Others listed row-major, with their current goals.
    assert me.others == (((0, 0), (5, 0)), ((0, 5), (5, 5)), ((5, 0), (0, 0)), ((10, 10), (11, 10)))
    assert obs[3].others == (((10, 10), (11, 10)),)
    assert Observation.from_json(me.to_json()) == me


def test_world_observation_matches_its_state():
    grid = load_map("warehouse")
    world = LifelongWorld(make_instance(grid, 64, 0))
    for obs in world.observe():
        assert obs.position == tuple(world.positions[obs.robot])
        for cell, goal in obs.others:
            j = int(np.flatnonzero(np.all(world.positions == cell, axis=1))[0])
            assert goal == tuple(world.goals[j])
            assert max(abs(cell[0] - obs.position[0]), abs(cell[1] - obs.position[1])) <= 5


def test_world_rejects_bad_actions():
    world = LifelongWorld(make_instance(load_map("random-8-0-0"), 2, 0), episode_length=1)
    with pytest.raises(ValueError, match="expected 2 actions"):
        world.step([0])
    with pytest.raises(ValueError, match="0..4"):
        world.step([0, 7])
    world.step([0, 0])
    with pytest.raises(RuntimeError, match="over"):
        world.step([0, 0])
