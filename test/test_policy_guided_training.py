"""Guided training (``EnvConfig.guidance="congestion"``) and the density curriculum.

Specification: a learning robot's features in a guided training world are exactly the features
``mats-lp-congestion`` gives the network at its IMDP root for the same observation and the
same memory (seen robots, ``d_best``); worlds of ``scenes`` are the benchmark's kinds of map at
other seeds, their robot counts rise with the stage's progress, and every slot has ``N`` rows.
"""

from __future__ import annotations

import numpy as np
import pytest

from mats_ros.core.maps import warehouse_map
from mats_ros.planning.evaluators import ShortestPathEvaluator
from mats_ros.planning.mats_lp import MatsLpPlanner
from mats_ros.planning.mcts import MatsLpConfig
from mats_ros.policy.training_maps import SCENE_ROBOTS, TRAINING_SEED_MIN
from mats_ros.policy.vec_env import MIN_ROBOTS, EnvConfig, VecEnv


def guided_env(**kw) -> VecEnv:
    base = dict(num_envs=1, agents=64, episode_length=40, scenes=("wallmaze",), guidance="congestion",
                normalisation="centre")
    return VecEnv(EnvConfig(**{**base, **kw}), np.random.default_rng(3))


@pytest.mark.parametrize("scene, lookahead", [("wallmaze", 3), ("scatter", 1), ("warehouse", 3)])
def test_training_features_of_a_guided_robot_are_the_planners_root_features(scene, lookahead):
    agents = 96 if scene == "warehouse" else 64
    env = guided_env(scenes=(scene,), agents=agents, lookahead=lookahead)
    (slot,) = env.slots[0]
    n = slot.num_agents
    # one planner per robot, fed every observation the robot has had (its memory), a huge
    # imdp_radius so its IMDP holds every robot it sees (channel 0 = the training window's)
    cfg = MatsLpConfig(expansions=1, guidance="congestion", lookahead=lookahead, imdp_radius=10_000)
    planners = [MatsLpPlanner(slot.grid, i, cfg, np.random.default_rng(i), slot.world.cost_to_go,
                              evaluator=ShortestPathEvaluator()) for i in range(n)]
    rng = np.random.default_rng(0)
    guided_rows = 0
    for t in range(12):
        observations = slot.world.observe()
        train = env.features()
        for i, (p, o) in enumerate(zip(planners, observations)):
            model = p._model(o)
            root = p.map_ctx.features(model.situation_keys(model.root, [0]), "centre")[0]
            np.testing.assert_array_equal(train[i], root, err_msg=f"step {t} robot {i}")
            assert tuple(slot.targets[i]) == p.last_subgoal
            guided_rows += model.guided
        env.step(rng.integers(0, 5, env.num_rows))
    assert guided_rows > n  # most robots were steered at a subgoal, not their goal


def test_guidance_none_is_the_far_goal_input():
    env = guided_env(guidance="none")
    (slot,) = env.slots[0]
    np.testing.assert_array_equal(slot.targets, slot.world.goals)
    np.testing.assert_array_equal(slot.feature_d_best, slot.d_best)


def test_a_robots_memory_counts_the_robots_it_sees_and_clears_on_a_new_goal():
    env = guided_env()
    (slot,) = env.slots[0]
    for o, seen in zip(slot.world.observe(), slot.seen):
        expect = np.zeros_like(seen)
        for (r, c), _ in o.others:
            expect[r, c] += 1
        np.testing.assert_array_equal(seen, expect)
    rng = np.random.default_rng(1)
    for _ in range(30):
        before = slot.seen.copy()
        _, _, reached = env.step(rng.integers(0, 5, env.num_rows))
        if env.slots[0][0] is not slot:
            break
        fresh = np.zeros_like(before)
        for i, o in enumerate(slot.world.observe()):
            for (r, c), _ in o.others:
                fresh[i, r, c] += 1
        kept = ~reached[:slot.num_agents]
        np.testing.assert_array_equal(slot.seen[kept], before[kept] + fresh[kept])
        np.testing.assert_array_equal(slot.seen[~kept], fresh[~kept])


def test_scenes_fill_every_slot_with_benchmark_like_worlds_at_training_seeds():
    env = VecEnv(EnvConfig(num_envs=3, agents=192, episode_length=8, scenes=tuple(SCENE_ROBOTS)),
                 np.random.default_rng(0))
    for e, slot in enumerate(env.slots):
        assert sum(w.num_agents for w in slot) == 192
        assert slot[0].rows == e * 192 and [w.rows for w in slot[1:]] == list(np.cumsum([w.num_agents for w in slot])[:-1] + e * 192)
        for w in slot:
            kind = w.grid.name.split("-")[0]
            lo, hi = SCENE_ROBOTS[kind]
            assert MIN_ROBOTS <= w.num_agents <= hi
            if kind != "warehouse":
                assert int(w.grid.name.split("-")[-1]) >= TRAINING_SEED_MIN
            assert w.world.instance.seed >= TRAINING_SEED_MIN
            assert w.grid.height <= 33 and (kind == "warehouse" or 17 <= w.grid.height <= 21)
    assert env.features().shape == (576, 2, 11, 11)


def test_the_curriculum_raises_robot_counts_with_the_stages_progress():
    cfg = EnvConfig(num_envs=8, agents=192, episode_length=4, scenes=("warehouse",), curriculum=(0.5, 1.0))
    env = VecEnv(cfg, np.random.default_rng(0))
    # a world takes share x (96..192) robots, or what is left of its slot's 192 rows
    early = [w.num_agents for w in env.envs]
    assert env.robot_share() == 0.5 and max(early) <= 96
    assert all(48 <= slot[0].num_agents for slot in env.slots)
    env.progress = 1.0
    for _ in range(4):
        env.step(np.zeros(env.num_rows, dtype=np.int64))
    assert env.robot_share() == 1.0
    assert all(96 <= slot[0].num_agents for slot in env.slots)
    assert np.mean([w.num_agents for w in env.envs]) > np.mean(early)


@pytest.mark.parametrize("field, value", [("guidance", "subgoal"), ("lookahead", 0), ("dynamic_weight", -1.0),
                                          ("scenes", ("maze",)), ("curriculum", (0.0, 1.0)), ("agents", 4)])
def test_bad_guidance_or_scene_settings_are_refused_naming_the_field(field, value):
    kw = {"scenes": ("scatter",), field: value}
    with pytest.raises(ValueError, match=f"EnvConfig.{field}"):
        EnvConfig(**kw)
