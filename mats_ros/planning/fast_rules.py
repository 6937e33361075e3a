"""The world rules specialised for the handful of robots of an IMDP.

Most simulated steps have no conflict at all. When every robot's target is free of obstacles,
distinct from every other target and from every robot's current cell, POGEMA's resolution
changes nothing, so the proposals are returned as they are; any other step goes through
:func:`mats_ros.core.rules.resolve_moves`, the single source of the rules. A test checks that
both agree on random inputs.
"""

from __future__ import annotations

from ..core.rules import resolve_moves


def resolve_few(blocked_flat, width_padded: int, cells: tuple[int, ...] | list[int],
                actions: tuple[int, ...] | list[int]) -> list[int]:
    """Same contract as :func:`mats_ros.core.rules.resolve_moves` (flat ids of a padded grid).

    ``blocked_flat`` may be any indexable of booleans (a list is fastest here).
    """
    delta = (0, -width_padded, width_padded, -1, 1)
    occupied = set(cells)
    seen = set()
    for c, a in zip(cells, actions):
        if a:
            t = c + delta[a]
            if blocked_flat[t] or t in occupied or t in seen:
                return resolve_moves(blocked_flat, width_padded, list(cells), list(actions))
            seen.add(t)
    return list(actions)
