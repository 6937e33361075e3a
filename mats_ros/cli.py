"""``mats-ros``: one command, sub-commands per job.

Sub-commands live with their layer and are imported only when used (so ``mats-ros maps``
never imports torch or rclpy): each module offers ``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS = {
    "bench": ("mats_ros.viz.bench_cli", "run one in-process episode and print throughput and decision cost"),
    "maps": ("mats_ros.eval.maps_cli", "list the built-in map families (or render one map)"),
    "train": ("mats_ros.policy.train_cli", "train the CostTracer policy with PPO on CPU"),
    "experiment": ("mats_ros.eval.experiments_cli", "run one of the paper's experiment families"),
    "distill": ("mats_ros.eval.distill_cli", "collect MATS-LP's search targets and train a CostTracer toward them"),
    "fleet": ("mats_ros.ros.fleet_cli", "start the ROS 2 world simulator and planner processes"),
    "replay": ("mats_ros.viz.replay", "re-run a recorded episode (MCAP) through the rules and check it"),
    "render": ("mats_ros.viz.render_cli", "draw a recorded episode as an animated SVG or a PNG still"),
}


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(prog="mats-ros", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"mats-ros {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in SUBCOMMANDS.items():
        # every option's default in its --help
        p = sub.add_parser(name, help=help_text, description=help_text,
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        p.set_defaults(_module=module)
        try:
            importlib.import_module(module).add_arguments(p)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            p.set_defaults(_missing=f"'mats-ros {name}' is not available in this build ({module} missing)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "_missing", None):
        print(args._missing, file=sys.stderr)
        return 2
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
