"""The mats-lp planners: registry, memory, config keys, lockstep batching, determinism."""

import time

import numpy as np
import pytest

from mats_ros.core.distances import CostToGo
from mats_ros.core.instances import make_instance
from mats_ros.core.maps import load_map
from mats_ros.core.observation import Observation
from mats_ros.core.world import LifelongWorld
from mats_ros.eval.runner import planner_rng, run_episode
from mats_ros.planning.evaluators import ShortestPathEvaluator, UniformEvaluator
from mats_ros.planning.mats_lp import MatsLpPlanner, config_from_options
from mats_ros.planning.mcts import MatsLpConfig
from mats_ros.planning.protocol import act_all
from mats_ros.planning.registry import make_planner, planner_names


def fleet(grid, ctg, n, seed, config, evaluator):
    return [MatsLpPlanner(grid, i, config, planner_rng(seed, i), ctg, evaluator=evaluator) for i in range(n)]


def trajectory(grid, n, seed, steps, config, batched):
    ctg = CostToGo(grid)
    world = LifelongWorld(make_instance(grid, n, seed), steps, 5, ctg)
    planners = fleet(grid, ctg, n, seed, config, ShortestPathEvaluator())
    out = [world.positions.copy()]
    while not world.done:
        obs = world.observe()
        acts = act_all(planners, obs) if batched else [p.act(o) for p, o in zip(planners, obs)]
        world.step(np.asarray(acts))
        out.append(world.positions.copy())
    return np.stack(out), world.total_reached


@pytest.mark.parametrize("cache", ["decision", "fleet"])
def test_lockstep_batch_decides_exactly_as_act(cache):
    grid = load_map("random-16-15-1")
    cfg = MatsLpConfig(expansions=40, cache=cache)
    a, _ = trajectory(grid, 12, 3, 10, cfg, batched=False)
    b, _ = trajectory(grid, 12, 3, 10, cfg, batched=True)
    np.testing.assert_array_equal(a, b)


def test_cache_scope_changes_no_decision():
    grid = load_map("random-16-15-1")
    ref, _ = trajectory(grid, 10, 5, 8, MatsLpConfig(expansions=40, cache="off"), batched=True)
    for cache in ("decision", "robot", "fleet"):
        got, _ = trajectory(grid, 10, 5, 8, MatsLpConfig(expansions=40, cache=cache), batched=True)
        np.testing.assert_array_equal(ref, got)


def test_random_policy_episode_is_reproducible_and_moves():
    grid = load_map("random-12-10-4")
    kw = dict(steps=12, planner_config={"expansions": 20}, record=True)
    r1 = run_episode(grid, 6, 2, "mats-lp-random-policy", **kw)
    r2 = run_episode(grid, 6, 2, "mats-lp-random-policy", **kw)
    np.testing.assert_array_equal(r1.positions, r2.positions)
    assert (r1.positions[-1] != r1.positions[0]).any()


def test_registered_names_and_variants():
    names = planner_names()
    for name in ("mats-lp", "mats-lp-random-policy", "mats-lp-no-proximal"):
        assert name in names
    grid = load_map("random-8-0-0")
    p = make_planner("mats-lp-random-policy", grid, 0, {"expansions": "30", "planning_agents": "2"})
    assert p.config.policy == "random" and p.config.expansions == 30 and p.config.planning_agents == 2


def test_options_parse_strings_and_reject_unknown_keys():
    c = config_from_options({"expansions": "125", "time_budget_ms": "10", "c_puct": "3.5", "cache": "robot"})
    assert (c.expansions, c.time_budget_ms, c.c_puct, c.cache) == (125, 10.0, 3.5, "robot")
    assert config_from_options({"time_budget_ms": "none"}).time_budget_ms is None
    with pytest.raises(ValueError, match="expansionz"):
        config_from_options({"expansionz": 3})
    with pytest.raises(ValueError, match="mats-lp.expansions: cannot read"):
        config_from_options({"expansions": "many"})


def test_d_best_memory_resets_on_a_new_goal():
    grid = load_map("random-8-0-0")
    p = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=5), np.random.default_rng(0), evaluator=ShortestPathEvaluator())
    p.act(Observation(0, 0, (0, 0), (0, 5), 0, (), 5))
    assert p.d_best == 5
    p.act(Observation(0, 1, (0, 2), (0, 5), 0, (), 5))
    assert p.d_best == 3
    p.act(Observation(0, 2, (0, 1), (0, 5), 0, (), 5))   # stepped back: best stays 3
    assert p.d_best == 3
    p.act(Observation(0, 3, (0, 1), (7, 1), 1, (), 5))   # new goal: best is the new distance
    assert p.d_best == 7


def test_a_fleet_time_budget_that_never_binds_changes_no_decision():
    # In lockstep the fleet's trees share n * time_budget_ms; a budget far beyond what 40
    # expansions take leaves every decision to the expansion count.
    grid = load_map("random-16-15-1")
    ref, _ = trajectory(grid, 10, 5, 6, MatsLpConfig(expansions=40), batched=True)
    got, _ = trajectory(grid, 10, 5, 6, MatsLpConfig(expansions=40, time_budget_ms=1e7), batched=True)
    np.testing.assert_array_equal(ref, got)


def test_a_binding_fleet_time_budget_stops_every_tree_of_the_batch():
    grid = load_map("random-16-15-1")
    ctg = CostToGo(grid)
    world = LifelongWorld(make_instance(grid, 8, 2), 4, 5, ctg)
    planners = fleet(grid, ctg, 8, 2, MatsLpConfig(expansions=10**6, time_budget_ms=2), ShortestPathEvaluator())
    acts = act_all(planners, world.observe())
    assert all(0 <= a < 5 for a in acts)
    assert all(1 <= p.last_result.expansions < 10**6 for p in planners)


