"""CostTracer features: a hand-worked scene, and batched == per-observation on a running world."""

import numpy as np
import pytest

from mats_ros.core.grid import GridMap
from mats_ros.core.instances import make_instance
from mats_ros.core.maps import load_map
from mats_ros.core.observation import Observation
from mats_ros.core.world import LifelongWorld
from mats_ros.policy.features import (FeatureContext, features_batch, features_from_observation,
                                      features_from_observations, progress_signal)

# 3 x 4 map, obstacles at (0,2) and (2,0):
#   . . # .
#   . . . .
#   # . . .
SCENE = np.array([[0, 0, 1, 0], [0, 0, 0, 0], [1, 0, 0, 0]], dtype=bool)


def test_hand_worked_scene_window_normalisation():
    ctx = FeatureContext(GridMap("scene", SCENE), obs_radius=1, normalisation="window")
    # Robot A at (1,1), goal (0,3), best distance so far 2. BFS distances to (0,3) in A's window:
    #   5 4 #        -> d_min 2, d_max 5, span 3:   0   1/3  -1
    #   4 3 2                                       1/3  c    1      c = -(3 - 2 + 1)/64
    #   # 4 3                                       -1  1/3  2/3
    # Robot B at (0,3), goal (0,0), d_best = d_now = 5. Window rows -1..1, cols 2..4:
    #   off off off                                 -1  -1  -1
    #   #   5   off   -> d_min 3, d_max 5, span 2:  -1   c  -1      c = -(5 - 5 + 1)/64
    #   3   4   off                                  1  1/2 -1
    # Robots stand at (1,1), (2,2) and (0,3).
    occ = ctx.occupancy(np.array([[1, 1], [2, 2], [0, 3]]))
    f = features_batch(ctx, np.array([[1, 1], [0, 3]]), np.array([[0, 3], [0, 0]]), np.array([2, 5]), occ)
    assert f.shape == (2, 2, 3, 3) and f.dtype == np.float32
    np.testing.assert_array_equal(f[0, 0], [[0, 0, 0], [0, 1, 0], [0, 0, 1]])
    np.testing.assert_array_equal(f[1, 0], [[0, 0, 0], [0, 1, 0], [0, 0, 0]])
    np.testing.assert_allclose(f[0, 1], [[0, 1 / 3, -1], [1 / 3, -2 / 64, 1], [-1, 1 / 3, 2 / 3]], atol=1e-6)
    np.testing.assert_allclose(f[1, 1], [[-1, -1, -1], [-1, -1 / 64, -1], [1, 0.5, -1]], atol=1e-6)


def test_hand_worked_scene_centre_normalisation():
    ctx = FeatureContext(GridMap("scene", SCENE), obs_radius=1, normalisation="centre")
    # clip(0.5 + (d_centre - d) / (4R), 0, 1) with 4R = 4.
    # A (d_centre 3):  5 4 #  ->  0    1/4  -1      B (d_centre 5):  off off off -> -1 -1  -1
    #                  4 3 2      1/4  c    3/4                      #   5   off    -1  c  -1
    #                  # 4 3      -1   1/4  1/2                      3   4   off     1 3/4 -1
    occ = ctx.occupancy(np.array([[1, 1], [2, 2], [0, 3]]))
    f = features_batch(ctx, np.array([[1, 1], [0, 3]]), np.array([[0, 3], [0, 0]]), np.array([2, 5]), occ)
    np.testing.assert_allclose(f[0, 1], [[0, 0.25, -1], [0.25, -2 / 64, 0.75], [-1, 0.25, 0.5]], atol=1e-6)
    np.testing.assert_allclose(f[1, 1], [[-1, -1, -1], [-1, -1 / 64, -1], [1, 0.75, -1]], atol=1e-6)
    np.testing.assert_array_equal(f[0, 0], [[0, 0, 0], [0, 1, 0], [0, 0, 1]])


