"""Multi-stage training recipes. The default, ``costtracer``, is the shipped weights' recipe.

Shipped recipes (``mats-ros train --recipe NAME``): ``costtracer`` (the default; stages 1-2 of
the shipped weights) and ``costtracer-dense`` (issue 13: the same stages 1-2, then ``stage3``,
PPO on the guided input of ``mats-lp-congestion`` in benchmark-like dense scenes with a density
curriculum; ``recipes/costtracer-dense/recipe.json`` says why it is a recipe of its own).

A recipe is a JSON file (the default lives in the package: ``recipes/costtracer/recipe.json``)::

    {"name": "costtracer", "description": "...",
     "heldout": {HeldOutConfig fields},                     # optional, see .heldout
     "stages": [{"name": "stage1", "config": "stage1.json", "note": "..."},
                {"name": "stage2", "config": "stage2.json", "init_from": "stage1"}],
     "shipped_through": "stage2"}                           # optional

``shipped_through`` names the stage whose final weights the package ships
(``mats_ros/policy/weights/costtracer.pt``). A run started with ``from_shipped``
(``mats-ros train --from-shipped``) does not train that stage and the ones before it: they are
recorded as done (``stopped_by`` ``"shipped weights"``, their recipe steps, no wall time) and the
next stage starts from a copy of the shipped weights (``<stage>/shipped.pt``); ``--steps`` then
scales only the stages that run.

``config`` is a :class:`~.train.TrainConfig` (a file next to the recipe, or the fields inline);
its ``total_steps`` is the stage's length in agent-steps and must be a whole number of updates
(``rollout x num_envs x agents``). ``init_from`` starts the stage from an earlier stage's final
weights. Stages are defined in steps, not minutes, so a run does the same work on any machine.

A run of a recipe (:class:`RecipeRun`) writes into ``DIR``:

- ``plan.json``: the resolved plan (every stage's full config after ``--steps``/``--seed``, the
  wall budget, the commands of every session); ``--resume`` continues from it;
- ``<stage>/``: that stage's :class:`~.train.Trainer` directory (``checkpoint.pt``,
  ``weights.pt``, ``snapshots/``, ``log.csv``, ``config.json``) plus ``heldout.csv`` and, once
  the stage is over, ``done.json`` (a finished stage is never run again);
- ``CARD.md`` (rewritten after every stage) and, at the end, ``costtracer.pt/.npz/.onnx`` from
  the last stage (the files ``mats_ros/policy/weights/`` ships).

Budgets: ``--steps N`` scales the recipe to exactly ``N`` agent-steps: each stage gets a share
proportional to its recipe steps, in whole updates (the last stage takes what is left), and its
cloning part scales with it. ``--minutes M`` is a wall budget for the whole run: each stage,
when it starts, gets the minutes still left times its share of the steps still to do (so time a
stage does not use goes to the next ones); a stage stops at its steps or its minutes, whichever
comes first.
"""

from __future__ import annotations

import json
import math
import re
import shlex
import time
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Sequence

from ..core.config import read_document
from .heldout import HeldOutConfig
from .train import TrainConfig

#: The recipe ``mats-ros train`` runs without ``--config``.
DEFAULT_RECIPE = "costtracer"
_STAGE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def recipe_path(name: str = DEFAULT_RECIPE) -> Path:
    """``recipe.json`` of a recipe shipped in the package (``mats_ros/policy/recipes/<name>/``)."""
    path = Path(str(resources.files("mats_ros.policy").joinpath("recipes", name, "recipe.json")))
    if not path.exists():
        raise FileNotFoundError(f"no shipped recipe {name!r} ({path})")
    return path


@dataclass(frozen=True)
class Stage:
    """One stage: its config (``total_steps`` = its agent-steps), the stage it starts from."""

    name: str
    config: TrainConfig
    init_from: str = ""
    note: str = ""


@dataclass(frozen=True)
class Recipe:
    name: str
    stages: tuple[Stage, ...]
    description: str = ""
    heldout: HeldOutConfig = field(default_factory=HeldOutConfig)
    source: str = ""
    shipped_through: str = ""

    @property
    def total_steps(self) -> int:
        return sum(s.config.total_steps for s in self.stages)


def is_recipe(data: Any) -> bool:
    """A parsed ``--config`` file is a recipe when it has ``stages`` (else one TrainConfig)."""
    return isinstance(data, dict) and "stages" in data


