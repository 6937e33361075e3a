"""Congestion-aware paths: the static penalty, the seen-robot memory and the A* over both."""

from __future__ import annotations

import heapq
from collections import deque

import numpy as np
import pytest

from mats_ros.core.grid import GridMap
from mats_ros.core.maps import parse_pogema_text
from mats_ros.core.observation import Observation
from mats_ros.core.congestion import (CongestionPaths, ParkedRobots, SeenCounts, against_lane,
                                      compute_static_penalty, entry_surcharge, static_penalty)

# Two routes from (0, 0) to (0, 6): the top row (6 steps) and round the bottom (10 steps).
RING = "......." "\n" ".#####." "\n" "......."
TOP = [(0, c) for c in range(7)]
BOTTOM = [(0, 0), (1, 0)] + [(2, c) for c in range(7)] + [(1, 6), (0, 6)]


def bfs_avg(grid: GridMap) -> np.ndarray:
    """Mean BFS distance from each free cell to every other cell it reaches (plain python)."""
    out = np.zeros(grid.shape)
    for r0, c0 in np.argwhere(grid.free).tolist():
        dist = {(r0, c0): 0}
        todo = deque([(r0, c0)])
        while todo:
            r, c = todo.popleft()
            for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if grid.is_free(nr, nc) and (nr, nc) not in dist:
                    dist[(nr, nc)] = dist[(r, c)] + 1
                    todo.append((nr, nc))
        out[r0, c0] = sum(dist.values()) / (len(dist) - 1) if len(dist) > 1 else 0.0
    return out


def dijkstra_cost(grid: GridMap, entry: np.ndarray, start, goal) -> float:
    """Least sum of entry costs from start to goal (plain python, no heuristic)."""
    best = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return d
        if d > best[(r, c)]:
            continue
        for v in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if grid.is_free(*v) and d + entry[v] < best.get(v, np.inf):
                best[v] = d + entry[v]
                heapq.heappush(heap, (best[v], v))
    return np.inf


def test_static_penalty_of_a_line_has_the_known_values():
    grid = GridMap("line5", np.zeros((1, 5), dtype=bool))
    # avg: ends (1+2+3+4)/4 = 2.5, next (1+1+2+3)/4 = 1.75, middle (2+1+1+2)/4 = 1.5
    np.testing.assert_allclose(static_penalty(grid)[0], [1.0, 2.5 / 1.75, 2.5 / 1.5, 2.5 / 1.75, 1.0])


def test_the_hub_of_a_cross_costs_most_and_the_arm_tips_least():
    text = "\n".join(["###.###"] * 3 + ["......."] + ["###.###"] * 3)
    grid = parse_pogema_text(text)
    pen = static_penalty(grid)
    free = grid.free
    assert np.unravel_index(np.argmax(np.where(free, pen, -1)), pen.shape) == (3, 3)
    assert (pen[3, 3] > pen[free & ((np.indices(pen.shape) != 3).any(axis=0))]).all()
    for tip in ((0, 3), (6, 3), (3, 0), (3, 6)):
        assert pen[tip] == pytest.approx(1.0)
    assert (pen[grid.obstacles] == 0).all()


def test_static_penalty_matches_a_plain_bfs_on_random_maps_with_several_components():
    rng = np.random.default_rng(7)
    for k in range(6):
        grid = GridMap(f"rand{k}", rng.random((7, 9)) < 0.35)
        avg = bfs_avg(grid)
        mask = grid.free & (avg > 0)
        want = np.zeros(grid.shape)
        want[grid.free] = 1.0  # cells that reach no other cell
        want[mask] = avg.max() / avg[mask]
        np.testing.assert_allclose(compute_static_penalty(grid, chunk=5), want)


def test_static_penalty_is_cached_per_map_fingerprint_and_read_only():
    obstacles = parse_pogema_text(RING).obstacles
    a, b = GridMap("a", obstacles), GridMap("b", obstacles.copy())
    assert static_penalty(a) is static_penalty(b)
    with pytest.raises(ValueError):
        static_penalty(a)[0, 0] = 5.0
    other = GridMap("c", np.zeros((3, 7), dtype=bool))
    assert static_penalty(other) is not static_penalty(a)


def test_seen_counts_add_each_sighting_and_reset_on_a_new_goal():
    seen = SeenCounts((3, 7))
    one = Observation(0, 0, (0, 0), (0, 6), 0, (((0, 3), (2, 2)), ((2, 1), (0, 0))))
    seen.update(one)
    seen.update(Observation(0, 1, (0, 1), (0, 6), 0, (((0, 3), (2, 2)),)))
    assert seen.counts[0, 3] == 2 and seen.counts[2, 1] == 1 and seen.counts.sum() == 3
    # same goal cell, but a new assignment: the memory starts again
    seen.update(Observation(0, 2, (0, 2), (0, 6), 1, (((1, 0), (0, 0)),)))
    assert seen.counts[1, 0] == 1 and seen.counts.sum() == 1