def test_centre_normalisation_saturates_far_cells():
    # 1-wide serpentine, goal at (2,0):      distances:
    #   . . . . .                           10  9  8  7  6
    #   # # # # .                            #  #  #  #  5
    #   G . . . .                            0  1  2  3  4
    grid = GridMap("serpentine", np.array([[0, 0, 0, 0, 0], [1, 1, 1, 1, 0], [0, 0, 0, 0, 0]], dtype=bool))
    robot, goal = np.array([[0, 2]]), np.array([[2, 0]])
    centre = FeatureContext(grid, obs_radius=2, normalisation="centre")
    f = features_batch(centre, robot, goal, np.array([8]), centre.occupancy(robot))[0, 1]
    # R = 2: 0.5 + (8 - d) / 8, clipped; the bottom row (just behind the wall) saturates at 1
    np.testing.assert_allclose(f[2], [0.25, 0.375, -1 / 64, 0.625, 0.75], atol=1e-6)
    np.testing.assert_allclose(f[3], [-1, -1, -1, -1, 0.875], atol=1e-6)
    np.testing.assert_allclose(f[4], [1, 1, 1, 1, 1], atol=1e-6)
    assert (f[:2] == -1).all()
    # the window normalisation spreads the same cells over d_min = 0 .. d_max = 10
    window = FeatureContext(grid, obs_radius=2, normalisation="window")
    g = features_batch(window, robot, goal, np.array([8]), window.occupancy(robot))[0, 1]
    np.testing.assert_allclose(g[2], [0.0, 0.1, -1 / 64, 0.3, 0.4], atol=1e-6)
    np.testing.assert_allclose(g[4], [1.0, 0.9, 0.8, 0.7, 0.6], atol=1e-6)


def test_same_scene_from_observations():
    grid = GridMap("scene", SCENE)
    ctx = FeatureContext(grid, obs_radius=1, normalisation="window")
    a = Observation(0, 0, (1, 1), (0, 3), 0, (((2, 2), (0, 0)),), obs_radius=1)
    f = features_from_observation(ctx, a, 2)
    np.testing.assert_allclose(f[1], [[0, 1 / 3, -1], [1 / 3, -2 / 64, 1], [-1, 1 / 3, 2 / 3]], atol=1e-6)
    np.testing.assert_array_equal(f[0], [[0, 0, 0], [0, 1, 0], [0, 0, 1]])


def test_progress_signal_saturates_at_minus_one():
    np.testing.assert_allclose(progress_signal([3, 10, 200], [3, 5, 10]), [-1 / 64, -6 / 64, -1.0])


def test_batched_equals_per_observation_on_a_running_world():
    grid = load_map("random-20-20-3")
    world = LifelongWorld(make_instance(grid, 40, 7), 64, 5)
    ctx = FeatureContext(grid, 5, world.cost_to_go)
    rng = np.random.default_rng(0)
    for _ in range(25):
        obs = world.observe()
        d_best = rng.integers(0, 30, size=len(obs))
        batch = features_from_observations(ctx, obs, d_best)
        singles = np.stack([features_from_observation(ctx, o, int(d)) for o, d in zip(obs, d_best)])
        np.testing.assert_array_equal(batch, singles)
        # one shared occupancy (the whole fleet) gives the same windows as each robot's own view
        shared = features_batch(ctx, world.positions, world.goals, d_best, ctx.occupancy(world.positions))
        np.testing.assert_array_equal(batch, shared)
        world.step(rng.integers(0, 5, size=world.num_agents))


def test_states_are_kept_apart():
    grid = GridMap("open", np.zeros((6, 6), dtype=bool))
    ctx = FeatureContext(grid, obs_radius=2)
    # state 0 has a robot at (2,3); state 1 does not
    occ = ctx.occupancy(np.array([[2, 2], [2, 3], [2, 2]]), np.array([0, 0, 1]), 2)
    f = features_batch(ctx, np.array([[2, 2], [2, 2]]), np.array([[5, 5], [5, 5]]), np.array([6, 6]), occ,
                       state=np.array([0, 1]))
    assert f[0, 0, 2, 3] == 1 and f[1, 0, 2, 3] == 0
    assert f[0, 0, 2, 2] == 1 and f[1, 0, 2, 2] == 1


def test_bad_input_names_the_field():
    ctx = FeatureContext(GridMap("scene", SCENE), obs_radius=1)
    occ = ctx.occupancy(np.array([[1, 1]]))
    with pytest.raises(ValueError, match="d_best"):
        features_batch(ctx, np.array([[1, 1]]), np.array([[0, 3]]), np.array([1, 2]), occ)
    with pytest.raises(ValueError, match="not a free cell"):
        features_batch(ctx, np.array([[1, 1]]), np.array([[0, 2]]), np.array([1]), occ)
