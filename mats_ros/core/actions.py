"""The five grid actions, in POGEMA's numbering. Coordinates are ``(row, col)``."""

import numpy as np

WAIT, UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3, 4
NUM_ACTIONS = 5

#: ``MOVES[a]`` is the ``(d_row, d_col)`` of action ``a``; shape ``[5, 2]``.
MOVES = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]], dtype=np.int64)
MOVES.setflags(write=False)

ACTION_NAMES = ("wait", "up", "down", "left", "right")