def test_the_path_detours_round_a_cell_where_robots_were_seen_repeatedly():
    grid = parse_pogema_text(RING)
    paths = CongestionPaths(grid)
    seen = SeenCounts(grid.shape)
    assert paths.path((0, 0), (0, 6)) == TOP
    seen.update(Observation(0, 0, (0, 0), (0, 6), 0, (((0, 3), (0, 0)),)))
    # one sighting costs 1; the detour at least 3 more (three extra cells of penalty >= 1)
    assert paths.path((0, 0), (0, 6), seen.counts) == TOP
    for t in range(1, 10):
        seen.update(Observation(0, t, (0, 0), (0, 6), 0, (((0, 3), (0, 0)),)))
    assert paths.path((0, 0), (0, 6), seen.counts) == BOTTOM
    assert paths.path((0, 0), (0, 6), seen.counts, dynamic_weight=0.0) == TOP
    seen.update(Observation(0, 10, (0, 0), (0, 6), 1, ()))  # a new goal: the sightings are forgotten
    assert paths.path((0, 0), (0, 6), seen.counts) == TOP


def test_a_cell_is_parked_after_that_many_consecutive_sightings_and_freed_by_one_without():
    parked = ParkedRobots((3, 7), after=3)
    standing = (((0, 3), (2, 2)),)
    assert not parked.update(Observation(0, 0, (0, 0), (0, 6), 0, standing)).any()
    assert not parked.update(Observation(0, 1, (0, 0), (0, 6), 0, standing + (((2, 1), (0, 0)),))).any()
    now = parked.update(Observation(0, 2, (0, 0), (0, 6), 0, standing + (((2, 1), (0, 0)),)))
    assert now[0, 3] and now.sum() == 1  # (2, 1) was seen twice only
    # a new goal does not matter (what is parked is the present), an empty sighting does
    assert parked.update(Observation(0, 3, (0, 0), (0, 6), 1, standing))[0, 3]
    assert not parked.update(Observation(0, 4, (0, 0), (0, 6), 1, ())).any()
    assert parked.steps.sum() == 0
    with pytest.raises(ValueError, match="after must be an integer >= 1"):
        ParkedRobots((3, 7), after=0)


def test_the_path_goes_round_a_parked_robot_that_sightings_alone_would_pass():
    grid = parse_pogema_text(RING)
    paths = CongestionPaths(grid)
    seen, parked = SeenCounts(grid.shape), ParkedRobots(grid.shape, after=3)
    for t in range(3):  # three sightings cost 3: the detour costs at least 4 more
        o = Observation(0, t, (0, 0), (0, 6), 0, (((0, 3), (0, 0)),))
        counts, now = seen.update(o), parked.update(o)
    assert paths.path((0, 0), (0, 6), counts) == TOP
    assert paths.path((0, 0), (0, 6), entry_surcharge(counts, 1.0, now, 10.0), 1.0) == BOTTOM
    assert paths.path((0, 0), (0, 6), entry_surcharge(counts, 1.0, now, 0.0), 1.0) == TOP
    np.testing.assert_array_equal(entry_surcharge(counts, 2.0, None, 10.0), 2.0 * counts)


def test_astar_finds_the_dijkstra_optimum_on_random_maps():
    rng = np.random.default_rng(11)
    checked = 0
    for k in range(25):
        grid = GridMap(f"rand{k}", rng.random((8, 8)) < 0.25)
        paths = CongestionPaths(grid)
        dynamic = rng.integers(0, 4, grid.shape).astype(float) * (rng.random(grid.shape) < 0.4)
        weight = float(rng.choice([0.0, 0.5, 2.0]))
        entry = paths.static + weight * dynamic
        free = [tuple(c) for c in np.argwhere(grid.free).tolist()]
        for _ in range(6):
            start = free[rng.integers(len(free))]
            goal = free[rng.integers(len(free))]
            want = dijkstra_cost(grid, entry, start, goal)
            got = paths.path(start, goal, dynamic, weight)
            if not np.isfinite(want):
                assert got == []
                continue
            assert got[0] == start and got[-1] == goal
            assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 and grid.is_free(*b) for a, b in zip(got, got[1:]))
            assert paths.path_cost(got, dynamic, weight) == pytest.approx(want)
            assert paths.heuristic(goal)[start] == pytest.approx(dijkstra_cost(grid, paths.static, start, goal))
            checked += 1
    assert checked > 80  # most pairs were connected, so the comparison was made


