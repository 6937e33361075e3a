"""The static map as ``nav_msgs/OccupancyGrid`` data, and back.

Cell ``(row, col)`` is ``data[row * width + col]``: 100 blocked, 0 free; resolution 1 m per
cell, origin at (0, 0), so a cell's x is its column and its y its row (row 0 is the map's top
line in the map files, and y = 0 in ROS). Start/goal markers are not sent: planners need only
the obstacles. Plain Python; :func:`to_msg`/:func:`from_msg` import ``nav_msgs`` when called.
"""

from __future__ import annotations

import numpy as np

from ..core.grid import GridMap

BLOCKED, FREE = 100, 0


def grid_to_cells(grid: GridMap) -> list[int]:
    """Row-major occupancy values ``int [H*W]``."""
    return np.where(grid.obstacles, BLOCKED, FREE).astype(np.int8).ravel().tolist()


def cells_to_grid(height: int, width: int, data, name: str = "ros-map") -> GridMap:
    """A :class:`GridMap` from row-major occupancy values; unknown (-1) counts as blocked.

    Raises ``ValueError`` naming the field when the sizes disagree.
    """
    a = np.asarray(data, dtype=np.int16)
    if height < 1 or width < 1:
        raise ValueError(f"info.height/info.width must be positive, got {height}x{width}")
    if a.shape != (height * width,):
        raise ValueError(f"data has {a.size} cells, info says {height}x{width} = {height * width}")
    return GridMap(name, (a != FREE).reshape(height, width))


def to_msg(grid: GridMap, frame_id: str = "map"):
    from nav_msgs.msg import OccupancyGrid

    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.info.resolution = 1.0
    msg.info.width = grid.width
    msg.info.height = grid.height
    msg.info.origin.orientation.w = 1.0
    msg.data = grid_to_cells(grid)
    return msg


def from_msg(msg, name: str = "ros-map") -> GridMap:
    return cells_to_grid(int(msg.info.height), int(msg.info.width), msg.data, name)
