"""``mats-ros train``: train the CostTracer on CPU. Imports torch lazily.

- ``mats-ros train --out DIR``: the shipped weights' recipe (:mod:`.recipe`, package data
  ``recipes/costtracer/``): stage 1 cloning + PPO, stage 2 from stage 1 with the ``centre``
  normalisation, cloning + PPO; checkpoints per stage, ``DIR/CARD.md``, ``DIR/costtracer.*``.
- ``--recipe NAME``: a shipped recipe instead of the default (``costtracer-dense``: issue 13's
  guided dense stage 3 after stages 1-2); ``--from-shipped`` skips the stages the shipped
  weights already are (the recipe's ``shipped_through``) and starts from those weights.
- ``--config FILE``: a recipe file (has ``stages``) or one :class:`~.train.TrainConfig` (JSON or
  YAML), which trains into ``DIR`` itself as before (``DIR/checkpoint.pt`` ...).
- ``--resume``: continues ``DIR/plan.json`` (a recipe run: the stage that was running, from its
  last checkpoint; finished stages are not run again) or ``DIR/config.json`` (one config).
- ``--steps N``: exactly ``N`` agent-steps (whole updates only: ``N`` must be a multiple of
  ``rollout x envs x robots``, 8,192 for the recipe; other values are refused with the nearest
  valid ones). A recipe is scaled to ``N`` over its stages.
- ``--minutes M``: wall budget of the whole run, split between stages by their steps.

Errors exit 2 with a message.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = ("train the CostTracer on CPU; without --config it runs the shipped weights' recipe "
                          "(2 stages of imitation warm start + PPO, mats_ros/policy/weights/CARD.md)")
    parser.add_argument("--out", required=True, help="run directory (per stage: checkpoint.pt, weights.pt, log.csv)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in OUT (a recipe: the current stage from its last checkpoint)")
    parser.add_argument("--steps", type=int, default=None,
                        help="total agent-steps, exactly (a whole number of updates; a recipe is scaled to it)")
    parser.add_argument("--minutes", type=float, default=None,
                        help="wall-time budget in minutes for the whole run (split between stages by their steps)")
    parser.add_argument("--seed", type=int, default=None,
                        help="run seed (a recipe's stage k gets SEED + k - 1; default: the recipe's 1, 2)")
    parser.add_argument("--config", type=Path, default=None,
                        help="a recipe JSON (with 'stages') or one TrainConfig JSON/YAML; default: the shipped "
                             "weights' recipe")
    parser.add_argument("--recipe", default=None,
                        help="a shipped recipe by name (mats_ros/policy/recipes/: costtracer, the default; "
                             "costtracer-dense)")
    parser.add_argument("--from-shipped", action="store_true",
                        help="skip the recipe's stages up to its shipped_through stage and start from the "
                             "shipped weights (costtracer-dense: only stage3 runs)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress line on stderr")


class CliError(Exception):
    """A bad flag or file: printed and exit status 2."""


def _read_mapping(path: Path) -> dict:
    try:
        text = path.read_text()
    except OSError as exc:
        raise CliError(f"--config {path}: cannot read: {exc.strerror or exc}")
    if path.suffix in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(text) or {}
        except yaml.YAMLError as exc:
            raise CliError(f"--config {path}: {exc}")
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise CliError(f"--config {path}: line {exc.lineno}: {exc.msg}")
    if not isinstance(data, dict):
        raise CliError(f"--config {path}: expected a mapping of TrainConfig fields or a recipe")
    return data


def _command(args: argparse.Namespace) -> str:
    """The command line of this session, canonical order (for the card)."""
    from .recipe import command_line

    argv = ["--out", str(args.out)]
    if args.recipe is not None:
        argv += ["--recipe", args.recipe]
    if args.config is not None:
        argv += ["--config", str(args.config)]
    if args.from_shipped:
        argv.append("--from-shipped")
    if args.resume:
        argv.append("--resume")
    for flag, value in (("--steps", args.steps), ("--minutes", args.minutes), ("--seed", args.seed)):
        if value is not None:
            argv += [flag, f"{value:g}" if isinstance(value, float) else str(value)]
    if args.threads != 1:
        argv += ["--threads", str(args.threads)]
    return command_line(argv)


def _check_steps(steps: int | None, config) -> None:
    if steps is None:
        return
    unit = config.update_steps
    if steps < unit or steps % unit:
        lo = max(unit, steps // unit * unit)
        hi = max(unit, -(-steps // unit) * unit)
        nearest = f"{lo:,d}" if lo == hi else f"{lo:,d} or {hi:,d}"
        raise CliError(f"--steps {steps:,d} cannot be honoured: one update is rollout {config.rollout} x "
                       f"{config.env.num_envs} envs x {config.env.agents} robots = {unit:,d} agent-steps; "
                       f"nearest valid: {nearest}")


def _run_recipe(args: argparse.Namespace, out: Path, data: dict | None, base: Path | None) -> int:
    from .recipe import RecipeRun, load_recipe, make_plan, recipe_from_dict

    if args.resume:
        if not (out / "plan.json").exists():
            raise CliError(f"--resume: {out} holds no recipe run (no plan.json)")
        held = json.loads((out / "plan.json").read_text())
        for flag, key, value in (("--steps", "steps", args.steps), ("--seed", "seed", args.seed)):
            if value is not None and value != held.get(key):
                raise CliError(f"--resume continues {out / 'plan.json'} as planned ({key} {held.get(key)}); "
                               f"{flag} {value} cannot change it (only --minutes can; or start a new --out)")
        if data is not None:
            _check_same_recipe(out, data, base, str(args.config))
        try:
            run = RecipeRun.resume(out, _command(args), minutes=args.minutes, progress=not args.no_progress,
                                   threads=args.threads)
        except ValueError as exc:
            raise CliError(str(exc))
    else:
        try:
            recipe = load_recipe(args.recipe) if data is None else recipe_from_dict(data, base, str(args.config))
            plan = make_plan(recipe, steps=args.steps, minutes=args.minutes, seed=args.seed,
                             from_shipped=args.from_shipped)
            run = RecipeRun.start(plan, out, _command(args), progress=not args.no_progress, threads=args.threads)
        except (ValueError, FileExistsError, FileNotFoundError) as exc:
            raise CliError(str(exc))
    results = run.run()
    print(json.dumps({"out": str(out), "recipe": run.plan["recipe"],
                      "stages": [{k: r[k] for k in ("name", "steps", "wall_s", "stopped_by", "heldout")}
                                 for r in results]}))
    return 0


def _check_same_recipe(out: Path, data: dict, base: Path | None, source: str) -> None:
    """``--resume --config FILE`` is accepted when FILE plans the stages ``plan.json`` holds."""
    from .recipe import make_plan, recipe_from_dict

    held = json.loads((out / "plan.json").read_text())
    try:
        shipped = held.get("from_shipped") or {}
        again = make_plan(recipe_from_dict(data, base, source), steps=held.get("steps"), seed=held.get("seed"),
                          from_shipped=bool(shipped), shipped_weights=shipped.get("weights"))
    except ValueError as exc:
        raise CliError(str(exc))
    for key in ("name", "init_from", "config"):
        a = [s[key] for s in held["stages"]]
        b = [s[key] for s in again["stages"]]
        if a != b:
            raise CliError(f"--resume --config {source}: the recipe's stages differ from {out / 'plan.json'} "
                           f"({key}); drop --config to continue the run as planned, or start a new --out")


def _run_single(args: argparse.Namespace, out: Path, config) -> int:
    import torch

    from .heldout import HeldOutConfig, HeldOutSet
    from .train import Trainer, override
    from .train_progress import ProgressLine

    try:
        config = override(config, max_minutes=args.minutes, seed=args.seed)
        _check_steps(args.steps, config)
        config = override(config, total_steps=args.steps)
    except ValueError as exc:
        raise CliError(str(exc))
    if config.total_steps % config.update_steps:
        stop = -(-config.total_steps // config.update_steps) * config.update_steps
        print(f"mats-ros train: note: total_steps {config.total_steps:,d} is not a whole number of updates "
              f"({config.update_steps:,d} agent-steps each); the run stops at {stop:,d} (or at its wall budget)",
              file=sys.stderr)
    torch.set_num_threads(max(1, args.threads))
    reporter = None
    if not args.no_progress:
        heldout = None
        if 2 * config.env.obs_radius + 1 == config.network.window:
            heldout = HeldOutSet(HeldOutConfig(), config.env.obs_radius, config.env.normalisation)
        reporter = ProgressLine(heldout=heldout, heldout_log=out / "heldout.csv")
    try:
        trainer = Trainer(config, out, resume=args.resume, progress=False, reporter=reporter)
    except (FileNotFoundError, ValueError) as exc:
        raise CliError(str(exc))
    row = trainer.run()
    if trainer.stopped_by == "interrupted":
        raise KeyboardInterrupt
    print(json.dumps({"steps": trainer.steps, "wall_s": round(trainer.wall, 1), "out": str(out),
                      "last": {k: row.get(k) for k in ("phase", "charts/throughput", "entropy")}}))
    return 0


def _interrupt(signum, _frame):
    """First SIGINT/SIGTERM: stop after the update in progress (its checkpoint is one an
    uninterrupted run passes through, so ``--resume`` stays bit-identical); second: at once."""
    from .train import request_stop, stop_requested

    if stop_requested():
        raise KeyboardInterrupt  # the trainer still writes its checkpoint on the way out
    request_stop()
    print(f"\nmats-ros train: {signal.Signals(signum).name}: stopping after this update "
          "(again to stop now)", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    from .train import clear_stop

    out = Path(args.out)
    clear_stop()
    previous = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        return _dispatch(args, out)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _dispatch(args: argparse.Namespace, out: Path) -> int:
    from .recipe import is_recipe
    from .train import TrainConfig

    try:
        if args.recipe is not None and args.config is not None:
            raise CliError("give --recipe NAME or --config FILE, not both")
        if args.from_shipped and args.resume:
            raise CliError("--from-shipped starts a run; --resume continues one as planned")
        if args.from_shipped and args.config is not None and not is_recipe(_read_mapping(args.config)):
            raise CliError("--from-shipped needs a recipe (with stages and shipped_through)")
        if args.resume and (out / "plan.json").exists():
            data = _read_mapping(args.config) if args.config is not None else None
            if data is not None and not is_recipe(data):
                raise CliError(f"--resume: {out} holds a recipe run (plan.json); --config {args.config} is one "
                               "TrainConfig")
            return _run_recipe(args, out, data, args.config.parent if args.config is not None else None)
        if args.resume and args.config is None:
            if not (out / "config.json").exists():
                raise CliError(f"--resume: {out} holds no run (no plan.json, no config.json)")
            try:
                config = TrainConfig.from_dict(json.loads((out / "config.json").read_text()))
            except (TypeError, ValueError) as exc:
                raise CliError(f"{out / 'config.json'}: {exc}")
            return _run_single(args, out, config)
        if args.config is None:
            return _run_recipe(args, out, None, None)
        data = _read_mapping(args.config)
        if is_recipe(data):
            return _run_recipe(args, out, data, args.config.parent)
        try:
            config = TrainConfig.from_dict(data)
        except (TypeError, ValueError) as exc:
            raise CliError(f"--config {args.config}: {exc}")
        return _run_single(args, out, config)
    except CliError as exc:
        print(f"mats-ros train: {exc}", file=sys.stderr)
        return 2