def test_bad_cells_are_refused_by_name():
    grid = parse_pogema_text(RING)
    paths = CongestionPaths(grid)
    with pytest.raises(ValueError, match=r"goal \(1, 3\) is not a free cell"):
        paths.path((0, 0), (1, 3))
    with pytest.raises(ValueError, match=r"start \(1, 2\) is not a free cell"):
        paths.path((1, 2), (0, 6))


# ---- one-way lanes ---------------------------------------------------------------------------

def test_against_lane_marks_the_moves_that_break_the_street_pattern():
    src = np.array([[0, 0], [0, 1], [1, 0], [1, 1], [0, 0], [1, 0], [0, 1], [1, 1]])
    dst = np.array([[0, 1], [0, 0], [1, 1], [1, 0], [1, 0], [0, 0], [1, 1], [0, 1]])
    # row 0 runs east, row 1 west; column 0 runs south, column 1 north
    np.testing.assert_array_equal(against_lane(src, dst), [0, 1, 1, 0, 0, 1, 1, 0])


def test_lanes_send_a_robot_round_by_the_lane_that_runs_its_way():
    grid = GridMap("two-rows", np.zeros((2, 7), dtype=bool))
    ones = np.ones(grid.shape)
    straight = [(1, c) for c in range(7)]  # east along row 1, a westbound lane
    assert CongestionPaths(grid, static=ones).path((1, 0), (1, 6)) == straight
    # straight: 6 moves against the lane, 6 * (1 + L); round by row 0 (eastbound): one move
    # against a lane (north up column 0, or east on row 1 then north up column 1, northbound),
    # five or six eastward moves on row 0, south down column 6: 8 + L
    assert CongestionPaths(grid, static=ones, lanes=0.2).path((1, 0), (1, 6)) == straight  # 7.2 < 8.2
    wide = CongestionPaths(grid, static=ones, lanes=0.5)
    path = wide.path((1, 0), (1, 6))  # 8.5 < 9
    assert wide.path_cost(path) == pytest.approx(8.5)
    assert sum(a[0] == b[0] == 1 for a, b in zip(path, path[1:])) <= 1  # at most one move on row 1
    assert path[-2] == (0, 6)
    assert wide.heuristic((1, 6))[1, 0] == pytest.approx(8.5)
    assert wide.static_step_ahead((1, 0), (1, 6), 2)[0] == 0
    # the way back runs with the lane: straight west along row 1
    assert wide.path((1, 6), (1, 0)) == straight[::-1]


def test_astar_with_lanes_finds_the_dijkstra_optimum_on_random_maps():
    rng = np.random.default_rng(12)
    checked = 0
    for k in range(20):
        grid = GridMap(f"lanes{k}", rng.random((8, 9)) < 0.25)
        lanes = float(rng.choice([0.5, 1.0, 3.0]))
        paths = CongestionPaths(grid, lanes=lanes)
        dynamic = rng.integers(0, 4, grid.shape).astype(float) * (rng.random(grid.shape) < 0.4)

        def edge(u, v, entry):
            return entry[v] + lanes * float(against_lane(np.array([u]), np.array([v]))[0])

        free = [tuple(c) for c in np.argwhere(grid.free).tolist()]
        for _ in range(6):
            start, goal = free[rng.integers(len(free))], free[rng.integers(len(free))]
            want = dijkstra_edges(grid, lambda u, v: edge(u, v, paths.static + dynamic), start, goal)
            got = paths.path(start, goal, dynamic)
            if not np.isfinite(want):
                assert got == []
                continue
            assert paths.path_cost(got, dynamic) == pytest.approx(want)
            assert paths.heuristic(goal)[start] == pytest.approx(
                dijkstra_edges(grid, lambda u, v: edge(u, v, paths.static), start, goal))
            checked += 1
    assert checked > 60


def dijkstra_edges(grid: GridMap, cost, start, goal) -> float:
    """Least sum of ``cost(u, v)`` over a path's moves (plain python, no heuristic)."""
    best = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == goal:
            return d
        if d > best[u]:
            continue
        r, c = u
        for v in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if grid.is_free(*v) and d + cost(u, v) < best.get(v, np.inf):
                best[v] = d + cost(u, v)
                heapq.heappush(heap, (best[v], v))
    return np.inf


@pytest.mark.parametrize("bad", [-1.0, float("inf"), float("nan"), True, "1"])
def test_a_bad_lane_surcharge_is_refused(bad):
    with pytest.raises(ValueError, match="lanes"):
        CongestionPaths(parse_pogema_text(RING), lanes=bad)
