"""``mats-ros train``: train the CostTracer (imitation bootstrap + PPO) on CPU. Imports torch lazily."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="run directory (checkpoint.pt, weights.pt, log.csv)")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    parser.add_argument("--steps", type=int, default=None, help="total agent-steps (overrides the config)")
    parser.add_argument("--minutes", type=float, default=None, help="wall-time budget in minutes (overrides)")
    parser.add_argument("--seed", type=int, default=None, help="run seed (overrides the config)")
    parser.add_argument("--config", type=Path, default=None,
                        help="JSON or YAML file with TrainConfig fields (nested env/network/expert)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def load_config(path: Path | None):
    from .train import TrainConfig

    if path is None:
        return TrainConfig()
    try:
        text = path.read_text()
    except OSError as exc:
        raise SystemExit(f"--config {path}: cannot read: {exc.strerror or exc}")
    if path.suffix in (".yaml", ".yml"):
        import yaml

        data = yaml.safe_load(text) or {}
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SystemExit(f"--config {path}: line {exc.lineno}: {exc.msg}")
    if not isinstance(data, dict):
        raise SystemExit(f"--config {path}: expected a mapping of TrainConfig fields")
    try:
        return TrainConfig.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"--config {path}: {exc}")


def run(args: argparse.Namespace) -> int:
    import torch

    from .train import TrainConfig, Trainer, override

    torch.set_num_threads(max(1, args.threads))
    out = Path(args.out)
    if args.resume and args.config is None and (out / "config.json").exists():
        config = TrainConfig.from_dict(json.loads((out / "config.json").read_text()))
    else:
        config = load_config(args.config)
    try:
        config = override(config, total_steps=args.steps, max_minutes=args.minutes, seed=args.seed)
    except ValueError as exc:
        raise SystemExit(str(exc))
    trainer = Trainer(config, out, resume=args.resume, progress=not args.no_progress)
    row = trainer.run()
    print(json.dumps({"steps": trainer.steps, "wall_s": round(trainer.wall, 1), "out": str(out),
                      "last": {k: row.get(k) for k in ("phase", "charts/throughput", "entropy")}}))
    return 0
