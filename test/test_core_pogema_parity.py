"""The world equals POGEMA 1.4.0 step for step: starts, goals, moves and reached goals."""

import numpy as np
import pytest

from mats_ros.core.actions import MOVES
from mats_ros.core.instances import make_instance
from mats_ros.core.maps import load_map
from mats_ros.core.world import LifelongWorld

from pogema_oracle import make_pogema_env, pogema_state

# 24 instances: random maps of several densities, mazes of both corridor widths, the warehouse.
INSTANCES = (
    [(f"random-16-{d}-{s}", n, s + 100) for d, s, n in [(0, 0, 16), (10, 1, 32), (20, 2, 48), (30, 3, 24),
                                                        (15, 4, 64), (25, 5, 40)]]
    + [(f"random-24-{d}-{s}", n, s) for d, s, n in [(10, 6, 32), (20, 7, 96), (30, 8, 64)]]
    + [(f"maze-{size}-{w}-{s}", n, s) for size, w, s, n in [(11, 1, 0, 8), (15, 1, 1, 24), (25, 1, 2, 32),
                                                            (25, 2, 3, 32), (19, 2, 4, 48), (21, 3, 5, 40)]]
    + [("warehouse", n, s) for n, s in [(8, 0), (32, 1), (64, 2), (96, 3), (128, 4), (160, 5), (192, 6)]]
    + [("random-12-40-9", 20, 9), ("maze-13-1-9", 12, 9)]
)


def shortest_path_actions(world: LifelongWorld) -> np.ndarray:
    """Each robot's first move along a shortest path to its goal (ties: lowest action)."""
    out = np.zeros(world.num_agents, dtype=np.int64)
    for i, ((r, c), goal) in enumerate(zip(world.positions, world.goals)):
        field = world.cost_to_go.field(tuple(goal))
        padded = np.pad(field, 1, constant_values=np.iinfo(np.int32).max)
        costs = [padded[r + 1 + dr, c + 1 + dc] for dr, dc in MOVES]
        out[i] = int(np.argmin(costs))
    return out


def action_script(rng: np.random.Generator, world: LifelongWorld, t: int) -> np.ndarray:
    """Random actions, stretches where everyone pushes the same way (long chains, contests), and
    half the robots on shortest paths (many goals reached, so later goals are compared too)."""
    n = world.num_agents
    if t % 64 < 16:
        actions = np.full(n, rng.integers(1, 5))
    elif t % 64 < 24:
        actions = rng.choice(np.array([1, 2]) if t % 2 else np.array([3, 4]), size=n)
    else:
        actions = rng.integers(0, 5, size=n)
    seekers = rng.random(n) < 0.5
    actions[seekers] = shortest_path_actions(world)[seekers]
    return actions


@pytest.mark.parametrize("map_name,num_agents,seed", INSTANCES)
def test_world_matches_pogema_every_step(map_name, num_agents, seed):
    grid = load_map(map_name)
    world = LifelongWorld(make_instance(grid, num_agents, seed))
    env = make_pogema_env(grid, num_agents, seed)
    pos, goals = pogema_state(env)
    np.testing.assert_array_equal(world.positions, pos, err_msg="starts differ")
    np.testing.assert_array_equal(world.goals, goals, err_msg="first goals differ")
    rng = np.random.default_rng(seed)
    reached_pogema = 0
    for t in range(512):
        actions = action_script(rng, world, t)
        _, rewards, _, truncated, infos = env.step(actions.tolist())
        result = world.step(actions)
        pos, goals = pogema_state(env)
        np.testing.assert_array_equal(world.positions, pos, err_msg=f"positions differ at step {t}")
        np.testing.assert_array_equal(world.goals, goals, err_msg=f"goals differ at step {t}")
        np.testing.assert_array_equal(result.reached, np.array(rewards) > 0, err_msg=f"reached differ at step {t}")
        reached_pogema += int(sum(rewards))
        assert world.total_reached == reached_pogema
    assert all(truncated) and world.done
    assert world.total_reached >= 1, "too few goals reached to exercise the goal streams"
    assert infos[0]["metrics"]["avg_throughput"] == pytest.approx(world.throughput)
