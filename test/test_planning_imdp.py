"""The IMDP: which robots it holds, its world rules, its reward, what it shows the policy."""

import numpy as np
import pytest

from mats_ros.core.distances import CostToGo
from mats_ros.core.maps import load_map, parse_pogema_text
from mats_ros.core.observation import Observation, observe_all
from mats_ros.core.rules import padded_obstacles, resolve_moves
from mats_ros.planning.fast_rules import step_cells
from mats_ros.planning.imdp import Imdp, MapContext, imdp_robots, situation_features
from mats_ros.policy.features import FeatureContext, features_from_observation


def ctx_of(text: str) -> MapContext:
    grid = parse_pogema_text(text.strip(), "<test>", "test")
    return MapContext(grid, CostToGo(grid), 5)


def test_fast_rules_equal_core_rules_on_random_scenes():
    rng = np.random.default_rng(0)
    for trial in range(3000):
        h, w = rng.integers(2, 7, size=2)
        obstacles = rng.random((h, w)) < 0.2
        free = np.argwhere(~obstacles)
        if len(free) < 2:
            continue
        n = int(rng.integers(1, min(len(free), 8) + 1))
        cells_rc = free[rng.choice(len(free), n, replace=False)]
        blocked = padded_obstacles(obstacles).ravel()
        wp = w + 2
        cells = ((cells_rc[:, 0] + 1) * wp + cells_rc[:, 1] + 1).tolist()
        actions = rng.integers(0, 5, size=n).tolist()
        done = resolve_moves(blocked, wp, cells, actions)
        delta = (0, -wp, wp, -1, 1)  # one cell per action from a cell: equal cells = equal moves
        assert step_cells(tuple(blocked.tolist()), wp, tuple(cells), actions) == tuple(
            c + delta[a] for c, a in zip(cells, done)), trial


def test_imdp_holds_robots_within_five_bfs_steps_sorted_by_distance():
    # The robot at (1, 7) is in view (Chebyshev 4) but 12 BFS steps away behind the wall.
    ctx = ctx_of("""
.........
.#######.
.........
""")
    me = (0, 3)
    others = (((0, 5), (2, 8)), ((1, 0), (0, 0)), ((2, 3), (0, 8)), ((0, 4), (2, 0)))
    obs = Observation(0, 0, me, (2, 2), 0, tuple(sorted(others)), 5)
    robots = imdp_robots(ctx, obs, 5)
    # BFS distances from (0,3): (0,4)=1, (0,5)=2, (1,0)=4, (2,3)=7 -> excluded
    assert [p for p, _ in robots] == [(0, 3), (0, 4), (0, 5), (1, 0)]
    assert [g for _, g in robots] == [(2, 2), (2, 0), (2, 8), (0, 0)]


def test_reward_only_for_strictly_better_distance_and_freeze_on_goal():
    ctx = ctx_of("""
......
""")
    # robot 0 at (0,2) heading to (0,0); robot 1 at (0,4) heading to (0,5)
    model = Imdp(ctx, [((0, 2), (0, 0)), ((0, 4), (0, 5))], d_best_self=2, reward=0.1)
    s0 = model.root
    s1, r, newly = model.step(s0, (3, 0))        # 0 moves left: closer than its best
    assert r == pytest.approx(0.05) and newly == ()
    s2, r, _ = model.step(s1, (4, 0))            # back right: no reward
    assert r == 0.0
    s3, r, _ = model.step(s2, (3, 0))            # (0,1) again: not better than best 1
    assert r == 0.0
    s4, r, newly = model.step(s3, (3, 4))        # both reach their goals
    assert r == pytest.approx(0.1) and newly == (0, 1)
    assert s4.frozen == (True, True)
    s5, r, _ = model.step(s4, (4, 3))            # frozen robots wait
    assert s5.cells == s4.cells and r == 0.0


def test_planner_memory_d_best_gives_no_reward_for_a_cell_already_beaten():
    ctx = ctx_of("""
.....
""")
    model = Imdp(ctx, [((0, 3), (0, 0))], d_best_self=1)   # it was at distance 1 before
    _, r, _ = model.step(model.root, (3,))                  # distance 2: not better than 1
    assert r == 0.0


@pytest.mark.parametrize("normalisation", ["window", "centre"])
def test_situation_features_equal_the_policys_features_of_the_observation(normalisation):
    grid = load_map("random-16-20-3")
    ctg = CostToGo(grid)
    ctx = MapContext(grid, ctg, 5)
    fctx = FeatureContext(grid, 5, ctg, normalisation=normalisation)
    rng = np.random.default_rng(1)
    free = np.argwhere(grid.free)
    cells = free[rng.choice(len(free), 6, replace=False)]
    goals = free[rng.choice(len(free), 6, replace=False)]
    # keep only robots within 5 BFS steps of robot 0, so the IMDP holds every robot it sees
    obs = observe_all(0, cells, goals, np.zeros(6, dtype=np.int64), 5)[0]
    near = imdp_robots(ctx, obs, 5)
    obs = Observation(0, 0, obs.position, obs.goal, 0, tuple(sorted(near[1:])), 5)
    d_now = ctg.distance(obs.position, obs.goal)
    model = Imdp.from_observation(ctx, obs, d_best_self=d_now - 3)
    keys = model.situation_keys(model.root, [0])
    theirs = features_from_observation(fctx, obs, d_now - 3)
    np.testing.assert_array_equal(situation_features(fctx, model.situations_of(model.root, [(0, keys[0])]))[0], theirs)
    np.testing.assert_array_equal(ctx.features(keys, normalisation)[0], theirs)


@pytest.mark.parametrize("normalisation", ["window", "centre"])
@pytest.mark.parametrize("name", ["random-16-25-5", "warehouse", "maze-15-2-1"])
def test_fast_features_equal_the_policys_features_batch_on_random_states(name, normalisation):
    grid = load_map(name)
    ctg = CostToGo(grid)
    ctx, fctx = MapContext(grid, ctg, 5), FeatureContext(grid, 5, ctg, normalisation=normalisation)
    rng = np.random.default_rng(2)
    free = [tuple(int(v) for v in c) for c in np.argwhere(grid.free)]
    for trial in range(30):
        n = int(rng.integers(1, 9))
        pick = rng.choice(len(free), 2 * n, replace=False)
        robots = [(free[pick[i]], free[pick[n + i]]) for i in range(n)]
        model = Imdp(ctx, robots, d_best_self=int(rng.integers(1, 80)))
        state = model.root
        for _ in range(int(rng.integers(0, 6))):
            state, _, _ = model.step(state, rng.integers(0, 5, size=n).tolist())
        live = [u for u in range(n) if not state.frozen[u]]
        keys = model.situation_keys(state, live)
        ref = situation_features(fctx, model.situations_of(state, list(zip(live, keys))))
        np.testing.assert_array_equal(ctx.features(keys, normalisation), ref)
