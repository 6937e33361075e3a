"""The ROS 2 fleet end to end: wall time per step, CPU per robot-step, missed moves, over real DDS.

Runs exactly what ``mats-ros fleet --map warehouse --robots N --planner P --steps T --deadline D``
runs (the same FleetRun: one world process plus the default number of planner processes,
loopback-only Fast DDS on a private domain) and, after every step the world reports, samples
the CPU time of every process of the run from /proc. Per step: wall time between the world's
consecutive step reports and the CPU all processes spent in it (divided by N for CPU per
robot-step). Medians over the steps (the first 8 steps are left out as warm-up).

Baseline, right after the fleet run so machine load hits both alike: the same episode in one
process (mats_ros.eval.runner). With ``--deadline 0`` it must give the same throughput (it is
the same trajectory). With a deadline and a searching planner (mats-lp) the planners ran the
anytime search on the budget the deadline left them; the baseline then runs the in-process
anytime search (lockstep) with the fleet's median budget per robot-step (``time_budget_ms``),
and the two throughputs are compared. Linux only (/proc). E.g.

    python bench/bench_fleet.py --robots 64 128 --steps 256 [--json]                     # greedy, deadline 0
    python bench/bench_fleet.py --planner mats-lp --deadline 1 --robots 32 64 128 --steps 512 --out r.jsonl
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import threading
import time

from mats_ros.core.maps import load_map
from mats_ros.eval.runner import run_episode
from mats_ros.ros.fleet_processes import FleetRun, default_processes, split_robots, usable_cores
from mats_ros.ros.scenario import Scenario

TICK = os.sysconf("SC_CLK_TCK")
WARMUP = 8


def cpu_s(pid: int) -> float:
    """utime + stime of one live process, seconds (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICK


def bench(robots: int, steps: int, planner: str, map_name: str, processes: int | None,
          deadline_s: float = 0.0, timeout_s: float = 3600.0, seed: int = 0,
          planner_config: dict | None = None) -> dict:
    planner_config = dict(planner_config or {})
    sc = Scenario(map=map_name, robots=robots, seed=seed, steps=steps, deadline_s=deadline_s, planner=planner,
                  planner_config=planner_config)
    procs = processes or default_processes(robots)
    run = FleetRun(sc)
    t_start = time.monotonic()
    watchdog = threading.Timer(timeout_s, run.stop_all)  # a run that hangs ends the bench, not the machine
    watchdog.start()
    try:
        for first, last in split_robots(robots, procs):
            run.start_planners(first, last)
        world = run.start_world()
        pids = [p.pid for p in run.processes]
        samples = []  # (step, wall, cpu)
        final = None
        for line in world.stdout:
            try:
                m = json.loads(line)
            except ValueError:
                print(f"(world: {line.strip()[:200]!r})")
                continue
            if "phase_ms" in m:  # a heartbeat during a long step
                continue
            if m["final"]:
                final = m
                break
            samples.append((m["step"], time.monotonic(), sum(cpu_s(p) for p in pids)))
        world.wait(timeout=60)
    finally:
        watchdog.cancel()
        run.stop_all()
    if final is None:
        raise RuntimeError(f"{robots} robots: the run did not finish (logs in {run.workdir})")
    total_wall = time.monotonic() - t_start
    walls = [b[1] - a[1] for a, b in zip(samples, samples[1:]) if a[0] >= WARMUP]
    cpus = [b[2] - a[2] for a, b in zip(samples, samples[1:]) if a[0] >= WARMUP]
    stepping_cpu = samples[-1][2] - samples[WARMUP - 1][2]
    stepping_wall = samples[-1][1] - samples[WARMUP - 1][1]
    n_steps = samples[-1][0] - samples[WARMUP - 1][0]
    budget = final["budget_ms"]["median"] if final["budget_ms"]["count"] else None
    return {
        "command": f"mats-ros fleet --map {map_name} --robots {robots} --planner {planner} --steps {steps} "
                   f"--seed {seed} --deadline {deadline_s:g} --processes {procs}"
                   + (f" --planner-config '{json.dumps(planner_config, sort_keys=True)}'" if planner_config else ""),
        "robots": robots, "steps": steps, "seed": seed, "deadline_s": deadline_s, "planner_processes": procs,
        "cores": usable_cores(), "budget_ms_per_robot_median": budget,
        "expansions_median": final["expansions"]["median"], "expansions_mean": final["expansions"]["mean"],
        "missed_after_step0": final["missed_moves"] - final["missed_first_step"],
        "missed_rate_after_step0": round((final["missed_moves"] - final["missed_first_step"])
                                         / (robots * max(1, steps - 1)), 6),
        "wall_ms_per_step_median": round(1000 * statistics.median(walls), 2),
        "world_step_ms_median": final["step_ms"]["median"],
        "cpu_ms_per_robot_step_median": round(1000 * statistics.median(cpus) / robots, 3),
        "cpu_ms_per_robot_step_mean": round(1000 * stepping_cpu / (n_steps * robots), 3),
        "wall_ms_per_step_mean": round(1000 * stepping_wall / n_steps, 2),
        "decision_ms_median": final["decision_ms"]["median"],
        "throughput": final["throughput"], "missed_moves": final["missed_moves"],
        "total_wall_s": round(total_wall, 2),
        "planner_config": planner_config,
        **in_process_baseline(robots, steps, planner, map_name, final["throughput"], seed,
                              budget if deadline_s > 0 else None, planner_config),
    }


def in_process_baseline(robots: int, steps: int, planner: str, map_name: str, fleet_throughput: float,
                        seed: int, budget_ms: float | None, planner_config: dict | None = None) -> dict:
    """The same episode in one process (mats_ros.eval.runner), timed right after the fleet run
    so machine load hits both alike. ``budget_ms``: run the anytime search with that budget per
    robot-step (the fleet's), else the same fixed search (then the throughput must be equal).
    ``planner_config``: the fleet's planner options, used here too."""
    config = dict(planner_config or {})
    if budget_ms is not None:
        config["time_budget_ms"] = budget_ms
    t0, c0 = time.perf_counter(), time.process_time()
    result = run_episode(load_map(map_name), robots, seed, planner, steps, planner_config=config)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if budget_ms is None and abs(result.throughput - fleet_throughput) > 1e-5:  # metrics round to 6 digits
        raise RuntimeError(f"in-process throughput {result.throughput} != fleet {fleet_throughput}")
    return {"in_process_config": config, "in_process_throughput": round(result.throughput, 6),
            "throughput_ratio": round(fleet_throughput / result.throughput, 4) if result.throughput else None,
            "in_process_wall_ms_per_step": round(1000 * wall / steps, 2),
            "in_process_cpu_ms_per_robot_step": round(1000 * cpu / (steps * robots), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--steps", type=int, default=256)
    ap.add_argument("--planner", default="greedy")
    ap.add_argument("--map", default="warehouse")
    ap.add_argument("--processes", type=int, help="planner processes (default: as mats-ros fleet picks)")
    ap.add_argument("--deadline", type=float, default=0.0, help="the world's step deadline in s (0 = wait for all)")
    ap.add_argument("--seed", type=int, nargs="+", default=[0],
                    help="instance seeds; with several, each robot count also gets the ratio of the seeds' mean "
                         "throughputs (one anytime episode is noisy: its trees' sizes follow the machine's timing)")
    ap.add_argument("--planner-config", type=json.loads, default={}, metavar="JSON",
                    help="planner options as a JSON object, for the fleet and the in-process baseline")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--out", help="append each row as one JSON line to this file as soon as it is measured")
    args = ap.parse_args()
    rows = []
    for n in args.robots:
        for seed in args.seed:
            rows.append(bench(n, args.steps, args.planner, args.map, args.processes, args.deadline, seed=seed,
                              planner_config=args.planner_config))
            rows[-1]["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
            if args.out:
                with open(args.out, "a") as f:
                    f.write(json.dumps(rows[-1]) + "\n")
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"{'robots':>6} {'seed':>4} {'procs':>5} {'budget ms':>9} {'expansions':>10} {'missed':>6} {'wall ms/step':>12} "
          f"{'CPU ms/robot-step':>17} {'throughput':>10} {'in-proc thr.':>12} {'ratio':>6} {'total s':>7}")
    for r in rows:
        budget = "-" if r["budget_ms_per_robot_median"] is None else f"{r['budget_ms_per_robot_median']:.1f}"
        print(f"{r['robots']:>6} {r['seed']:>4} {r['planner_processes']:>5} {budget:>9} {r['expansions_median']:>10} "
              f"{r['missed_after_step0']:>6} {r['wall_ms_per_step_median']:>12} {r['cpu_ms_per_robot_step_median']:>17} "
              f"{r['throughput']:>10.4f} {r['in_process_throughput']:>12.4f} {r['throughput_ratio']!s:>6} "
              f"{r['total_wall_s']:>7}")
    for n in args.robots:
        mine = [r for r in rows if r["robots"] == n]
        if len(mine) > 1:
            fleet = statistics.mean(r["throughput"] for r in mine)
            alone = statistics.mean(r["in_process_throughput"] for r in mine)
            print(f"{n} robots, seeds {' '.join(str(r['seed']) for r in mine)}: mean throughput over DDS {fleet:.4f}, "
                  f"in process {alone:.4f}, ratio {fleet / alone:.4f}")
    for r in rows:
        print("  " + r["command"])


if __name__ == "__main__":
    main()
