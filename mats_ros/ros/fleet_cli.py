"""``mats-ros fleet``: a whole fleet over ROS 2 from a pip install.

Starts the world simulator and a few planner processes (robots split across them, DDS
participants <= 32), on a private ROS domain with loopback-only DDS, prints throughput as the
run goes and the final throughput, and stops every process it started on Ctrl-C/SIGTERM.
Nothing here imports rclpy: the children do.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", metavar="FILE", help="a ros__parameters YAML scenario (see config/)")
    src.add_argument("--map", help="map name (warehouse, random-S-D-K, maze-S-W-K) or map file")
    parser.add_argument("--robots", type=int, help="number of robots (default 32, or the scenario's)")
    parser.add_argument("--planner", help="planner name (default greedy, or the scenario's)")
    parser.add_argument("--planner-config", metavar="JSON", help="planner options as a JSON object")
    parser.add_argument("--steps", type=int, help="episode length in steps (default 512)")
    parser.add_argument("--seed", type=int, help="instance seed (default 0)")
    parser.add_argument("--obs-radius", type=int, help="field-of-view radius (default 5)")
    parser.add_argument("--deadline", type=float, metavar="S",
                        help="seconds to wait for a step's moves; 0 = forever (default 1.0)")
    parser.add_argument("--processes", type=int, metavar="P", help="planner processes (default: by fleet size)")
    parser.add_argument("--domain-id", type=int, metavar="D", help="ROS_DOMAIN_ID 1-232 (default: from the pid)")
    parser.add_argument("--workdir", metavar="DIR", help="where params, DDS profile, logs and trajectory go "
                                                         "(default: a new temporary directory)")
    parser.add_argument("--start-timeout", type=float, default=120.0, metavar="S",
                        help="seconds the world waits for all planners before starting anyway (default 120)")
    parser.add_argument("--json", action="store_true", help="print the final summary as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")


def scenario_from_args(args):
    from .scenario import Scenario

    base = Scenario.from_yaml(args.scenario) if args.scenario else Scenario(map=args.map)
    return base.with_overrides(robots=args.robots, planner=args.planner, planner_config=args.planner_config,
                               steps=args.steps, seed=args.seed, obs_radius=args.obs_radius,
                               deadline_s=args.deadline, map=args.map)


class _Stop(Exception):
    pass


def run(args) -> int:
    from ..core.instances import make_instance
    from ..core.maps import load_map
    from .fleet_processes import MAX_PARTICIPANTS, FleetRun, default_processes, split_robots

    try:
        scenario = scenario_from_args(args)
        grid = load_map(scenario.map)
        make_instance(grid, scenario.robots, scenario.seed, scenario.obs_radius)  # fails early if it cannot fit
        processes = args.processes or default_processes(scenario.robots)
        if not 1 <= processes <= MAX_PARTICIPANTS - 1:
            raise ValueError(f"--processes must be in [1, {MAX_PARTICIPANTS - 1}] (DDS participants <= "
                             f"{MAX_PARTICIPANTS}), got {processes}")
        blocks = split_robots(scenario.robots, processes)
        if args.domain_id is not None and not 1 <= args.domain_id <= 232:
            raise ValueError(f"--domain-id must be in 1..232, got {args.domain_id}")
    except ValueError as exc:
        print(f"mats-ros fleet: {exc}", file=sys.stderr)
        return 2

    fleet = FleetRun(scenario, domain_id=args.domain_id, workdir=Path(args.workdir) if args.workdir else None)
    out = sys.stdout
    print(f"fleet: {scenario.robots} robots on {grid.name}, planner {scenario.planner}, {scenario.steps} steps, "
          f"seed {scenario.seed}, deadline {scenario.deadline_s or 'none'}; {processes} planner process(es), "
          f"ROS_DOMAIN_ID={fleet.domain_id}; logs in {fleet.workdir}", file=out, flush=True)

    def on_term(signum, frame):
        raise _Stop()

    old_term = signal.signal(signal.SIGTERM, on_term)
    final = None
    t0 = time.monotonic()
    try:
        for first, last in blocks:
            fleet.start_planners(first, last)
        world = fleet.start_world({"start_timeout_s": args.start_timeout})
        every = max(1, scenario.steps // 16)
        last_print = 0.0
        for line in world.stdout:
            try:
                m = json.loads(line)
            except ValueError:
                continue
            if m.get("final"):
                final = m
                continue
            now = time.monotonic()
            if not args.quiet and (m["step"] % every == 0 or now - last_print >= 5.0):
                last_print = now
                print(f"step {m['step']:>6}/{m['steps']}  throughput {m['throughput']:.4f}  goals {m['goals_reached']:>6}  "
                      f"missed {m['missed_moves']}  rejected {m['rejected_total']}  "
                      f"step {m['step_ms']['median']:.1f} ms  ({now - t0:.0f} s)", file=out, flush=True)
            dead = [p for p in fleet.planners if p.poll() is not None]
            if dead and scenario.deadline_s == 0:
                raise RuntimeError(f"a planner process exited (code {dead[0].returncode}) and the deadline is 0: "
                                   f"the world would wait forever\n{fleet.log_tail(_log_name(fleet, dead[0]))}")
        rc = world.wait()
    except (KeyboardInterrupt, _Stop):
        print("fleet: interrupted; stopping every process", file=sys.stderr)
        fleet.stop_all()
        return 130
    except RuntimeError as exc:
        print(f"mats-ros fleet: {exc}", file=sys.stderr)
        fleet.stop_all()
        return 1
    finally:
        signal.signal(signal.SIGTERM, old_term)
        fleet.stop_all()
    wall = time.monotonic() - t0
    if rc != 0 or final is None:
        print(f"mats-ros fleet: the world exited with code {rc} before the end of the episode\n"
              f"{fleet.log_tail('world.log')}", file=sys.stderr)
        return 1
    final["wall_s"] = round(wall, 3)
    final["cpu_s"] = round(fleet.cpu_seconds(), 3)
    if args.json:
        print(json.dumps(final), file=out)
    late = final["rejected"].get("late_move", 0)
    print(f"final throughput: {final['throughput']:.4f} goals/step ({final['goals_reached']} goals, "
          f"{final['step']} steps, {final['robots']} robots); missed moves {final['missed_moves']} "
          f"({late} answered late), other rejected payloads {final['rejected_total'] - late}; wall {wall:.1f} s",
          file=out, flush=True)
    return 0


def _log_name(fleet, proc) -> str:
    robots = proc.args[proc.args.index("--robots") + 1] if "--robots" in proc.args else "?"
    return f"planner_{robots}.log"
