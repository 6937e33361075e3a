"""Map files and map generators.

Formats:
- MovingAI ``.map`` (the MAPF benchmark format): a ``type``/``height``/``width``/``map`` header,
  then ``height`` rows; ``.``, ``G``, ``S`` are free, ``@``, ``O``, ``T``, ``W`` blocked.
- POGEMA text: ``#`` blocked, ``.`` free; cell markers ``@`` start-only, ``$`` goal-only,
  ``!`` free but never a start or goal. With any marker present, ``.`` cells are both.

Generators: random maps (POGEMA's obstacle draw), mazes with a given corridor width, the
33x46 warehouse of the paper (RHCR's layout, written with cell markers), and the POGEMA
benchmark's two 17-21 cell generators (the ``pogema-toolbox`` random scatter and its wall-growing
maze), written from their description and checked against the toolbox by the tests.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Union

import numpy as np

from .grid import GridMap

MOVINGAI_FREE = frozenset(".GS")
MOVINGAI_BLOCKED = frozenset("@OTW")
POGEMA_MARKERS = frozenset("@$!")


class MapFormatError(ValueError):
    """A map file or text that cannot be read; the message names the source and line."""

    def __init__(self, source: str, line: int, problem: str):
        self.source, self.line, self.problem = source, line, problem
        super().__init__(f"{source}:{line}: {problem}")


# ----------------------------------------------------------------------------- parsing

def parse_movingai(text: str, source: str = "<string>", name: str | None = None) -> GridMap:
    """Parse a MovingAI ``.map`` file's text. Raises :class:`MapFormatError`."""
    lines = text.splitlines()
    header: dict[str, str] = {}
    i = 0
    while i < len(lines):
        raw = lines[i].strip()
        i += 1
        if not raw:
            continue
        if raw.lower() == "map":
            break
        parts = raw.split()
        if len(parts) != 2 or parts[0].lower() not in ("type", "height", "width"):
            raise MapFormatError(source, i, f"expected a 'type', 'height', 'width' or 'map' header line, got {raw!r}")
        header[parts[0].lower()] = parts[1]
    else:
        raise MapFormatError(source, max(len(lines), 1), "missing the 'map' line that ends the header")
    for key in ("height", "width"):
        if key not in header:
            raise MapFormatError(source, i, f"header has no '{key}' line")
        if not header[key].isdigit() or int(header[key]) < 1:
            raise MapFormatError(source, i, f"'{key}' must be a positive integer, got {header[key]!r}")
    height, width = int(header["height"]), int(header["width"])
    rows = lines[i:i + height]
    if len(rows) < height:
        raise MapFormatError(source, len(lines) + 1, f"expected {height} map rows, found {len(rows)}")
    obstacles = np.zeros((height, width), dtype=bool)
    for r, row in enumerate(rows):
        line_no = i + r + 1
        row = row.rstrip("\r\n")
        if len(row) != width:
            raise MapFormatError(source, line_no, f"row has {len(row)} cells, the header says width {width}")
        for c, ch in enumerate(row):
            if ch in MOVINGAI_BLOCKED:
                obstacles[r, c] = True
            elif ch not in MOVINGAI_FREE:
                raise MapFormatError(source, line_no, f"unknown cell {ch!r} at column {c + 1}")
    for extra, row in enumerate(lines[i + height:], start=i + height + 1):
        if row.strip():
            raise MapFormatError(source, extra, "text after the last map row")
    return GridMap(name or Path(source).stem, obstacles)


