"""``mats-ros distill``: collect MATS-LP's search targets, and train a CostTracer toward them.

    mats-ros distill collect --map warehouse --agents 96 --seed 100 --steps 256 --out T.npz [--option K=V]
    mats-ros distill train --base W.pt --out DIR T1.npz T2.npz ... [--epochs 8 --hard 1.0 ...]

``collect``: :func:`mats_ros.eval.search_targets.collect_episode`. ``train``:
:func:`mats_ros.policy.distill.distill`, then the runtime files (``DIR/costtracer.{pt,npz,onnx}``)
and ``DIR/distill.json`` (the record: data, options, held-out loss per epoch).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True)
    c = sub.add_parser("collect", help="run one episode and save the search targets",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    c.add_argument("--map", default="warehouse", help="built-in map name or map file")
    c.add_argument("--agents", type=int, default=96)
    c.add_argument("--seed", type=int, default=100, help="instance seed (keep clear of the evaluation seeds)")
    c.add_argument("--steps", type=int, default=256)
    c.add_argument("--planner", default="mats-lp-congestion", help="a mats-lp* planner")
    c.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="planner config field (JSON value), repeatable")
    c.add_argument("--out", required=True, help="the .npz to write")
    t = sub.add_parser("train", help="train a CostTracer toward search targets",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    t.add_argument("data", nargs="+", help="search-target .npz files")
    t.add_argument("--base", default=None, help="starting .pt weights (default: the shipped ones)")
    t.add_argument("--out", required=True, help="output directory")
    from ..policy.distill import DistillConfig

    for name, value in DistillConfig().__dict__.items():
        t.add_argument("--" + name.replace("_", "-"), type=type(value), default=value)


def run(args: argparse.Namespace) -> int:
    if args.action == "collect":
        return _collect(args)
    return _train(args)


def _collect(args: argparse.Namespace) -> int:
    from ..core.maps import load_map
    from .bench_cli import parse_options
    from .search_targets import collect_episode, save_targets

    options = parse_options(args.option)
    t0 = time.perf_counter()
    arrays = collect_episode(load_map(args.map), args.agents, args.seed, args.steps, args.planner, options)
    meta = {"map": args.map, "agents": args.agents, "seed": args.seed, "steps": args.steps,
            "planner": args.planner, "planner_config": options,
            "throughput": float(arrays["throughput"][0]), "wall_s": time.perf_counter() - t0}
    save_targets(args.out, arrays, meta)
    print(json.dumps({**meta, "samples": int(len(arrays["action"])), "out": args.out}))
    return 0


def _train(args: argparse.Namespace) -> int:
    from ..policy.distill import DistillConfig, distill
    from ..policy.evaluator import shipped_weights
    from ..policy.ship import ship

    config = DistillConfig(**{k: getattr(args, k) for k in DistillConfig().__dict__})
    base = args.base or str(shipped_weights(suffix=".pt"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    record = distill(base, args.data, out / "costtracer.pt", config,
                     log=lambda row: print(json.dumps(row), file=sys.stderr, flush=True))
    for path in ship(out / "costtracer.pt", out):
        print(path)
    (out / "distill.json").write_text(json.dumps(record, indent=1) + "\n")
    return 0
