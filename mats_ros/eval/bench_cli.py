"""``mats-ros bench``: one in-process episode, a table or one JSON object."""

from __future__ import annotations

import argparse
import json
import sys

from ..core.observation import DEFAULT_OBS_RADIUS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--map", default="warehouse", help="built-in map name or map file (see 'mats-ros maps')")
    p.add_argument("--agents", type=int, default=64, help="number of robots")
    p.add_argument("--seed", type=int, default=0, help="instance seed (POGEMA-compatible)")
    p.add_argument("--steps", type=int, default=512, help="episode length")
    p.add_argument("--planner", default="greedy", help="planner name (see --list-planners)")
    p.add_argument("--obs-radius", type=int, default=DEFAULT_OBS_RADIUS,
                   help="field-of-view radius R (window 2R+1); a network planner needs its weights' window")
    p.add_argument("--expansions", type=int, help="MCTS expansions per decision (mats-lp)")
    p.add_argument("--time-budget-ms", type=float, help="anytime mode: search budget per robot-step (mats-lp)")
    p.add_argument("--planning-agents", type=int, help="K, robots that branch over all actions (mats-lp)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="any other planner config field (JSON value), repeatable; e.g. sample=false makes "
                        "cost-tracer take the argmax (it samples by default)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when stderr is not a terminal")
    p.add_argument("--list-planners", action="store_true", help="list planner names and exit")


def planner_config(args: argparse.Namespace) -> dict:
    config: dict = {}
    for key in ("expansions", "time_budget_ms", "planning_agents"):
        if getattr(args, key) is not None:
            config[key] = getattr(args, key)
    config.update(parse_options(args.option))
    return config


def parse_options(items: list[str]) -> dict:
    """``["KEY=VALUE", ...]`` -> ``{KEY: value}``, each value read as JSON when it parses, else
    kept as the string (so ``sample=false`` is a bool and ``weights=costtracer-distilled`` a name)."""
    config: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--option expects KEY=VALUE, got {item!r}")
        try:
            config[key] = json.loads(value)
        except json.JSONDecodeError:
            config[key] = value
    return config


def run(args: argparse.Namespace) -> int:
    from ..core.maps import load_map
    from ..planning.registry import planner_names
    from .progress import ProgressBar
    from .runner import run_episode

    if args.list_planners:
        for name, text in planner_names().items():
            print(f"{name:28s} {text}")
        return 0
    try:
        grid = load_map(args.map)
        config = planner_config(args)
        bar = ProgressBar(args.steps, f"{args.planner} {grid.name} x{args.agents}", force=args.progress)
        result = run_episode(grid, args.agents, args.seed, args.planner, args.steps, config, args.obs_radius,
                             progress=lambda t, total, world: bar.update(t, f"thr {world.throughput:.3f}"))
    except ValueError as exc:
        print(f"mats-ros bench: {exc}", file=sys.stderr)
        return 2
    return print_summary(args, result, config)


def print_summary(args: argparse.Namespace, result, config: dict, **extra) -> int:
    """Print the episode's summary plus ``map``, ``planner_config`` and ``extra`` fields: one JSON
    line with ``--json``, else one ``key value`` line each (floats to 4 decimals). Returns 0."""
    summary = result.summary()
    summary["map"] = args.map
    summary["planner_config"] = config
    summary.update(extra)
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            text = f"{value:.4f}" if isinstance(value, float) else str(value)
            print(f"{key:16s} {text}")
    return 0