def parse_pogema_text(text: str, source: str = "<string>", name: str | None = None) -> GridMap:
    """Parse POGEMA's text map format (``#``, ``.``, ``@``, ``$``, ``!``). Raises :class:`MapFormatError`.

    Blank lines are skipped; leading/trailing spaces on a row are ignored, as POGEMA does.
    """
    rows: list[tuple[int, str]] = []
    for line_no, raw in enumerate(text.splitlines(), start=1):
        row = raw.strip()
        if not row:
            continue
        if " " in row or "\t" in row:
            raise MapFormatError(source, line_no, "whitespace inside a map row")
        rows.append((line_no, row))
    if not rows:
        raise MapFormatError(source, 1, "the map has no rows")
    width = len(rows[0][1])
    obstacles = np.zeros((len(rows), width), dtype=bool)
    starts, goals = [], []
    has_markers = False
    for r, (line_no, row) in enumerate(rows):
        if len(row) != width:
            raise MapFormatError(source, line_no, f"row has {len(row)} cells, the first row has {width}")
        for c, ch in enumerate(row):
            if ch == "#":
                obstacles[r, c] = True
                continue
            if ch == ".":
                starts.append((r, c))
                goals.append((r, c))
            elif ch == "@":
                starts.append((r, c))
            elif ch == "$":
                goals.append((r, c))
            elif ch != "!":
                raise MapFormatError(source, line_no, f"unknown cell {ch!r} at column {c + 1} (expected one of # . @ $ !)")
            has_markers = has_markers or ch in POGEMA_MARKERS
    if has_markers:
        return GridMap(name or Path(source).stem, obstacles, tuple(starts), tuple(goals))
    return GridMap(name or Path(source).stem, obstacles)


