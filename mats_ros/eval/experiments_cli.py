"""``mats-ros experiment random|mazes|warehouse|ablation|dense|heldout``: one of the paper's experiment families.

Progress goes to stderr; ``<out>/<family>.csv`` (one row per episode, resumable) and
``<out>/<family>.png`` (throughput vs robots with 95 % confidence intervals) are written, and a
summary table is printed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    from .experiments import DEFAULT_PLANNERS, FAMILIES, FAMILY_PLANNERS

    p.add_argument("family", choices=sorted(FAMILIES), help="; ".join(f"{k}: {v}" for k, v in FAMILIES.items()).replace("%", "%%"))
    p.add_argument("--quick", action="store_true", help="reduced grid (64 steps, fewer maps/robots/seeds; "
                   "dense: 16 steps, one instance per map kind)")
    p.add_argument("--planners", help="comma-separated planner specs, name[@label][:key=value;key=value] "
                   f"(default: {','.join(DEFAULT_PLANNERS)}; "
                   + "; ".join(f"{f}: {','.join(ps)}" for f, ps in FAMILY_PLANNERS.items()) + ")")
    p.add_argument("--out", default="experiments", help="output directory (default: ./experiments)")
    p.add_argument("--jobs", type=int, default=1, help="episodes run in parallel processes (default 1)")
    p.add_argument("--group", action="append", default=[], metavar="PREFIX",
                   help="run only the episodes whose group (a table row: 'warehouse 33x46', 'maze 17-21', "
                        "...) starts with PREFIX; repeatable. Another process may run the other groups "
                        "into the same --out (rows are appended whole)")
    p.add_argument("--no-checkpoints", action="store_true",
                   help="do not save episodes part-way (default: every 5 minutes to OUT/checkpoints/, resumed "
                        "when the same command runs again, removed when the episode's row is written)")
    p.add_argument("--status", action="store_true",
                   help="run nothing: show each episode saved part-way under OUT/checkpoints/ (step, goals and "
                        "CPU so far; whether this checkout resumes it) and exit")


def split_planners(text: str) -> list[str]:
    """``"a,b:k=v;k2=v2"`` -> ``["a", "b:k=v;k2=v2"]`` (options inside a spec use ``;``)."""
    return [p.strip() for p in text.split(",") if p.strip()]


def run(args: argparse.Namespace) -> int:
    from .experiments import (ExperimentStopped, family_planners, format_table, plot, plot_throughput_vs_robots,
                              read_rows, run_family, summarize)

    if args.jobs < 1:
        print("mats-ros experiment: --jobs must be >= 1", file=sys.stderr)
        return 2
    if args.planners:
        planners = split_planners(args.planners)
    else:
        planners = list(family_planners(args.family))
    out = Path(args.out)
    if args.status:
        return show_status(out / "checkpoints")
    try:
        csv_path = run_family(args.family, planners, out, args.quick, args.jobs, groups=args.group,
                              checkpoints=not args.no_checkpoints)
        rows = [r for r in read_rows(csv_path) if r["family"] == args.family]
    except ValueError as exc:
        print(f"mats-ros experiment: {exc}", file=sys.stderr)
        return 2
    except ExperimentStopped as exc:
        print(f"mats-ros experiment: {exc}", file=sys.stderr)
        return 128 + exc.signum
    png = plot(rows, out / f"{args.family}.png", f"{args.family}{' (quick)' if args.quick else ''}")
    by_robots = plot_throughput_vs_robots(rows, out / f"{args.family}_throughput_vs_robots.png",
                                          f"{args.family}: throughput vs robots{' (quick)' if args.quick else ''}")
    print(format_table(summarize(rows)))
    print(f"csv: {csv_path}\nplot: {png}\nthroughput vs robots: {by_robots} (numbers: {by_robots.with_suffix('.csv')})")
    return 0


def show_status(checkpoints: Path) -> int:
    """Print one line per checkpoint file under ``checkpoints``; 2 when one is not a checkpoint."""
    from .checkpoint import checkpoint_status, describe_status

    files = sorted(checkpoints.glob("*.ckpt"))
    if not files:
        print(f"no episode saved part-way under {checkpoints}")
    rc = 0
    for path in files:
        try:
            print(f"{path.name}: {describe_status(checkpoint_status(path))}")
        except ValueError as exc:
            print(f"mats-ros experiment: {exc}", file=sys.stderr)
            rc = 2
    return rc
