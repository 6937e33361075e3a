"""Shortest-path cost-to-go on the 4-connected free cells, one BFS per goal, cached.

The BFS runs in compiled code (``scipy.sparse.csgraph``, unit weights); a goal costs about
0.3 ms on a 64x64 map and every free cell of such a map takes about a second in one batched call.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, shortest_path

from .grid import Cell, GridMap

#: Distance of a cell that cannot reach the goal (obstacles included). Larger than any path.
UNREACHABLE = np.int32(1 << 20)


class CostToGo:
    """Cost-to-go fields of one map.

    ``field(goal)`` is ``int32 [H, W]``: steps from each cell to ``goal`` along free cells,
    :data:`UNREACHABLE` for obstacles and for cells in another connected component.
    Fields are computed on first use and kept in an LRU cache of ``cache_size`` goals.
    """

    def __init__(self, grid: GridMap, cache_size: int = 4096):
        self.grid = grid
        self.cache_size = cache_size
        free = grid.free
        self._index = np.full(grid.shape, -1, dtype=np.int64)
        self._cells = np.argwhere(free)  # [n, 2], row-major
        self._index[free] = np.arange(len(self._cells))
        self._graph = _free_cell_graph(self._index)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        n_comp, labels = connected_components(self._graph, directed=False)
        self._component = np.full(grid.shape, -1, dtype=np.int64)
        self._component[free] = labels
        self.num_components = int(n_comp)

    @property
    def num_free(self) -> int:
        return len(self._cells)

    @property
    def component_labels(self) -> np.ndarray:
        """``int64 [H, W]`` connected-component label of every cell (-1 for obstacles)."""
        return self._component

    def component(self, cell: Cell) -> int:
        """Connected-component label of a free cell (-1 for an obstacle)."""
        return int(self._component[cell])

    def field(self, goal: Cell) -> np.ndarray:
        """``int32 [H, W]`` distances to ``goal`` (read-only, shared through the cache)."""
        node = int(self._index[goal[0], goal[1]])
        if node < 0:
            raise ValueError(f"goal {tuple(goal)} is not a free cell of map {self.grid.name!r}")
        cached = self._cache.get(node)
        if cached is not None:
            self._cache.move_to_end(node)
            return cached
        dist = shortest_path(self._graph, method="D", directed=True, unweighted=True, indices=node)
        out = self._scatter(dist)
        self._cache[node] = out
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return out

    def distance(self, cell: Cell, goal: Cell) -> int:
        return int(self.field(goal)[cell[0], cell[1]])

    def all_fields(self, chunk: int = 512) -> np.ndarray:
        """Distances from every free cell as goal: ``int16 [n_free, H, W]`` (-1 = unreachable).

        Computed in chunks of ``chunk`` goals; rows follow the free cells in row-major order.
        """
        n = self.num_free
        h, w = self.grid.shape
        out = np.full((n, h, w), -1, dtype=np.int16)
        free = self.grid.free
        for lo in range(0, n, chunk):
            hi = min(n, lo + chunk)
            d = shortest_path(self._graph, method="D", directed=True, unweighted=True, indices=np.arange(lo, hi))
            d[np.isinf(d)] = -1
            out[lo:hi][:, free] = d.astype(np.int16)
        return out

    def _scatter(self, dist: np.ndarray) -> np.ndarray:
        out = np.full(self.grid.shape, UNREACHABLE, dtype=np.int32)
        finite = np.isfinite(dist)
        cells = self._cells[finite]
        out[cells[:, 0], cells[:, 1]] = dist[finite].astype(np.int32)
        out.setflags(write=False)
        return out


def _free_cell_graph(index: np.ndarray) -> sp.csr_matrix:
    """Symmetric adjacency of the free cells; ``index`` is ``[H, W]`` node ids, -1 = blocked."""
    rows, cols = [], []
    for a, b in ((index[:, :-1], index[:, 1:]), (index[:-1, :], index[1:, :])):
        m = (a >= 0) & (b >= 0)
        rows += [a[m], b[m]]
        cols += [b[m], a[m]]
    r, c = np.concatenate(rows), np.concatenate(cols)
    n = int(index.max()) + 1 if index.size and index.max() >= 0 else 0
    return sp.csr_matrix((np.ones(len(r), dtype=np.float64), (r, c)), shape=(n, n))
