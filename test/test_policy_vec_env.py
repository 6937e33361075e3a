"""The training worlds follow mats_ros.core's rules; rewards and d_best follow the facts."""

import numpy as np
import pytest

from mats_ros.core.rules import apply_moves
from mats_ros.policy.expert import ExpertConfig, expert_actions, expert_probs
from mats_ros.policy.features import FeatureContext
from mats_ros.policy.training_maps import FAMILIES, sample_map
from mats_ros.policy.vec_env import EnvConfig, VecEnv


def test_steps_equal_core_rules_and_rewards_follow_d_best():
    cfg = EnvConfig(num_envs=3, agents=20, episode_length=40, robot_density=(0.15, 0.25))
    env = VecEnv(cfg, np.random.default_rng(4))
    rng = np.random.default_rng(9)
    n = cfg.agents
    for t in range(cfg.episode_length - 1):
        before = [(s.world.positions.copy(), s.world.goals.copy(), s.d_best.copy()) for s in env.envs]
        actions = rng.integers(0, 5, size=env.num_rows)
        reward, done, reached = env.step(actions)
        assert not done.any()
        for e, slot in enumerate(env.envs):
            pos, goals, d_best = before[e]
            expect, _ = apply_moves(slot.grid.obstacles, pos, actions[e * n:(e + 1) * n])
            np.testing.assert_array_equal(slot.world.positions, expect)
            d_new = slot.ctx.distances(expect, goals)
            np.testing.assert_array_equal(reward[e * n:(e + 1) * n] > 0, d_new < d_best)
            np.testing.assert_array_equal(reached[e * n:(e + 1) * n], d_new == 0)
            kept = ~reached[e * n:(e + 1) * n]
            np.testing.assert_array_equal(slot.d_best[kept], np.minimum(d_best, d_new)[kept])
            fresh = slot.ctx.distances(slot.world.positions, slot.world.goals)
            np.testing.assert_array_equal(slot.d_best[~kept], fresh[~kept])
    assert set(np.unique(reward).tolist()) <= {0.0, float(np.float32(cfg.reward))}
    old_maps = [s.grid for s in env.envs]
    _, done, _ = env.step(np.zeros(env.num_rows, dtype=np.int64))
    assert done.all() and all(s.grid is not g for s, g in zip(env.envs, old_maps))


def test_features_rows_are_environment_major():
    cfg = EnvConfig(num_envs=2, agents=8, episode_length=10)
    env = VecEnv(cfg, np.random.default_rng(1))
    f = env.features()
    assert f.shape == (16, 2, 11, 11)
    assert (f[:, 0, 5, 5] == 1).all()  # every robot sees itself at the centre
    assert np.allclose(f[:, 1, 5, 5], -1 / 64)  # fresh goals: d_now == d_best


@pytest.mark.parametrize("family", FAMILIES)
def test_training_maps_fit_the_robots(family):
    rng = np.random.default_rng(2)
    grid = sample_map(family, 64, 0.08, rng)
    assert grid.num_free >= 64 / 0.08 * 0.6


def test_expert_prefers_the_shortest_path_and_avoids_walls():
    cfg = EnvConfig(num_envs=1, agents=10, episode_length=10)
    env = VecEnv(cfg, np.random.default_rng(3))
    slot = env.envs[0]
    ctx: FeatureContext = slot.ctx
    pos, goals = slot.world.positions, slot.world.goals
    probs = expert_probs(ctx, pos, goals, np.random.default_rng(0), ExpertConfig(noise=0.0), samples=4)
    acts = expert_actions(ctx, pos, goals, np.random.default_rng(0), ExpertConfig(noise=0.0))
    np.testing.assert_array_equal(probs.argmax(1), acts)
    from mats_ros.core.actions import MOVES

    nxt = pos + MOVES[acts]
    d_here = ctx.distances(pos, goals)
    d_next = ctx.distances(nxt, goals)
    occupied = {tuple(p) for p in pos}
    for i in range(len(pos)):
        if tuple(nxt[i]) not in occupied or acts[i] == 0:
            assert d_next[i] <= d_here[i]


def test_a_checkpoint_written_before_slots_and_guidance_resumes_the_same():
    """Training worlds pickled by the code of 2026-12-16 (``VecEnv.envs``, slots without the
    guidance attributes) unpickle into slots and step exactly as the worlds they were."""
    import copy
    import pickle

    cfg = EnvConfig(num_envs=2, agents=8, episode_length=16)
    env = VecEnv(cfg, np.random.default_rng(3))
    twin = copy.deepcopy(env)
    old = {k: v for k, v in env.__dict__.items() if k not in ("slots", "progress", "_maps")}
    old["envs"] = [slot[0] for slot in env.slots]
    for world in old["envs"]:
        for name in ("rows", "paths", "lookahead", "dynamic_weight", "memory", "targets", "feature_d_best"):
            world.__dict__.pop(name)
    legacy = VecEnv.__new__(VecEnv)
    legacy.__dict__.update(old)
    restored = pickle.loads(pickle.dumps(legacy))
    assert [w.rows for w in restored.envs] == [0, 8] and restored.progress == 0.0
    rng = np.random.default_rng(0)
    for _ in range(20):  # past an episode end: fresh worlds are drawn alike too
        actions = rng.integers(0, 5, size=cfg.num_envs * cfg.agents)
        np.testing.assert_array_equal(restored.features(), twin.features())
        for a, b in zip(restored.step(actions), twin.step(actions)):
            np.testing.assert_array_equal(a, b)
