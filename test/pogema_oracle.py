"""POGEMA 1.4.0 as the oracle: build its lifelong env for one of our maps."""

from __future__ import annotations

import warnings

import numpy as np

from mats_ros.core.grid import GridMap


def make_pogema_env(grid: GridMap, num_agents: int, seed: int, episode_length: int = 512, obs_radius: int = 5):
    from pogema import GridConfig, pogema_v0

    config = GridConfig(map=grid.to_text(), num_agents=num_agents, seed=seed, obs_radius=obs_radius,
                        on_target="restart", collision_system="soft", max_episode_steps=episode_length,
                        observation_type="POMAPF")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = pogema_v0(grid_config=config)
        env.reset()
    return env


def pogema_state(env) -> tuple[np.ndarray, np.ndarray]:
    """``(positions [N, 2], goals [N, 2])`` in map coordinates."""
    base = env.unwrapped
    pos = np.array(base.grid.get_agents_xy(ignore_borders=True), dtype=np.int64)
    goals = np.array(base.grid.get_targets_xy(ignore_borders=True), dtype=np.int64)
    return pos, goals
