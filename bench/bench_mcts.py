"""Decision cost of MATS-LP: CPU ms per robot-step at 250 expansions, next to CostTracer alone.

``--planner`` picks the MATS-LP variant timed (default ``mats-lp``, the paper's;
``mats-lp-congestion`` adds the congestion-aware path it re-plans per robot and step).

For each instance: the world is advanced ``--warmup`` steps with mats-lp at 25 expansions (a
typical mid-episode state of a searching fleet; greedy warm-ups pile robots into jams), then
``--steps`` steps are decided by mats-lp (``act_batch``, the lockstep path the runner uses;
``--single`` adds the one-robot-at-a-time ``act`` path and checks both decide alike) and by
cost-tracer, from the same states. Printed: the median over steps of CPU ms per robot-step, and the split of
mats-lp's time into network (evaluator), features, IMDP simulation and tree bookkeeping (the
rest), measured with timers around those calls. Also: evaluations, cache hits, IMDP robots and
expansions per decision (fewer than ``--expansions`` when a ``time_budget_ms`` option stops the search).

    nice -n 10 python bench/bench_mcts.py [--steps 8] [--warmup 32] [--single]
        [--instances warehouse:128,maze-25-1-0:32] [--planner mats-lp-congestion] [--option imdp_radius=4]
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time

import numpy as np

from mats_ros.core.distances import CostToGo
from mats_ros.core.instances import make_instance
from mats_ros.core.maps import load_map
from mats_ros.core.world import LifelongWorld
from mats_ros.eval.bench_cli import planner_config
from mats_ros.eval.runner import planner_rng
from mats_ros.planning import imdp as imdp_mod
from mats_ros.planning.protocol import act_all
from mats_ros.planning.registry import make_planner

INSTANCES = (("random-24-20-0", 32), ("maze-25-2-0-loops20", 32), ("maze-25-1-0-loops20", 32), ("warehouse", 64),
             ("warehouse", 128))


def parse_instances(spec: str) -> list[tuple[str, int]]:
    """``"warehouse:128,maze-25-1-0:32"`` -> ``[("warehouse", 128), ("maze-25-1-0", 32)]``."""
    out = []
    for part in spec.split(","):
        name, _, n = part.strip().rpartition(":")
        if not name or not n.isdigit():
            raise SystemExit(f"--instances: bad entry {part!r} (expected MAP:ROBOTS)")
        out.append((name, int(n)))
    return out


class Timers:
    """Wraps the evaluator, the feature builder and the IMDP step with CPU timers."""

    def __init__(self):
        self.seconds = {"network": 0.0, "features": 0.0, "simulation": 0.0}
        self._orig_features = imdp_mod.MapContext.features
        self._orig_step = imdp_mod.Imdp.step

    def install(self, evaluator):
        sec = self.seconds
        orig_f, orig_s = self._orig_features, self._orig_step
        clock = time.process_time

        def features(ctx, keys, *rest):
            t = clock()
            out = orig_f(ctx, keys, *rest)
            sec["features"] += clock() - t
            return out

        def step(self_, state, actions):
            t = clock()
            out = orig_s(self_, state, actions)
            sec["simulation"] += clock() - t
            return out

        def evaluate(x):
            t = clock()
            out = evaluator(x)
            sec["network"] += clock() - t
            return out

        imdp_mod.MapContext.features = features
        imdp_mod.Imdp.step = step
        return evaluate

    def uninstall(self):
        imdp_mod.MapContext.features = self._orig_features
        imdp_mod.Imdp.step = self._orig_step


def bench_instance(name: str, n: int, args) -> dict:
    grid = load_map(name)
    ctg = CostToGo(grid)
    world = LifelongWorld(make_instance(grid, n, args.seed), args.warmup + args.steps + 1, 5, ctg)
    warm = [make_planner("mats-lp", grid, i, {"expansions": 25, "cache": "decision"}, planner_rng(args.seed, i),
                         CostToGo(grid)) for i in range(n)]
    for _ in range(args.warmup):
        world.step(np.asarray(act_all(warm, world.observe())))
    # The warm-up fleet (its own distance fields, contexts and caches) is gone before measuring,
    # as in a real run, where one fleet's state is all the process holds.
    del warm
    gc.collect()
    cfg = planner_config(argparse.Namespace(expansions=args.expansions, time_budget_ms=None, planning_agents=None,
                                            option=args.option))
    if args.tree is not None:
        cfg["tree"] = args.tree
    mats = [make_planner(args.planner, grid, i, cfg, planner_rng(args.seed, i), ctg) for i in range(n)]
    tracer = [make_planner("cost-tracer", grid, i, {}, planner_rng(args.seed, i), ctg) for i in range(n)]
    if args.single:
        # a fresh fleet: the batched run must not warm this one's cache
        single = [make_planner(args.planner, grid, i, {**cfg, "cache": "robot"}, planner_rng(args.seed, i), CostToGo(grid))
                  for i in range(n)]
    timers = Timers()
    evaluator = mats[0].evaluator
    timed = timers.install(evaluator)
    for p in mats:
        p.evaluator = timed
    ms_batch, ms_single, ms_tracer = [], [], []
    evals, hits, robots, expanded = 0, 0, 0, 0
    total_cpu = 0.0
    try:
        for _ in range(args.steps):
            obs = world.observe()
            c0 = time.process_time()
            acts = act_all(mats, obs)
            dt = time.process_time() - c0
            total_cpu += dt
            ms_batch.append(1000.0 * dt / n)
            evals += sum(p.last_result.evaluations for p in mats)
            hits += sum(p.last_result.cache_hits for p in mats)
            robots += sum(p.last_result.joint_actions.shape[1] for p in mats)
            expanded += sum(p.last_result.expansions for p in mats)
            if args.single:
                c0 = time.process_time()
                single_acts = [p.act(o) for p, o in zip(single, obs)]
                ms_single.append(1000.0 * (time.process_time() - c0) / n)
                if single_acts != list(acts):
                    raise AssertionError(f"{name}: act and act_batch decided differently")
            c0 = time.process_time()
            act_all(tracer, obs)
            ms_tracer.append(1000.0 * (time.process_time() - c0) / n)
            world.step(np.asarray(acts))
    finally:
        timers.uninstall()
    sec = dict(timers.seconds)
    sec["tree"] = total_cpu - sum(sec.values())
    decisions = n * args.steps
    return {
        "instance": f"{name} x{n}",
        "mats_lp_ms": statistics.median(ms_batch),
        "single_ms": statistics.median(ms_single) if ms_single else float("nan"),
        "cost_tracer_ms": statistics.median(ms_tracer),
        "split": {k: 100.0 * v / total_cpu for k, v in sec.items()},
        "evals": evals / decisions,
        "hits": hits / decisions,
        "imdp_robots": robots / decisions,
        "expansions": expanded / decisions,
    }


def tree_name(backend) -> str:
    try:
        from mats_ros.planning.puct_tree import c_tree_available
    except ImportError:  # a commit from before the tree module
        return "python (inline)"
    return "python" if backend == "python" or not c_tree_available() else "c"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=8, help="measured steps per instance")
    ap.add_argument("--warmup", type=int, default=32, help="mats-lp@25-expansion steps before measuring")
    ap.add_argument("--expansions", type=int, default=250)
    ap.add_argument("--planner", default="mats-lp", help="the MATS-LP variant timed (e.g. mats-lp-congestion)")
    ap.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                    help="another planner config field (JSON value), repeatable, as mats-ros bench's")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tree", choices=("auto", "c", "python"), default=None,
                    help="search tree implementation (default: the config's, auto = C when built)")
    ap.add_argument("--single", action="store_true", help="also time act() one robot at a time (and check equality)")
    ap.add_argument("--instances", type=parse_instances, default=list(INSTANCES),
                    help="MAP:ROBOTS,... (default: " + ",".join(f"{m}:{n}" for m, n in INSTANCES) + ")")
    args = ap.parse_args()
    opts = "".join(f", {o}" for o in args.option)
    print(f"{args.planner} {args.expansions} expansions{opts}, median CPU ms per robot-step over {args.steps} steps "
          f"(after {args.warmup} warm-up steps), one process, tree {tree_name(args.tree)}")
    head = (f"{'instance':18s} {'mats-lp':>8s} {'single':>8s} {'c-tracer':>8s}  "
            f"{'net%':>5s} {'feat%':>5s} {'sim%':>5s} {'tree%':>5s}  {'evals':>6s} {'hits':>6s} {'imdp n':>6s} {'expand':>6s}")
    print(head)
    for name, n in args.instances:
        r = bench_instance(name, n, args)
        s = r["split"]
        print(f"{r['instance']:18s} {r['mats_lp_ms']:8.2f} {r['single_ms']:8.2f} {r['cost_tracer_ms']:8.3f}  "
              f"{s['network']:5.1f} {s['features']:5.1f} {s['simulation']:5.1f} {s['tree']:5.1f}  "
              f"{r['evals']:6.1f} {r['hits']:6.1f} {r['imdp_robots']:6.2f} {r['expansions']:6.1f}", flush=True)


if __name__ == "__main__":
    main()
