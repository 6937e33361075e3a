"""The multi-agent MCTS on scenes with known answers (fake evaluators, no network)."""

import numpy as np
import pytest

from mats_ros.core.actions import LEFT, MOVES, RIGHT, UP, WAIT
from mats_ros.core.distances import CostToGo
from mats_ros.core.maps import load_map, parse_pogema_text
from mats_ros.core.observation import Observation
from mats_ros.core.rules import apply_moves
from mats_ros.planning.evaluators import ShortestPathEvaluator, UniformEvaluator
from mats_ros.planning.imdp import Imdp, MapContext
from mats_ros.planning.mcts import MatsLpConfig, search
from mats_ros.policy.features import FeatureContext

# A one-cell corridor with a single pocket above (1, 3). A at (1,3) wants (1,5), B at (1,4) wants (1,1).
CORRIDOR = """
###.###
#.....#
#######
"""


def scene(text):
    grid = parse_pogema_text(text.strip(), "<test>", "test")
    ctg = CostToGo(grid)
    return grid, ctg, MapContext(grid, ctg, 5), FeatureContext(grid, 5, ctg)


def obs(robot, me, goal, others):
    return Observation(robot, 0, me, goal, 0, tuple(sorted(others)), 5)


def decide(ctx, fctx, observation, evaluator, config=MatsLpConfig(), seed=0, d_best=None):
    d = ctx.cost_to_go.distance(observation.position, observation.goal) if d_best is None else d_best
    model = Imdp.from_observation(ctx, observation, d, config.imdp_radius, config.reward, config.on_goal)
    return search(None, model, evaluator, config, np.random.default_rng(seed))


def test_corridor_the_robot_beside_the_pocket_steps_aside():
    grid, ctg, ctx, fctx = scene(CORRIDOR)
    a = obs(0, (1, 3), (1, 5), [((1, 4), (1, 1))])
    result = decide(ctx, fctx, a, UniformEvaluator(0.0))
    # the only order that lets both pass: A ducks into the pocket while B moves on
    assert result.action == UP
    best = result.joint_actions[result.chosen_child]
    assert tuple(best) == (UP, LEFT)


def test_corridor_both_robots_pass_when_each_plans_for_itself():
    grid, ctg, ctx, fctx = scene(CORRIDOR)
    pos = np.array([[1, 3], [1, 4]])
    goals = [(1, 5), (1, 1)]
    best = [2, 3]
    reached = [None, None]
    for t in range(12):
        acts = []
        for i in range(2):
            if reached[i] is not None:
                acts.append(WAIT)
                continue
            me, other = tuple(pos[i]), tuple(pos[1 - i])
            seen = [] if reached[1 - i] is not None else [(other, goals[1 - i])]
            o = obs(i, me, goals[i], seen if reached[1 - i] is None else [])
            best[i] = min(best[i], ctg.distance(me, goals[i]))
            acts.append(decide(ctx, fctx, o, UniformEvaluator(0.0), d_best=best[i]).action)
        pos, _ = apply_moves(grid.obstacles, pos, np.array(acts))
        for i in range(2):
            if reached[i] is None and tuple(pos[i]) == goals[i]:
                reached[i] = t + 1
    assert reached[0] is not None and reached[1] is not None, reached
    assert max(reached) <= 8


def test_one_step_from_goal_takes_that_step():
    grid, ctg, ctx, fctx = scene("""
.......
.#.#.#.
.......
""")
    o = obs(0, (2, 2), (2, 3), [((0, 2), (2, 0)), ((2, 5), (0, 0))])
    for on_goal in ("vanish", "continue"):
        assert decide(ctx, fctx, o, ShortestPathEvaluator(), MatsLpConfig(on_goal=on_goal)).action == RIGHT


def test_alone_the_robot_follows_a_shortest_path_to_its_goal():
    grid, ctg, ctx, fctx = scene(open_maze_text())
    start, goal = (1, 1), (13, 13)
    d0 = ctg.distance(start, goal)
    me, best = start, d0
    for step in range(d0):
        result = decide(ctx, fctx, obs(0, me, goal, []), ShortestPathEvaluator(), d_best=best)
        nxt = (me[0] + int(MOVES[result.action, 0]), me[1] + int(MOVES[result.action, 1]))
        assert ctg.distance(nxt, goal) == ctg.distance(me, goal) - 1, (step, me, result.action)
        me, best = nxt, min(best, ctg.distance(nxt, goal))
    assert me == goal


def open_maze_text():
    grid = load_map("maze-15-1-4")
    return grid.to_text()


