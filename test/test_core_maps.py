"""Map files, generators and the warehouse layout."""

import numpy as np
import pytest

from mats_ros.core.distances import CostToGo
from mats_ros.core.maps import (MapFormatError, load_map, load_map_file, maze_map, parse_movingai,
                                parse_pogema_text, random_map, warehouse_map)

MOVINGAI = """type octile
height 3
width 4
map
..@.
.TG.
S.W.
"""


def test_movingai_map_is_read_with_its_cell_classes():
    grid = parse_movingai(MOVINGAI, "tiny.map")
    np.testing.assert_array_equal(grid.obstacles, [[0, 0, 1, 0], [0, 1, 0, 0], [0, 0, 1, 0]])
    assert not grid.has_markers and grid.name == "tiny"


@pytest.mark.parametrize("text,line,words", [
    (MOVINGAI.replace("width 4", "width 5"), 5, "width 5"),
    (MOVINGAI.replace(".TG.", ".TX."), 6, "unknown cell 'X' at column 3"),
    (MOVINGAI.replace("height 3", "height three"), 4, "'height' must be a positive integer"),
    (MOVINGAI.replace("map\n", ""), 4, "header"),
    (MOVINGAI + "....\n", 8, "after the last map row"),
    ("type octile\nheight 3\nwidth 4\nmap\n....\n", 6, "expected 3 map rows"),
])
def test_bad_movingai_files_name_the_line(text, line, words):
    with pytest.raises(MapFormatError) as err:
        parse_movingai(text, "bad.map")
    assert err.value.line == line and words in str(err.value) and str(err.value).startswith(f"bad.map:{line}:")


def test_pogema_text_with_markers_lists_starts_and_goals_row_major():
    grid = parse_pogema_text("\n  @.$\n  #!.\n", "m.txt")
    np.testing.assert_array_equal(grid.obstacles, [[0, 0, 0], [1, 0, 0]])
    assert grid.start_cells == ((0, 0), (0, 1), (1, 2))
    assert grid.goal_cells == ((0, 1), (0, 2), (1, 2))


def test_pogema_text_without_markers_has_none():
    grid = parse_pogema_text("..#\n...")
    assert not grid.has_markers and grid.obstacles.sum() == 1


@pytest.mark.parametrize("text,line,words", [
    ("...\n..\n", 2, "row has 2 cells"),
    ("...\n.x.\n", 2, "unknown cell 'x' at column 2"),
    ("\n\n", 1, "no rows"),
])
def test_bad_pogema_text_names_the_line(text, line, words):
    with pytest.raises(MapFormatError) as err:
        parse_pogema_text(text, "p.txt")
    assert err.value.line == line and words in str(err.value)


def test_map_files_load_by_path(tmp_path):
    (tmp_path / "a.map").write_text(MOVINGAI)
    (tmp_path / "b.txt").write_text("..\n.#\n")
    assert load_map(str(tmp_path / "a.map")).obstacles.sum() == 3
    assert load_map_file(tmp_path / "b.txt").obstacles.sum() == 1
    with pytest.raises(MapFormatError, match="cannot read"):
        load_map_file(tmp_path / "missing.map")
    with pytest.raises(ValueError, match="unknown map"):
        load_map("nowhere-7")


def test_random_map_is_pogemas_obstacle_draw():
    from pogema import GridConfig
    from pogema.generator import generate_obstacles

    for size, density, seed in [(20, 0.2, 3), (24, 0.15, 0), (8, 0.3, 11)]:
        ours = random_map(size, density, seed).obstacles
        theirs = generate_obstacles(GridConfig(size=size, density=density, seed=seed))
        np.testing.assert_array_equal(ours, theirs.astype(bool))
    assert load_map("random-24-15-0").name == "random-24-15-0"


@pytest.mark.parametrize("size,width", [(25, 1), (25, 2), (10, 1), (30, 2), (21, 3)])
def test_mazes_are_connected_with_corridors_of_the_given_width(size, width):
    grid = maze_map(size, width, seed=7)
    assert grid.shape == (size, size)
    assert CostToGo(grid).num_components == 1
    # no 2x2 free block in one-wide mazes; corridors of width w contain w x w free blocks
    free = grid.free
    blocks = free[:-1, :-1] & free[1:, :-1] & free[:-1, 1:] & free[1:, 1:]
    assert blocks.any() == (width > 1)
    assert not np.array_equal(maze_map(size, width, 7).obstacles, maze_map(size, width, 8).obstacles)


