"""The ROS 2 fleet end to end: wall time per step and CPU per robot-step over real DDS.

Runs exactly what ``mats-ros fleet --map warehouse --robots N --planner greedy --steps 256
--deadline 0`` runs (the same FleetRun: one world process plus the default number of planner
processes, loopback-only Fast DDS on a private domain) and, after every step the world reports,
samples the CPU time of every process of the run from /proc. Per step: wall time between the
world's consecutive step reports and the CPU all processes spent in it (divided by N for CPU
per robot-step). Medians over the steps (the first 8 steps are left out as warm-up).
Linux only (/proc). Run with nothing else heavy on the machine, e.g.

    nice -n 10 python bench/bench_fleet.py [--robots 64 128] [--steps 256] [--json]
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
from mats_ros.ros.fleet_processes import FleetRun, default_processes, split_robots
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
          timeout_s: float = 900.0) -> dict:
    sc = Scenario(map=map_name, robots=robots, seed=0, steps=steps, deadline_s=0, planner=planner)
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
            m = json.loads(line)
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
    return {
        "command": f"mats-ros fleet --map {map_name} --robots {robots} --planner {planner} --steps {steps} "
                   f"--deadline 0 --processes {procs}",
        "robots": robots, "steps": steps, "planner_processes": procs,
        "wall_ms_per_step_median": round(1000 * statistics.median(walls), 2),
        "world_step_ms_median": final["step_ms"]["median"],
        "cpu_ms_per_robot_step_median": round(1000 * statistics.median(cpus) / robots, 3),
        "cpu_ms_per_robot_step_mean": round(1000 * stepping_cpu / (n_steps * robots), 3),
        "wall_ms_per_step_mean": round(1000 * stepping_wall / n_steps, 2),
        "decision_ms_median": final["decision_ms"]["median"],
        "throughput": final["throughput"], "missed_moves": final["missed_moves"],
        "total_wall_s": round(total_wall, 2),
        **in_process_baseline(robots, steps, planner, map_name, final["throughput"]),
    }


def in_process_baseline(robots: int, steps: int, planner: str, map_name: str, fleet_throughput: float) -> dict:
    """The same episode in one process (mats_ros.eval.runner): the cost of the world + planners
    without DDS, timed right after the fleet run so machine load hits both alike."""
    t0, c0 = time.perf_counter(), time.process_time()
    result = run_episode(load_map(map_name), robots, 0, planner, steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if abs(result.throughput - fleet_throughput) > 1e-5:  # metrics round to 6 digits
        raise RuntimeError(f"in-process throughput {result.throughput} != fleet {fleet_throughput}")
    return {"in_process_wall_ms_per_step": round(1000 * wall / steps, 2),
            "in_process_cpu_ms_per_robot_step": round(1000 * cpu / (steps * robots), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--steps", type=int, default=256)
    ap.add_argument("--planner", default="greedy")
    ap.add_argument("--map", default="warehouse")
    ap.add_argument("--processes", type=int, help="planner processes (default: as mats-ros fleet picks)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = [bench(n, args.steps, args.planner, args.map, args.processes) for n in args.robots]
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"{'robots':>6} {'procs':>5} {'wall ms/step':>12} {'world step ms':>13} {'CPU ms/robot-step':>17} "
          f"{'(mean)':>7} {'throughput':>10} {'total s':>7} {'in-proc ms/step':>15} {'in-proc CPU ms/robot-step':>25}")
    for r in rows:
        print(f"{r['robots']:>6} {r['planner_processes']:>5} {r['wall_ms_per_step_median']:>12} "
              f"{r['world_step_ms_median']:>13} {r['cpu_ms_per_robot_step_median']:>17} "
              f"{r['cpu_ms_per_robot_step_mean']:>7} {r['throughput']:>10.4f} {r['total_wall_s']:>7} "
              f"{r['in_process_wall_ms_per_step']:>15} {r['in_process_cpu_ms_per_robot_step']:>25}")
    for r in rows:
        print("  " + r["command"])


if __name__ == "__main__":
    main()