def test_cycle_breaking_samples_only_when_the_observation_recurs():
    # Two robots face each other in an open room: the root visits spread over several moves.
    grid = load_map("random-8-0-0")
    o = Observation(0, 0, (3, 3), (3, 6), 0, (((3, 4), (3, 0)),), 5)
    plain = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=60, cycle_breaking=0), np.random.default_rng(0),
                          evaluator=UniformEvaluator(0.0))
    paper_move = plain.act(o)
    assert [plain.act(o) for _ in range(5)] == [paper_move] * 5  # 0: the paper's rule, always
    breaker = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=60, cycle_breaking=4), np.random.default_rng(0),
                            evaluator=UniformEvaluator(0.0))
    assert breaker.act(o) == paper_move and breaker.cycles_broken == 0  # first sight: the paper's rule
    result = breaker.decide(o)
    visited = set(result.joint_actions[result.visit_counts > 0, 0].tolist())
    moves = [breaker.act(o) for _ in range(40)]  # the same observation again and again
    assert breaker.cycles_broken == 40
    assert set(moves) <= visited and len(set(moves)) > 1
    # another observation is new again: the paper's rule
    other = Observation(0, 1, (2, 3), (3, 6), 0, (((3, 4), (3, 0)),), 5)
    assert breaker.act(other) == plain.act(other) and breaker.cycles_broken == 40


def test_a_search_smaller_than_prior_below_draws_its_move_from_the_network_policy():
    # A robot alone in an open room, its goal 3 cells east: the stand-in network puts nearly all
    # of its policy on "east" (sharpness 50), a uniform one on every allowed action.
    grid = load_map("random-8-0-0")
    o = Observation(0, 0, (3, 3), (3, 6), 0, (), 5)
    sharp = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=2, prior_below=32, cycle_breaking=0),
                          np.random.default_rng(0), evaluator=ShortestPathEvaluator(sharpness=50.0))
    east = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=250, cycle_breaking=0), np.random.default_rng(0),
                         evaluator=ShortestPathEvaluator(sharpness=50.0)).act(o)
    assert [sharp.act(o) for _ in range(20)] == [east] * 20
    flat = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=2, prior_below=32, cycle_breaking=0),
                         np.random.default_rng(1), evaluator=UniformEvaluator(0.0))
    moves = [flat.act(o) for _ in range(200)]
    assert set(moves) == set(range(5)) and max(moves.count(a) for a in range(5)) < 70  # ~40 each
    # at or above prior_below expansions, and by default for a fixed-expansion search, the
    # paper's most-visited rule
    paper = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=2, cycle_breaking=0), np.random.default_rng(1),
                          evaluator=UniformEvaluator(0.0))
    assert len({paper.act(o) for _ in range(20)}) == 1
    with pytest.raises(ValueError, match="prior_below"):
        MatsLpConfig(prior_below=-1)


def test_a_timed_search_draws_from_the_policy_below_32_expansions_by_default():
    cfg = MatsLpConfig()
    assert cfg.prior_below is None and cfg.prior_threshold(timed=True) == 32 and cfg.prior_threshold(timed=False) == 0
    assert MatsLpConfig(prior_below=0).prior_threshold(timed=True) == 0
    grid = load_map("random-8-0-0")
    o = Observation(0, 0, (3, 3), (3, 6), 0, (), 5)
    # a timed search capped at 2 expansions (the budget never binds): the policy's draw
    timed = MatsLpPlanner(grid, 0, MatsLpConfig(expansions=2, time_budget_ms=1e6, cycle_breaking=0),
                          np.random.default_rng(1), evaluator=UniformEvaluator(0.0))
    assert len({timed.act(o) for _ in range(40)}) > 1
    # lockstep with a step deadline far away: timed too
    planners = [MatsLpPlanner(grid, 0, MatsLpConfig(expansions=2, cycle_breaking=0), np.random.default_rng(1),
                              evaluator=UniformEvaluator(0.0))]
    far = time.perf_counter() + 1e6
    assert len({MatsLpPlanner.act_batch(planners, [o], deadline=far)[0] for _ in range(40)}) > 1
    assert len({MatsLpPlanner.act_batch(planners, [o])[0] for _ in range(20)}) == 1


def test_cycle_breaking_is_on_by_default_and_validated():
    assert MatsLpConfig().cycle_breaking == 8
    with pytest.raises(ValueError, match="cycle_breaking"):
        MatsLpConfig(cycle_breaking=-1)


def alternates(positions, start):
    """True when the fleet's cells (``[T+1, N, 2]``) repeat with period 2 from step ``start`` on."""
    return all((positions[t] == positions[t - 2]).all() for t in range(start, len(positions)))


def test_cycle_breaking_leaves_a_livelock_that_the_paper_rule_keeps():
    # maze-11-1-4-loops20, 6 robots, the shipped CostTracer: with the paper's move rule the
    # search is deterministic, and from step 20 the fleet alternates between two states for good.
    grid = load_map("maze-11-1-4-loops20")
    paper = run_episode(grid, 6, 4, "mats-lp", 64, {"cycle_breaking": 0}, record=True)
    assert alternates(paper.positions, 24)
    assert (paper.positions[-1] != paper.positions[-2]).any()  # robots still move: a livelock, not a deadlock
    assert paper.cycles_broken == 0
    default = run_episode(grid, 6, 4, "mats-lp", 64, record=True)
    assert default.cycles_broken > 0
    assert not alternates(default.positions, 24)
    assert default.goals_reached > paper.goals_reached