def test_same_seed_same_result_and_visit_counts():
    grid = load_map("random-16-10-2")
    ctg = CostToGo(grid)
    ctx, fctx = MapContext(grid, ctg, 5), FeatureContext(grid, 5, ctg)
    o = obs(0, (5, 5), (12, 12), [((5, 6), (0, 0)), ((6, 5), (15, 15)), ((4, 4), (10, 2))])
    o = Observation(0, 0, o.position, o.goal, 0, tuple(p for p in o.others if grid.is_free(*p[0]) and grid.is_free(*p[1])), 5)
    for cfg in (MatsLpConfig(expansions=120), MatsLpConfig(expansions=120, policy="random")):
        r1 = decide(ctx, fctx, o, ShortestPathEvaluator(), cfg, seed=7)
        r2 = decide(ctx, fctx, o, ShortestPathEvaluator(), cfg, seed=7)
        assert r1.action == r2.action
        np.testing.assert_array_equal(r1.visit_counts, r2.visit_counts)
        assert r1.expansions == r2.expansions == 120
        assert r1.visit_counts.sum() == 120


def test_search_result_shapes_and_counts():
    grid, ctg, ctx, fctx = scene(CORRIDOR)
    o = obs(0, (1, 3), (1, 5), [((1, 4), (1, 1))])
    r = decide(ctx, fctx, o, UniformEvaluator(0.0), MatsLpConfig(expansions=50))
    nc = len(r.visit_counts)
    # A at (1,3): wait, up, left, right; B at (1,4): wait, left, right
    assert nc == 4 * 3
    assert r.joint_actions.shape == (nc, 2) and r.prior.shape == (nc,) and r.q_values.shape == (nc,)
    assert r.visit_counts.sum() == r.expansions == 50
    # every robot still in play at every node (root included) is either evaluated or a cache hit
    uncached = decide(ctx, fctx, o, UniformEvaluator(0.0), MatsLpConfig(expansions=50, cache="off"))
    assert uncached.cache_hits == 0 and r.cache_hits > 0
    assert r.evaluations + r.cache_hits == uncached.evaluations <= 2 * 51
    np.testing.assert_array_equal(r.visit_counts, uncached.visit_counts)
    np.testing.assert_allclose(r.prior.sum(), 1.0)
    # root prior = 0.4 * uniform-evaluator prior (uniform) + 0.6 * uniform
    np.testing.assert_allclose(r.prior, 1.0 / nc)


def test_no_proximal_only_the_planning_robot_branches():
    grid, ctg, ctx, fctx = scene(CORRIDOR)
    # A at (1,5) (wait or left), B at (1,1) heading right with a free cell ahead
    o = obs(0, (1, 5), (1, 1), [((1, 1), (1, 5))])
    r = decide(ctx, fctx, o, ShortestPathEvaluator(), MatsLpConfig(expansions=30, planning_agents=1))
    assert sorted(r.joint_actions[:, 0].tolist()) == [WAIT, LEFT]
    # B's action is its CostTracer argmax (right, toward its goal) in every root child
    assert set(r.joint_actions[:, 1].tolist()) == {RIGHT}


def test_time_budget_stops_early():
    grid = load_map("random-24-20-0")
    ctg = CostToGo(grid)
    ctx, fctx = MapContext(grid, ctg, 5), FeatureContext(grid, 5, ctg)
    free = [tuple(c) for c in np.argwhere(grid.free)]
    o = obs(0, free[40], free[-1], [])
    r = decide(ctx, fctx, o, ShortestPathEvaluator(), MatsLpConfig(expansions=100000, time_budget_ms=5))
    assert 1 <= r.expansions < 100000


@pytest.mark.parametrize("field,value", [
    ("expansions", 0), ("planning_agents", 0), ("c_puct", -1.0), ("gamma", 0.0), ("gamma", 1.5),
    ("root_exploration", 1.2), ("reward", 0.0), ("time_budget_ms", 0), ("value_combine", "max"),
    ("on_goal", "teleport"), ("policy", "greedy"), ("cache", "global"), ("imdp_radius", -1),
    ("expansions", 2.5), ("rollout_depth", -1),
])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"MatsLpConfig\.{field}"):
        MatsLpConfig(**{field: value})


def test_config_defaults_are_the_papers():
    c = MatsLpConfig()
    assert (c.expansions, c.planning_agents, c.c_puct, c.gamma, c.root_exploration) == (250, 3, 4.4, 0.96, 0.6)
    assert c.time_budget_ms is None and c.imdp_radius == 5 and c.obs_radius == 5