def _room_graph_cycles(grid, width):
    """Independent cycles of the room graph of a maze: edges - rooms + 1 (0 for a tree)."""
    step = width + 1
    k = (grid.shape[0] - 1) // step
    free = grid.free
    edges = sum(bool(free[1 + (r + 1) * step - 1, 1 + c * step]) for r in range(k - 1) for c in range(k))
    edges += sum(bool(free[1 + r * step, 1 + (c + 1) * step - 1]) for r in range(k) for c in range(k - 1))
    return edges - k * k + 1


@pytest.mark.parametrize("width", [1, 2])
def test_perfect_mazes_are_trees_and_loops_add_cycles_to_the_same_maze(width):
    perfect = maze_map(25, width, seed=3)
    looped = load_map(f"maze-25-{width}-3-loops20")
    assert looped.name == f"maze-25-{width}-3-loops20"
    assert _room_graph_cycles(perfect, width) == 0
    k = 24 // (width + 1)
    inner_walls_left = 2 * k * (k - 1) - (k * k - 1)
    # about 20 % of the walls left standing are opened (binomial; this seed is well inside)
    assert 0.1 * inner_walls_left <= _room_graph_cycles(looped, width) <= 0.3 * inner_walls_left
    assert np.all(looped.free[perfect.free])           # only walls are removed
    np.testing.assert_array_equal(maze_map(25, width, 3, loops=0.0).obstacles, perfect.obstacles)
    with pytest.raises(ValueError, match="loops"):
        maze_map(25, width, 3, loops=1.5)


def test_warehouse_layout_matches_the_paper():
    grid = warehouse_map()
    assert grid.shape == (33, 46)
    assert len(grid.start_cells) == 192 and len(grid.goal_cells) == 480
    assert grid.obstacles.sum() == 8 * 3 * 10
    assert grid.obstacles[2, 7:17].all() and not grid.obstacles[2, 17] and grid.obstacles[30, 29:39].all()
    assert all(c in (1, 2, 4, 5, 40, 41, 43, 44) and r % 4 for r, c in grid.start_cells)
    assert all(r % 2 == 1 and 7 <= c <= 38 and c not in (17, 28) for r, c in grid.goal_cells)
    assert CostToGo(grid).num_components == 1
    # round trip through POGEMA's text format keeps the markers
    again = parse_pogema_text(grid.to_text())
    assert again.start_cells == grid.start_cells and again.goal_cells == grid.goal_cells


# ----------------------------------------------------------------------------- the POGEMA benchmark's generators

from mats_ros.core.instances import make_instance  # noqa: E402
from mats_ros.core.maps import (benchmark_maze_name, benchmark_maze_params, benchmark_random_name,  # noqa: E402
                                benchmark_random_params, scatter_map, wall_maze_map)

# First start cells of the benchmark's published 64-robot lifelong scenarios (POGEMA benchmark,
# 01-random and 02-mazes, scenarios of validation-{random,mazes}-seed-000 and mazes seed-001).
PUBLISHED_STARTS = {
    "random-000": [[9, 4], [6, 2], [1, 3], [19, 13], [13, 2], [7, 2], [10, 3], [13, 3]],
    "mazes-000": [[2, 2], [14, 20], [8, 6], [5, 20], [0, 0], [18, 5], [16, 4], [9, 8]],
    "mazes-001": [[2, 17], [10, 6], [14, 4], [18, 9], [5, 10], [0, 0], [5, 6], [15, 6]],
}


def test_scatter_map_blocks_exactly_the_asked_count_with_a_known_seeded_layout():
    grid = scatter_map(4, 5, 6, seed=0)
    assert grid.to_text() == "##...\n..#..\n....#\n#..#."
    assert grid.name == "scatter-4x5-6-0" and load_map(grid.name).to_text() == grid.to_text()
    assert int(scatter_map(18, 21, 60, seed=2).obstacles.sum()) == 60
    assert not scatter_map(3, 3, 0, seed=1).obstacles.any() and scatter_map(3, 3, 9, seed=1).obstacles.all()


def test_wall_maze_known_seeded_layout_and_name_round_trip():
    grid = wall_maze_map(5, 7, walls=4, components=3, straight=0.8, seed=1)
    assert grid.to_text() == ".....#.\n.#.#.#.\n.#.....\n.###...\n......."
    assert grid.name == "wallmaze-5x7-4-3-0.8-1" and load_map(grid.name).to_text() == grid.to_text()
    assert not wall_maze_map(17, 19, walls=0, components=3, straight=0.8, seed=5).obstacles.any()