def recipe_from_dict(data: dict[str, Any], base_dir: Path | None = None, source: str = "") -> Recipe:
    """Build and check a recipe; errors name the stage and field. ``base_dir`` resolves config files."""
    where = source or "recipe"
    known = {"name", "description", "heldout", "stages", "shipped_through"}
    bad = sorted(set(data) - known)
    if bad:
        raise ValueError(f"{where}: unknown recipe field(s): {', '.join(bad)}")
    raw_stages = data.get("stages")
    if not isinstance(raw_stages, list) or not raw_stages:
        raise ValueError(f"{where}: 'stages' must be a non-empty list")
    stages: list[Stage] = []
    for i, raw in enumerate(raw_stages):
        label = f"{where}: stages[{i}]"
        if not isinstance(raw, dict):
            raise ValueError(f"{label}: expected an object with name and config")
        bad = sorted(set(raw) - {"name", "config", "init_from", "note"})
        if bad:
            raise ValueError(f"{label}: unknown stage field(s): {', '.join(bad)}")
        name = raw.get("name", f"stage{i + 1}")
        if not isinstance(name, str) or not _STAGE_NAME.match(name) or name in [s.name for s in stages]:
            raise ValueError(f"{label}: name must be a unique directory name, got {name!r}")
        label = f"{where}: stage {name}"
        cfg_raw = raw.get("config")
        if isinstance(cfg_raw, str):
            cfg_path = (base_dir or Path.cwd()) / cfg_raw
            cfg_raw = read_document(cfg_path, "json", f"{label}: config {cfg_path}")
        if not isinstance(cfg_raw, dict):
            raise ValueError(f"{label}: config must be a file name or an object of TrainConfig fields")
        try:
            cfg = TrainConfig.from_dict(cfg_raw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{label}: {exc}") from None
        init_from = raw.get("init_from", "")
        if init_from and init_from not in [s.name for s in stages]:
            raise ValueError(f"{label}: init_from {init_from!r} is not an earlier stage")
        if init_from and cfg.init_weights:
            raise ValueError(f"{label}: give init_from or config.init_weights, not both")
        if cfg.total_steps % cfg.update_steps:
            nearest = _nearest_text(cfg.total_steps, cfg.update_steps, 1)
            raise ValueError(f"{label}: total_steps {cfg.total_steps:,d} is not a whole number of updates "
                             f"({_update_text(cfg)}); nearest valid: {nearest}")
        stages.append(Stage(name, cfg, init_from, str(raw.get("note", ""))))
    for st in stages:
        if st.init_from:
            src = next(s for s in stages if s.name == st.init_from)
            if src.config.network != st.config.network:
                raise ValueError(f"{where}: stage {st.name} starts from {src.name} but their networks differ")
    try:
        heldout = HeldOutConfig.from_dict(data.get("heldout", {}))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    shipped = data.get("shipped_through", "")
    if shipped and shipped not in [s.name for s in stages]:
        raise ValueError(f"{where}: shipped_through {shipped!r} is not a stage")
    return Recipe(str(data.get("name", "recipe")), tuple(stages), str(data.get("description", "")), heldout, source,
                  shipped)


def load_recipe(path: str | Path | None = None) -> Recipe:
    """A recipe file; ``None`` = the package's default recipe; a name without ``/`` and
    ``.json`` = that shipped recipe (:func:`recipe_path`)."""
    if path is None:
        path = recipe_path()
    elif isinstance(path, str) and "/" not in path and not path.endswith(".json"):
        path = recipe_path(path)
    path = Path(path)
    data = read_document(path, "json")
    if not is_recipe(data):
        raise ValueError(f"{path}: not a recipe (no 'stages')")
    return recipe_from_dict(data, path.parent, str(path))


# ---------------------------------------------------------------------------- budgets

def _update_text(cfg: TrainConfig) -> str:
    return (f"one update is rollout {cfg.rollout} x {cfg.env.num_envs} envs x {cfg.env.agents} robots "
            f"= {cfg.update_steps:,d} agent-steps")


def _nearest_text(n: int, unit: int, minimum_units: int) -> str:
    lo = max(minimum_units, n // unit) * unit
    hi = max(minimum_units, -(-n // unit)) * unit
    return f"{lo:,d}" if lo == hi else f"{lo:,d} or {hi:,d}"


def scale_to_steps(recipe: Recipe, n: int) -> list[TrainConfig]:
    """Every stage's config for a run of exactly ``n`` agent-steps (see the module docstring).

    Raises ``ValueError`` naming the nearest valid ``n`` when ``n`` is not a whole number of
    updates or leaves a stage without one.
    """
    cfgs = [s.config for s in recipe.stages]
    units = {c.update_steps for c in cfgs}
    if len(units) != 1:
        raise ValueError("--steps needs every stage to have the same update size (rollout x envs x robots); "
                         f"this recipe has {sorted(units)}")
    unit = units.pop()
    k = len(cfgs)
    if n < k * unit or n % unit:
        raise ValueError(f"--steps {n:,d} cannot be honoured: {_update_text(cfgs[0])}"
                         + (f" and each of the {k} stages needs at least one" if k > 1 else "")
                         + f"; nearest valid: {_nearest_text(n, unit, k)}")
    total_units = n // unit
    recipe_units = [c.total_steps // unit for c in cfgs]
    scale = total_units / sum(recipe_units)
    # largest remainder, at least one update per stage
    ideal = [u * scale for u in recipe_units]
    got = [max(1, math.floor(x)) for x in ideal]
    by_remainder = sorted(range(k), key=lambda i: ideal[i] - math.floor(ideal[i]), reverse=True)
    i = 0
    while sum(got) < total_units:
        got[by_remainder[i % k]] += 1
        i += 1
    while sum(got) > total_units:
        j = max(range(k), key=lambda i: got[i])
        got[j] -= 1
    out = []
    for c, u_new, u_old in zip(cfgs, got, recipe_units):
        bc = c.bc_steps
        if bc and u_new != u_old:
            bc_units = -(-bc // unit)  # cloning runs while steps < bc_steps: whole updates
            bc = min(u_new, max(1, round(bc_units * u_new / u_old))) * unit
        out.append(replace(c, total_steps=u_new * unit, bc_steps=bc))
    return out


def stage_budget_minutes(total_minutes: float, used_s: float, remaining_steps: Sequence[int]) -> float:
    """Wall minutes for the stage starting now: what is left of ``total_minutes`` after
    ``used_s`` seconds, times this stage's share (``remaining_steps[0]``) of the steps left.
    Never 0 (which would mean "no budget"): a spent budget gives a stage no update at all."""
    left = max(0.0, 60.0 * total_minutes - used_s) / 60.0
    share = remaining_steps[0] / max(1, sum(remaining_steps))
    return max(1e-6, left * share)


# ---------------------------------------------------------------------------- plan

def make_plan(recipe: Recipe, steps: int | None = None, minutes: float | None = None,
              seed: int | None = None, from_shipped: bool = False,
              shipped_weights: str | Path | None = None) -> dict[str, Any]:
    """The resolved plan of a run (stored as ``plan.json``): every stage's full config.

    ``from_shipped``: skip the recipe's stages up to ``shipped_through`` (module docstring),
    starting from ``shipped_weights`` (default: the package's ``costtracer.pt``)."""
    if minutes is not None and not minutes > 0:
        raise ValueError(f"--minutes must be positive, got {minutes}")
    skip = 0
    shipped: dict[str, Any] | None = None
    if from_shipped:
        if not recipe.shipped_through:
            raise ValueError(f"--from-shipped: recipe {recipe.name!r} names no shipped_through stage")
        skip = [s.name for s in recipe.stages].index(recipe.shipped_through) + 1
        if skip == len(recipe.stages):
            raise ValueError(f"--from-shipped: recipe {recipe.name!r} has no stage after {recipe.shipped_through}")
        if shipped_weights is None:
            from .evaluator import shipped_weights as package_weights

            shipped_weights = package_weights(suffix=".pt")
        shipped = {"through": recipe.shipped_through, "weights": str(Path(shipped_weights).resolve())}
    if steps is None:
        cfgs = [s.config for s in recipe.stages]
    else:
        cfgs = [s.config for s in recipe.stages[:skip]] + scale_to_steps(replace(recipe, stages=recipe.stages[skip:]),
                                                                         steps)
    if seed is not None:
        cfgs = [replace(c, seed=seed + i) for i, c in enumerate(cfgs)]
    total = sum(c.total_steps for c in cfgs)
    stages = []
    for st, cfg in zip(recipe.stages, cfgs):
        entry = {"name": st.name, "init_from": st.init_from, "note": st.note,
                 "recipe_steps": st.config.total_steps, "recipe_bc_steps": st.config.bc_steps,
                 "config": json.loads(json.dumps(cfg.to_dict()))}
        if minutes is not None:
            entry["planned_minutes"] = round(minutes * cfg.total_steps / total, 3)
        stages.append(entry)
    if shipped is not None and minutes is not None:
        run_total = sum(c.total_steps for c in cfgs[skip:])
        for entry, cfg in zip(stages, cfgs):
            entry["planned_minutes"] = round(minutes * cfg.total_steps / run_total, 3) if entry in stages[skip:] else 0.0
    return {"recipe": recipe.name, "source": recipe.source, "description": recipe.description,
            "from_shipped": shipped,
            "steps": steps, "minutes": minutes, "seed": seed, "total_steps": total,
            "heldout": json.loads(json.dumps(recipe.heldout.to_dict())), "stages": stages, "sessions": []}


def utc_now() -> str:
    return time.strftime("%Y-%m-%d %H:%M:%SZ", time.gmtime())


def command_line(argv: Sequence[str]) -> str:
    return "mats-ros train " + " ".join(shlex.quote(a) for a in argv)


class RecipeRun:
    """Runs (or resumes) the plan in ``out`` stage by stage; see the module docstring."""

    def __init__(self, plan: dict[str, Any], out: str | Path, progress: bool = True, threads: int = 1):
        self.plan = plan
        self.out = Path(out)
        self.progress = progress
        self.threads = threads
        self.heldout = HeldOutConfig.from_dict(plan["heldout"])

    @classmethod
    def start(cls, plan: dict[str, Any], out: str | Path, command: str, **kw: Any) -> "RecipeRun":
        out = Path(out)
        if (out / "plan.json").exists():
            raise FileExistsError(f"{out} already holds a recipe run (plan.json); continue it with --resume "
                                  "or choose a new --out")
        out.mkdir(parents=True, exist_ok=True)
        run = cls(plan, out, **kw)
        run._session(command)
        return run

    @classmethod
    def resume(cls, out: str | Path, command: str, minutes: float | None = None, **kw: Any) -> "RecipeRun":
        out = Path(out)
        plan = json.loads((out / "plan.json").read_text())
        if minutes is not None:
            if not minutes > 0:
                raise ValueError(f"--minutes must be positive, got {minutes}")
            plan["minutes"] = minutes
        run = cls(plan, out, **kw)
        run._session(command)
        return run

    # ------------------------------------------------------------------ files

    def _session(self, command: str) -> None:
        self.plan["sessions"].append({"command": command, "started": utc_now()})
        self._save_plan()

    def _save_plan(self) -> None:
        tmp = self.out / "plan.json.tmp"
        tmp.write_text(json.dumps(self.plan, indent=2) + "\n")
        tmp.replace(self.out / "plan.json")

    def done(self, name: str) -> dict[str, Any] | None:
        path = self.out / name / "done.json"
        return json.loads(path.read_text()) if path.exists() else None

    # ------------------------------------------------------------------ run

    def run(self) -> list[dict[str, Any]]:
        """Run every stage not done yet; returns every stage's ``done.json``."""
        import torch

        from .card import write_card
        from .heldout import HeldOutSet
        from .train import Trainer
        from .train_progress import ProgressLine

        torch.set_num_threads(max(1, self.threads))
        stages = self.plan["stages"]
        self._record_shipped()
        results: list[dict[str, Any]] = []
        for i, st in enumerate(stages):
            name = st["name"]
            finished = self.done(name)
            if finished is not None:
                self._say(f"{name}: done ({finished['steps']:,d} agent-steps, stopped by {finished['stopped_by']}); "
                          "not run again")
                results.append(finished)
                continue
            cfg = TrainConfig.from_dict(st["config"])
            sdir = self.out / name
            resume = (sdir / "checkpoint.pt").exists()
            if st["init_from"]:
                src = next(r for s, r in zip(stages, results) if s["name"] == st["init_from"])
                cfg = replace(cfg, init_weights=str(self.out / st["init_from"] / src["weights"]))
            budget = 0.0
            if self.plan.get("minutes"):
                used = sum(r["wall_s"] for r in results)
                budget = stage_budget_minutes(self.plan["minutes"], used,
                                              [s["config"]["total_steps"] for s in stages[i:]])
                cfg = replace(cfg, max_minutes=budget)
            heldout = None
            if self.heldout is not None and 2 * cfg.env.obs_radius + 1 == cfg.network.window:
                heldout = HeldOutSet(self.heldout, cfg.env.obs_radius, cfg.env.normalisation)
            steps_before = sum(r["steps"] for r in results)
            reporter = ProgressLine(stage=i + 1, stages=len(stages), steps_before=steps_before,
                                    run_total=steps_before + sum(s["config"]["total_steps"] for s in stages[i:]),
                                    run_budget_s=60.0 * (self.plan.get("minutes") or 0.0),
                                    wall_before=sum(r["wall_s"] for r in results), heldout=heldout,
                                    heldout_log=sdir / "heldout.csv",
                                    stream=None if self.progress else _Null())
            trainer = Trainer(cfg, sdir, resume=resume, reporter=reporter)
            if resume:
                self._say(f"{name}: resuming from its checkpoint at {trainer.steps:,d} agent-steps "
                          f"(update {trainer.updates})")
            else:
                self._say(f"{name}: starting" + (f" from {st['init_from']}'s weights" if st["init_from"] else ""))
            trainer.run()
            if trainer.stopped_by == "interrupted":
                raise KeyboardInterrupt
            result = {"name": name, "steps": trainer.steps, "updates": trainer.updates,
                      "wall_s": round(trainer.wall, 1), "stopped_by": trainer.stopped_by,
                      "budget_minutes": round(budget, 3) if budget else 0,
                      "bc_steps_run": _bc_steps_run(sdir / "log.csv"),
                      "weights": f"snapshots/weights_{trainer.steps:010d}.pt",
                      "heldout": reporter.last_heldout[1] if reporter.last_heldout else None,
                      "finished": utc_now()}
            (sdir / "done.json").write_text(json.dumps(result, indent=2) + "\n")
            results.append(result)
            write_card(self.out, self.plan, results)
        self._ship(results)
        write_card(self.out, self.plan, results)
        return results

    def _record_shipped(self) -> None:
        """With ``from_shipped``: the ``done.json`` of every stage up to the shipped one (the
        last with a copy of the shipped weights), unless written already."""
        shipped = self.plan.get("from_shipped")
        if not shipped:
            return
        import shutil

        for st in self.plan["stages"]:
            sdir = self.out / st["name"]
            last = st["name"] == shipped["through"]
            if self.done(st["name"]) is None:
                sdir.mkdir(parents=True, exist_ok=True)
                if last:
                    shutil.copyfile(shipped["weights"], sdir / "shipped.pt")
                result = {"name": st["name"], "steps": st["config"]["total_steps"], "updates": 0, "wall_s": 0.0,
                          "stopped_by": "shipped weights", "budget_minutes": 0,
                          "bc_steps_run": _whole_updates(st["config"]["bc_steps"], st["config"]), "weights": "shipped.pt" if last else "",
                          "heldout": None, "shipped_from": shipped["weights"], "finished": utc_now()}
                (sdir / "done.json").write_text(json.dumps(result, indent=2) + "\n")
            if last:
                break

    def _ship(self, results: list[dict[str, Any]]) -> None:
        from .ship import ship

        last = self.out / self.plan["stages"][-1]["name"] / "checkpoint.pt"
        if not (self.out / "costtracer.npz").exists():
            ship(last, self.out, "costtracer")

    def _say(self, text: str) -> None:
        if self.progress:
            import sys

            print(text, file=sys.stderr, flush=True)


class _Null:
    def write(self, _text: str) -> int:
        return 0

    def flush(self) -> None:
        pass


def _whole_updates(n: int, config: dict[str, Any]) -> int:
    """``n`` agent-steps rounded up to whole updates of ``config`` (cloning runs while
    ``steps < bc_steps``, so it ends on the first update at or past it)."""
    unit = config["rollout"] * config["env"]["num_envs"] * config["env"]["agents"]
    return -(-int(n) // unit) * unit


def _bc_steps_run(log_path: Path) -> int:
    """Agent-steps of cloning in a stage's log (the last ``bc`` row's step count)."""
    import csv

    last = 0
    with open(log_path, newline="") as f:
        for row in csv.DictReader(f):
            if row["phase"] == "bc":
                last = int(row["steps"])
    return last