def test_reusing_repeated_states_changes_no_decision_in_a_crowd():
    # Eight robots packed in a warehouse aisle: many joint actions end in the same state (blocked
    # moves are waits), which the search reuses; "off" recomputes everything and must agree.
    grid = load_map("warehouse")
    ctg = CostToGo(grid)
    ctx, fctx = MapContext(grid, ctg, 5), FeatureContext(grid, 5, ctg)
    free = [tuple(int(v) for v in c) for c in np.argwhere(grid.free)]
    rng = np.random.default_rng(4)
    me = free[len(free) // 2]
    near = [c for c in free if c != me and abs(c[0] - me[0]) + abs(c[1] - me[1]) <= 3]
    others = [(near[i], free[int(rng.integers(len(free)))]) for i in rng.choice(len(near), 7, replace=False)]
    o = obs(0, me, free[int(rng.integers(len(free)))], others)
    for evaluator in (ShortestPathEvaluator(), UniformEvaluator(0.1)):
        reused = decide(ctx, fctx, o, evaluator, MatsLpConfig(expansions=200))
        fresh = decide(ctx, fctx, o, evaluator, MatsLpConfig(expansions=200, cache="off"))
        np.testing.assert_array_equal(reused.visit_counts, fresh.visit_counts)
        np.testing.assert_array_equal(reused.q_values, fresh.q_values)
        assert reused.action == fresh.action
        assert reused.distinct_states < reused.expansions + 1 == fresh.distinct_states  # states did repeat


def test_a_decision_leaves_the_garbage_collector_as_it_found_it():
    import gc

    grid, ctg, ctx, fctx = scene(CORRIDOR)
    o = obs(0, (1, 3), (1, 5), [((1, 4), (1, 1))])
    was = gc.isenabled()
    try:
        for state in (True, False):
            (gc.enable if state else gc.disable)()
            decide(ctx, fctx, o, UniformEvaluator(0.0), MatsLpConfig(expansions=20))
            assert gc.isenabled() is state
    finally:
        (gc.enable if was else gc.disable)()


def test_root_prior_is_the_mixed_product_of_the_branching_robots_probabilities():
    # Three robots in an open room, all branching (K = 3): the prior of joint action
    # (a0, a1, a2) is P0(a0) P1(a1) P2(a2) over the non-blocked actions, normalised, then
    # mixed 0.4 / 0.6 with uniform.
    grid, ctg, ctx, fctx = scene("""
.......
.......
.......
.......
""")
    o = obs(0, (1, 1), (3, 6), [((0, 2), (3, 0)), ((2, 2), (0, 6))])
    evaluator = ShortestPathEvaluator(sharpness=3.0)
    config = MatsLpConfig(expansions=30)
    r = decide(ctx, fctx, o, evaluator, config)
    model = Imdp.from_observation(ctx, o, ctg.distance(o.position, o.goal))
    keys = model.situation_keys(model.root, range(model.n))
    probs, _ = evaluator(ctx.features(keys, "window"))
    joint = r.joint_actions
    # (1, 1) and (2, 2) have all five actions; (0, 2) on the top row cannot go up
    assert joint.shape[1] == 3 and len(joint) == 5 * 4 * 5 and not (joint[:, 1] == UP).any()
    product = probs[0, joint[:, 0]] * probs[1, joint[:, 1]] * probs[2, joint[:, 2]]
    expected = 0.4 * product / product.sum() + 0.6 / len(joint)
    np.testing.assert_allclose(r.prior, expected, rtol=1e-12)


def test_a_shared_cache_holds_what_the_evaluator_says():
    from mats_ros.planning.mcts import SituationCache

    grid, ctg, ctx, fctx = scene(CORRIDOR)
    o = obs(0, (1, 3), (1, 5), [((1, 4), (1, 1))])
    evaluator = ShortestPathEvaluator()
    config = MatsLpConfig(expansions=40)
    model = Imdp.from_observation(ctx, o, ctg.distance(o.position, o.goal))
    cache = SituationCache()
    first = search(None, model, evaluator, config, np.random.default_rng(0), cache)
    assert len(cache) == first.evaluations > 0
    keys = list(cache.slot)
    probs, values = evaluator(ctx.features(keys, "window"))
    for key, p, v in zip(keys, probs, values):
        row, value, best = cache.get(key)
        np.testing.assert_allclose(row, p, rtol=1e-12)
        assert value == pytest.approx(float(v)) and best == int(np.argmax(p))
    again = search(None, model, evaluator, config, np.random.default_rng(0), cache)
    assert again.evaluations == 0 and again.action == first.action  # every situation known now
    np.testing.assert_array_equal(again.visit_counts, first.visit_counts)
    cache.clear()
    assert len(cache) == 0 and cache.get(keys[0]) is None
