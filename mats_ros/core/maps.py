"""Map files and map generators.

Formats:
- MovingAI ``.map`` (the MAPF benchmark format): a ``type``/``height``/``width``/``map`` header,
  then ``height`` rows; ``.``, ``G``, ``S`` are free, ``@``, ``O``, ``T``, ``W`` blocked.
- POGEMA text: ``#`` blocked, ``.`` free; cell markers ``@`` start-only, ``$`` goal-only,
  ``!`` free but never a start or goal. With any marker present, ``.`` cells are both.

Generators: random maps (POGEMA's obstacle draw), mazes with a given corridor width, and the
33x46 warehouse of the paper (RHCR's layout, written with cell markers).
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
    "<path>.map | <path>": "a MovingAI .map file or a POGEMA text map file",
}

_RANDOM = re.compile(r"^random-(\d+)-(\d+(?:\.\d+)?)-(\d+)$")
_MAZE = re.compile(r"^maze-(\d+)-(\d+)-(\d+)(?:-loops(\d+))?$")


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
    path = Path(name)
    if path.exists():
        return load_map_file(path)
    raise ValueError(f"unknown map {name!r}: not a file, and not one of {', '.join(MAP_FAMILIES)}")


def _check_range(field: str, value: int, lo: int, hi: int) -> None:
    if not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ValueError(f"{field} must be an integer in [{lo}, {hi}], got {value!r}")
