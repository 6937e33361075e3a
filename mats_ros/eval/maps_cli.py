"""``mats-ros maps``: the built-in map families, or one map rendered as text."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", nargs="?", help="render this map (built-in name or file) instead of listing")


def run(args: argparse.Namespace) -> int:
    from ..core.maps import MAP_FAMILIES, load_map

    if args.name:
        grid = load_map(args.name)
        print(f"# {grid.name}: {grid.height}x{grid.width}, {grid.num_free} free cells"
              + (f", {len(grid.start_cells)} start / {len(grid.goal_cells)} goal cells" if grid.has_markers else ""))
        print(grid.to_text())
        return 0
    for name, text in MAP_FAMILIES.items():
        print(f"{name:40s} {text}")
    return 0
