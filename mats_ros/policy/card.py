"""``CARD.md`` of a recipe run: how these weights were trained, in the shipped card's layout.

Everything in it comes from the run directory (``plan.json``, each stage's ``done.json``,
``config.json`` and ``log.csv``) and the machine; nothing is typed by hand. The evaluation
table of the shipped card is not here: it needs the planning layer (``mats-ros bench``), so the
card names the commands that measure it.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path
from typing import Any, Sequence


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _machine(threads: int) -> str:
    import torch

    try:
        nice = os.nice(0)
    except OSError:
        nice = 0
    return (f"{os.cpu_count()}-core {_cpu_model()}, torch {torch.__version__} CPU, {threads} torch "
            f"thread(s), nice {nice}, Python {platform.python_version()}")


def _network_text(cfg: dict[str, Any]) -> str:
    from .network import CostTracerNet, NetworkConfig, num_parameters

    n = cfg["network"]
    params = num_parameters(CostTracerNet(NetworkConfig(**n)))
    return (f"{n['filters']} filters, {n['blocks']} residual blocks, MLP {n['hidden']}, "
            f"{n['window']}x{n['window']} input ({params:,d} parameters)")


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min"


def _scenes_text(env: dict[str, Any]) -> str:
    """The worlds of a stage: map families and density, or scenes, curriculum and guidance."""
    if env.get("scenes"):
        lo, hi = env["curriculum"]
        text = (f"scenes {', '.join(env['scenes'])} (benchmark robot counts x {lo:g} -> {hi:g} over the first "
                f"{env.get('curriculum_ramp', 1.0):g} of the stage)")
    else:
        text = (f"maps {', '.join(env['families'])}, "
                f"robot density {env['robot_density'][0]:g}-{env['robot_density'][1]:g}")
    if env.get("guidance", "none") != "none":
        text += (f"; guidance {env['guidance']} (lookahead {env['lookahead']}, dynamic weight "
                 f"{env['dynamic_weight']:g})")
    return text


def card_text(out: Path, plan: dict[str, Any], results: Sequence[dict[str, Any]]) -> str:
    import torch

    stages = plan["stages"]
    cfgs = [s["config"] for s in stages]
    lines = [f"# CostTracer weights from `mats-ros train` (recipe `{plan['recipe']}`)", ""]
    if plan.get("description"):
        lines += [plan["description"], ""]
    nets = {json.dumps(c["network"], sort_keys=True) for c in cfgs}
    last = cfgs[-1]
    lines.append("- Network: " + _network_text(last) + ("" if len(nets) == 1 else " (last stage; stages differ)")
                 + ". Features: cost channel normalisation per stage: "
                 + ", ".join(f"{s['name']} `{c['env']['normalisation']}`" for s, c in zip(stages, cfgs)) + ".")
    lines.append("- Seeds: " + ", ".join(f"{s['name']} seed {c['seed']}" for s, c in zip(stages, cfgs))
                 + ". Machine: " + _machine(torch.get_num_threads()) + ".")
    done_steps = sum(r["steps"] for r in results)
    done_wall = sum(r["wall_s"] for r in results)
    status = ("finished" if len(results) == len(stages)
              else f"{len(results)} of {len(stages)} stages done")
    lines.append(f"- Run: {status}; {done_steps:,d} agent-steps, {_minutes(done_wall)} training wall "
                 f"(planned {plan['total_steps']:,d} agent-steps).")
    budget = "stages defined in agent-steps, no wall budget"
    if plan.get("minutes"):
        budget = (f"`--minutes {plan['minutes']:g}` over all stages, split in proportion to their steps "
                  "(planned " + ", ".join(f"{s['name']} {s.get('planned_minutes', 0):.1f} min" for s in stages)
                  + "; a stage's unused minutes go to the next)")
    if plan.get("steps"):
        budget += f"; `--steps {plan['steps']:,d}` scaled the recipe's stages"
    lines.append(f"- Budget: {budget}.")
    shipped = plan.get("from_shipped")
    if shipped:
        lines.append(f"- Started from the shipped weights (`--from-shipped`): stages up to {shipped['through']} "
                     f"were not trained here; {shipped['through']}'s weights are `{shipped['weights']}` "
                     f"(copied to `{shipped['through']}/shipped.pt`).")
    lines += ["", "## Commands", ""]
    for s in plan["sessions"]:
        lines.append(f"- {s['started']}: `{s['command']}`")
    lines += ["", "## Stages", "",
              "| stage | starts from | normalisation | seed | cloning (expert share, noise) | cloning ran | "
              "steps (plan) | steps reached | wall | wall budget | stopped by | held-out goals/step |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    by_name = {r["name"]: r for r in results}
    for s, c in zip(stages, cfgs):
        r = by_name.get(s["name"])
        share = c["bc_expert_share"]
        cloning = (f"to {c['bc_steps']:,d} ({share[0]:g} -> {share[1]:g}, noise {c['expert']['noise']:g})"
                   if c["bc_steps"] else "none")
        if r is None:
            lines.append(f"| {s['name']} | {s['init_from'] or 'fresh'} | {c['env']['normalisation']} | {c['seed']} | "
                         f"{cloning} | | {c['total_steps']:,d} | not done | | | | |")
            continue
        held = f"{r['heldout']['mean']:.3f}" if r.get("heldout") else ""
        budget_text = f"{r['budget_minutes']:.1f} min" if r.get("budget_minutes") else "none"
        lines.append(f"| {s['name']} | {s['init_from'] or 'fresh'} | {c['env']['normalisation']} | {c['seed']} | "
                     f"{cloning} | {r['bc_steps_run']:,d} | {c['total_steps']:,d} | {r['steps']:,d} | "
                     f"{_minutes(r['wall_s'])} | {budget_text} | {r['stopped_by']} | {held} |")
    lines += [""]
    for s, c in zip(stages, cfgs):
        lines.append(f"- {s['name']}: {s['note'] or 'no note'}. PPO: gamma {c['gamma']:g}, lr {c['lr']:g}, "
                     f"clip {c['clip']:g}, {c['epochs']} epoch(s), batch {c['batch_size']}, entropy "
                     f"{c['entropy_coef']:g}, GAE {c['gae_lambda']:g}, rollout {c['rollout']} x "
                     f"{c['env']['num_envs']} envs x {c['env']['agents']} robots; "
                     f"{_scenes_text(c['env'])}. "
                     f"Config `{s['name']}/config.json`, log `{s['name']}/log.csv`.")
    h = plan["heldout"]
    lines += ["", f"Held-out goals/step: the policy alone (sampled, seed {h['seed']}) on {', '.join(h['maps'])}, "
              f"{h['agents']} robots, {h['steps']} steps, mean over the maps; every {h['every_minutes']:g} min in "
              "`<stage>/heldout.csv`. It is a learning signal, not the evaluation below.", ""]
    lines += ["## Files", "",
              "`costtracer.pt` (the last stage's full checkpoint), `costtracer.npz`, `costtracer.onnx`: the files "
              "`mats_ros/policy/weights/` ships (written when the last stage is done). Resume an interrupted run "
              f"with `mats-ros train --out {out} --resume`.", "",
              "## Evaluation", "",
              "Not measured by the trainer (it needs the planning layer). With these weights: "
              f"`mats-ros bench --map MAP --agents N --seed S --steps 512 --planner cost-tracer "
              f"--option weights={out}/costtracer.npz --json`, or copy them into `mats_ros/policy/weights/` and run "
              "`bash bench/policy_families.sh pogema` and `bash bench/policy_families.sh fixed`.", ""]
    return "\n".join(lines)


def write_card(out: Path, plan: dict[str, Any], results: Sequence[dict[str, Any]]) -> Path:
    path = Path(out) / "CARD.md"
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(card_text(Path(out), plan, results) + "\n")
    tmp.replace(path)
    return path