@pytest.mark.parametrize("call,words", [
    (lambda: wall_maze_map(18, 19, 4, 3, 0.8, 0), "height must be odd"),
    (lambda: wall_maze_map(17, 19, 4, 0, 0.8, 0), "components"),
    (lambda: wall_maze_map(17, 19, 4, 3, 1.5, 0), "straight"),
    (lambda: scatter_map(4, 5, 21, 0), "obstacles"),
])
def test_benchmark_generators_refuse_bad_parameters_by_name(call, words):
    with pytest.raises(ValueError, match=words):
        call()


def test_benchmark_params_known_answers_sides_17_to_21():
    assert benchmark_random_params(0) == (20, 21, 64) and benchmark_random_name(0) == "scatter-20x21-64-0"
    assert benchmark_maze_name(0) == "wallmaze-21x21-47-3-0.7516527635528529-0"
    assert load_map(benchmark_random_name(0)).fingerprint() == "104c6f43ce3c0e9f"
    assert load_map(benchmark_maze_name(0)).fingerprint() == "6b1ce669a9d6ac92"
    for seed in range(20):
        h, w, n = benchmark_random_params(seed)
        assert 17 <= h <= 21 and 17 <= w <= 21 and 0.1 * h * w - 1 <= n < 0.3 * h * w
        h, w, walls, components, straight = benchmark_maze_params(seed)
        assert h in (17, 19, 21) and w in (17, 19, 21) and 1 <= components <= 8 and 0.75 <= straight < 0.85


def test_benchmark_maps_draw_the_published_scenarios_start_cells():
    """Map seed k is the benchmark's validation map k: POGEMA's instance draw (seed 0) on it gives
    the published scenario's start cells."""
    cases = {"random-000": benchmark_random_name(0), "mazes-000": benchmark_maze_name(0),
             "mazes-001": benchmark_maze_name(1)}
    for key, name in cases.items():
        inst = make_instance(load_map(name), 64, 0)
        assert inst.starts[:8].tolist() == PUBLISHED_STARTS[key], key


@pytest.mark.parametrize("seed", range(10))
def test_benchmark_maps_of_the_dense_family_hold_64_robots_each_goal_reachable(seed):
    """The generators do not promise one connected component; each robot's start and goal are
    drawn inside one component, and the 10 maps of each kind hold the family's 64 robots."""
    for name in (benchmark_random_name(seed), benchmark_maze_name(seed)):
        grid = load_map(name)
        ctg = CostToGo(grid)
        inst = make_instance(grid, 64, 0)
        assert len({tuple(s) for s in inst.starts.tolist()}) == 64
        for start, goal in zip(inst.starts.tolist(), inst.first_goals.tolist()):
            assert ctg.component(tuple(start)) == ctg.component(tuple(goal))


def test_benchmark_generators_agree_with_pogema_toolbox():
    rg = pytest.importorskip("pogema_toolbox.generators.random_generator")
    mg = pytest.importorskip("pogema_toolbox.generators.maze_generator")

    def blocked(text):
        return np.array([[ch == "#" for ch in row] for row in text.split("\n")])

    mazes = mg.MazeRangeSettings(width_min=17, width_max=21, height_min=17, height_max=21)
    for seed in range(40):
        ours = load_map(benchmark_random_name(seed)).obstacles
        np.testing.assert_array_equal(ours, blocked(rg.generate_map(rg.MapRangeSettings().sample(seed))))
        ours = load_map(benchmark_maze_name(seed)).obstacles
        np.testing.assert_array_equal(ours, blocked(mg.MazeGenerator.generate_maze(**mazes.sample(seed))))
    for width, height, comps, straight in ((7, 5, 1, 0.5), (9, 12, 8, 0.9), (30, 21, 4, 0.0)):
        text = mg.MazeGenerator.generate_maze(width, height, 0.4, comps, straight, seed=3)
        h, w = 2 * (height // 2) + 1, 2 * (width // 2) + 1
        walls = int((h + 2) * (w + 2) * 0.4 // comps)
        np.testing.assert_array_equal(wall_maze_map(h, w, walls, comps, straight, 3).obstacles, blocked(text))