def load_map_file(path: Union[str, Path]) -> GridMap:
    """Read a ``.map`` (MovingAI) or POGEMA text map file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise MapFormatError(str(path), 0, f"cannot read the file: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise MapFormatError(str(path), 1, "the file is not text") from exc
    if path.suffix == ".map" or text.lstrip().lower().startswith("type "):
        return parse_movingai(text, str(path), path.stem)
    return parse_pogema_text(text, str(path), path.stem)


# ----------------------------------------------------------------------------- generators

def random_map(size: int, density: float, seed: int) -> GridMap:
    """A ``size x size`` map whose cells are blocked independently with probability ``density``.

    Uses the same draw as POGEMA (``default_rng(seed).binomial(1, density, (size, size))``), so
    ``random_map(s, d, k)`` is POGEMA's random grid for ``GridConfig(size=s, density=d, seed=k)``.
    """
    _check_range("size", size, 2, 4096)
    if not 0.0 <= density <= 1.0:
        raise ValueError(f"density must be in [0, 1], got {density}")
    obstacles = np.random.default_rng(seed).binomial(1, density, (size, size)).astype(bool)
    return GridMap(f"random-{size}-{round(density * 100)}-{seed}", obstacles)


def maze_map(size: int, corridor_width: int, seed: int, loops: float = 0.0) -> GridMap:
    """A ``size x size`` maze (depth-first carving) with corridors ``corridor_width`` wide.

    The lattice has ``k = (size - 1) // (corridor_width + 1)`` rooms a side, walls one cell thick;
    rows/columns left over at the bottom/right are walls. Every free cell is connected.
    ``loops = 0`` gives a perfect maze (a tree: one route between any two cells). ``loops = f``
    then opens each wall still standing between two neighbouring rooms with probability ``f``,
    drawn after the carving, so the perfect maze of the same seed is a subgraph; this gives the
    cycles that the PRIMAL2 mazes of the paper have.
    """
    _check_range("corridor_width", corridor_width, 1, 64)
    if not 0.0 <= loops <= 1.0:
        raise ValueError(f"maze loops must be a fraction in [0, 1], got {loops!r}")
    step = corridor_width + 1
    k = (size - 1) // step
    if k < 2:
        raise ValueError(f"size {size} is too small for corridors {corridor_width} wide (need >= {2 * step + 1})")
    rng = np.random.default_rng(seed)
    obstacles = np.ones((size, size), dtype=bool)

    def room(r: int, c: int) -> tuple[slice, slice]:
        return slice(1 + r * step, 1 + r * step + corridor_width), slice(1 + c * step, 1 + c * step + corridor_width)

    def open_wall(r: int, c: int, nr: int, nc: int) -> None:
        """Remove the wall between room (r, c) and its neighbour (nr, nc)."""
        rs, cs = room(r, c)
        if nr != r:
            obstacles[max(r, nr) * step, cs] = False
        else:
            obstacles[rs, max(c, nc) * step] = False

    visited = np.zeros((k, k), dtype=bool)
    stack = [(int(rng.integers(k)), int(rng.integers(k)))]
    visited[stack[0]] = True
    obstacles[room(*stack[0])] = False
    while stack:
        r, c = stack[-1]
        options = [(r + dr, c + dc) for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
                   if 0 <= r + dr < k and 0 <= c + dc < k and not visited[r + dr, c + dc]]
        if not options:
            stack.pop()
            continue
        nr, nc = options[int(rng.integers(len(options)))]
        visited[nr, nc] = True
        obstacles[room(nr, nc)] = False
        open_wall(r, c, nr, nc)
        stack.append((nr, nc))
    if loops > 0.0:
        for r in range(k):
            for c in range(k):
                if r + 1 < k and rng.random() < loops:
                    open_wall(r, c, r + 1, c)
                if c + 1 < k and rng.random() < loops:
                    open_wall(r, c, r, c + 1)
    suffix = f"-loops{round(loops * 100):d}" if loops > 0.0 else ""
    return GridMap(f"maze-{size}-{corridor_width}-{seed}{suffix}", obstacles)


# ----------------------------------------------------------------------------- the POGEMA benchmark's generators
# The POGEMA benchmark's random and maze maps (17-21 cells a side) come from pogema-toolbox 0.1.1's
# generators. Both are re-implemented here from what they do (same draws from the same seeded
# numpy Generator), so the maps agree cell for cell with the toolbox's (test_core_maps.py checks
# it when the toolbox is importable). Every parameter that changes the map is in the map's name.

BENCHMARK_SIDES = (17, 21)          # side lengths drawn, inclusive, as the benchmark's maps
BENCHMARK_RANDOM_DENSITY = (0.1, 0.3)
BENCHMARK_MAZE_DENSITY = (0.0, 1.0)
BENCHMARK_MAZE_COMPONENTS = (1, 8)
BENCHMARK_MAZE_STRAIGHT = (0.75, 0.85)


def scatter_map(height: int, width: int, obstacles: int, seed: int) -> GridMap:
    """The toolbox's random map: exactly ``obstacles`` blocked cells on a ``height x width`` grid.

    Cells are drawn with ``default_rng(seed)`` as a column ``integers(0, width)`` then a row
    ``integers(0, height)``; a draw that hits a blocked cell is repeated, until ``obstacles``
    cells are blocked. The free cells need not be connected (instances keep each robot inside
    its component, as POGEMA does). Name: ``scatter-<height>x<width>-<obstacles>-<seed>``.
    """
    _check_range("height", height, 1, 4096)
    _check_range("width", width, 1, 4096)
    _check_range("obstacles", obstacles, 0, height * width)
    rng = np.random.default_rng(seed)
    blocked = np.zeros((height, width), dtype=bool)
    placed = 0
    while placed < obstacles:
        col = int(rng.integers(0, width))
        row = int(rng.integers(0, height))
        if not blocked[row, col]:
            blocked[row, col] = True
            placed += 1
    return GridMap(f"scatter-{height}x{width}-{obstacles}-{seed}", blocked)


def benchmark_random_params(seed: int) -> tuple[int, int, int]:
    """``(height, width, obstacles)`` of the benchmark-style random map of ``seed``: sides drawn in
    17-21 and a density in [0.1, 0.3) from ``default_rng(seed)`` (width, height, density, in this
    order, as the toolbox does); ``obstacles = int(height * width * density)``."""
    rng = np.random.default_rng(seed)
    width = int(rng.integers(BENCHMARK_SIDES[0], BENCHMARK_SIDES[1] + 1))
    height = int(rng.integers(BENCHMARK_SIDES[0], BENCHMARK_SIDES[1] + 1))
    density = float(rng.uniform(*BENCHMARK_RANDOM_DENSITY))
    return height, width, int(width * height * density)


def benchmark_random_name(seed: int) -> str:
    """The map name (``scatter-...``) of :func:`benchmark_random_params` for ``seed``."""
    height, width, obstacles = benchmark_random_params(seed)
    return f"scatter-{height}x{width}-{obstacles}-{seed}"


def wall_maze_map(height: int, width: int, walls: int, components: int, straight: float, seed: int) -> GridMap:
    """The toolbox's maze (PRIMAL2's): walls grown from seed points on a ``height x width`` grid.

    ``height`` and ``width`` are odd (3 or more). On the grid with a one-cell border wall around it
    (``(height + 2) x (width + 2)``), ``walls`` times: a wall starts at a random even cell (column
    drawn first, then row, from ``default_rng(seed)``) and makes up to ``components`` two-cell
    steps; each step picks among the in-bounds neighbours two cells away (order: left, right, up,
    down) with weight ``straight`` for the one that continues the last direction and
    ``1 - straight`` for each other (all equal when none continues it); the target is walled,
    with the cell between, and the wall moves there only if the target is free, while the step's
    direction becomes the last direction either way. The border is then cut off. Free cells need
    not be connected. Name:
    ``wallmaze-<height>x<width>-<walls>-<components>-<straight>-<seed>`` (``straight`` as Python
    writes the float, so the name gives back the same number).
    """
    for field_, value in (("height", height), ("width", width)):
        _check_range(field_, value, 3, 4095)
        if value % 2 == 0:
            raise ValueError(f"wall maze {field_} must be odd, got {value}")
    _check_range("walls", walls, 0, 10 ** 6)
    _check_range("components", components, 1, 4096)
    straight = float(straight)
    if not 0.0 <= straight <= 1.0:
        raise ValueError(f"wall maze straight must be a probability in [0, 1], got {straight!r}")
    rng = np.random.default_rng(seed)
    rows, cols = height + 2, width + 2
    grid = np.zeros((rows, cols), dtype=bool)
    grid[0, :] = grid[-1, :] = True
    grid[:, 0] = grid[:, -1] = True
    for _ in range(walls):
        col = int(rng.integers(0, cols // 2)) * 2
        row = int(rng.integers(0, rows // 2)) * 2
        grid[row, col] = True
        heading = (0, 0)
        for _ in range(components):
            targets = []
            if col > 1:
                targets.append((row, col - 2))
            if col < cols - 2:
                targets.append((row, col + 2))
            if row > 1:
                targets.append((row - 2, col))
            if row < rows - 2:
                targets.append((row + 2, col))
            ahead = (row + heading[0], col + heading[1])
            weights = [straight if t == ahead else 1.0 - straight for t in targets]
            if all(w == straight for w in weights):
                weights = [1.0 / len(weights)] * len(weights)
            else:
                total = sum(weights)
                weights = [w / total for w in weights]
            nr, nc = targets[int(rng.choice(len(targets), p=weights))]
            heading = (nr - row, nc - col)
            if not grid[nr, nc]:
                grid[nr, nc] = True
                grid[(nr + row) // 2, (nc + col) // 2] = True
                row, col = nr, nc
    return GridMap(f"wallmaze-{height}x{width}-{walls}-{components}-{straight!r}-{seed}", grid[1:-1, 1:-1].copy())


def benchmark_maze_params(seed: int) -> tuple[int, int, int, int, float]:
    """``(height, width, walls, components, straight)`` of the benchmark-style maze of ``seed``.

    Drawn from ``default_rng(seed)`` in the toolbox's order: width and height in 17-21 (made odd:
    ``2 * (n // 2) + 1``, so 17, 19 or 21), a density in [0, 1), components in 1-8, a go-straight
    probability in [0.75, 0.85);
    ``walls = int((height + 2) * (width + 2) * density // components)``.
    """
    rng = np.random.default_rng(seed)
    width = int(rng.integers(BENCHMARK_SIDES[0], BENCHMARK_SIDES[1] + 1))
    height = int(rng.integers(BENCHMARK_SIDES[0], BENCHMARK_SIDES[1] + 1))
    density = float(rng.uniform(*BENCHMARK_MAZE_DENSITY))
    components = int(rng.integers(BENCHMARK_MAZE_COMPONENTS[0], BENCHMARK_MAZE_COMPONENTS[1] + 1))
    straight = float(rng.uniform(*BENCHMARK_MAZE_STRAIGHT))
    height, width = 2 * (height // 2) + 1, 2 * (width // 2) + 1
    walls = int((height + 2) * (width + 2) * density // components)
    return height, width, walls, components, straight


def benchmark_maze_name(seed: int) -> str:
    """The map name (``wallmaze-...``) of :func:`benchmark_maze_params` for ``seed``."""
    height, width, walls, components, straight = benchmark_maze_params(seed)
    return f"wallmaze-{height}x{width}-{walls}-{components}-{straight!r}-{seed}"


WAREHOUSE_SHELF_COLUMNS = ((7, 16), (18, 27), (29, 38))
WAREHOUSE_START_COLUMNS = (1, 2, 4, 5, 40, 41, 43, 44)


def warehouse_text() -> str:
    """The 33x46 RHCR warehouse in POGEMA's marker format.

    Shelves (``#``): rows 2, 6, ..., 30, columns 7-16, 18-27, 29-38. Goal cells (``$``): the odd
    rows 1-31 in the shelf columns (480 cells, beside the shelves). Start cells (``@``): columns
    1, 2, 4, 5, 40, 41, 43, 44 in rows not divisible by 4 (192 cells). Everything else ``!``.
    """
    height, width = 33, 46
    shelf_cols = {c for lo, hi in WAREHOUSE_SHELF_COLUMNS for c in range(lo, hi + 1)}
    rows = []
    for r in range(height):
        row = []
        for c in range(width):
            if r % 4 == 2 and 2 <= r <= 30 and c in shelf_cols:
                row.append("#")
            elif r % 2 == 1 and 1 <= r <= 31 and c in shelf_cols:
                row.append("$")
            elif c in WAREHOUSE_START_COLUMNS and r % 4 != 0:
                row.append("@")
            else:
                row.append("!")
        rows.append("".join(row))
    return "\n".join(rows)


def warehouse_map() -> GridMap:
    """The paper's 33x46 warehouse (192 start cells, 480 goal cells)."""
    return parse_pogema_text(warehouse_text(), "<warehouse>", "warehouse")


# ----------------------------------------------------------------------------- names

MAP_FAMILIES = {
    "warehouse": "the paper's 33x46 RHCR warehouse: 192 start cells at the ends, 480 goal cells beside the shelves",
    "random-<size>-<density%>-<seed>": "random obstacles, POGEMA's draw (e.g. random-24-20-0)",
    "maze-<size>-<corridor width>-<seed>": "a perfect maze with corridors of the given width (e.g. maze-25-1-0)",
    "maze-<size>-<corridor width>-<seed>-loops<pct>": "the same maze with pct % of its remaining inner walls opened "
                                                      "(cycles, e.g. maze-25-1-0-loops20)",
    "scatter-<height>x<width>-<obstacles>-<seed>": "exactly that many obstacles scattered, the POGEMA benchmark's "
                                                   "random generator (e.g. scatter-20x21-64-0)",
    "wallmaze-<height>x<width>-<walls>-<components>-<straight>-<seed>": "walls grown from seed points, the POGEMA "
                                                                       "benchmark's maze generator (e.g. "
                                                                       "wallmaze-19x19-18-8-0.8-6)",
    "<path>.map | <path>": "a MovingAI .map file or a POGEMA text map file",
}

_RANDOM = re.compile(r"^random-(\d+)-(\d+(?:\.\d+)?)-(\d+)$")
_MAZE = re.compile(r"^maze-(\d+)-(\d+)-(\d+)(?:-loops(\d+))?$")
_SCATTER = re.compile(r"^scatter-(\d+)x(\d+)-(\d+)-(\d+)$")
_WALL_MAZE = re.compile(r"^wallmaze-(\d+)x(\d+)-(\d+)-(\d+)-((?:0|1)(?:\.\d+)?(?:e-\d+)?)-(\d+)$")


def load_map(name_or_path: Union[str, Path]) -> GridMap:
    """A built-in map by name (see :data:`MAP_FAMILIES`) or a map file by path."""
    name = str(name_or_path)
    if name == "warehouse":
        return warehouse_map()
    m = _RANDOM.match(name)
    if m:
        return random_map(int(m[1]), float(m[2]) / 100.0, int(m[3]))
    m = _MAZE.match(name)
    if m:
        return maze_map(int(m[1]), int(m[2]), int(m[3]), int(m[4] or 0) / 100.0)
    m = _SCATTER.match(name)
    if m:
        return scatter_map(*(int(g) for g in m.groups()))
    m = _WALL_MAZE.match(name)
    if m:
        return wall_maze_map(int(m[1]), int(m[2]), int(m[3]), int(m[4]), float(m[5]), int(m[6]))
    path = Path(name)
    if path.exists():
        return load_map_file(path)
    raise ValueError(f"unknown map {name!r}: not a file, and not one of {', '.join(MAP_FAMILIES)}")


def _check_range(field: str, value: int, lo: int, hi: int) -> None:
    if not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ValueError(f"{field} must be an integer in [{lo}, {hi}], got {value!r}")
