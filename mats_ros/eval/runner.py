"""In-process fleet runs: one world, one planner object per robot, each fed only its observation."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from ..core.distances import CostToGo
from ..core.grid import GridMap
from ..core.observation import DEFAULT_OBS_RADIUS
from ..core.world import LifelongWorld
from ..planning.protocol import act_all, planner_rng  # noqa: F401  (planner_rng: re-exported for old imports)
from ..planning.registry import make_planner
from .checkpoint import episode_header, load_checkpoint, save_checkpoint


class EpisodeStopped(Exception):
    """``run_episode`` was asked to stop (its ``stop()`` turned true) after step ``step``; its state
    is in ``checkpoint`` when the run had one (``None``: nothing kept)."""

    def __init__(self, step: int, checkpoint: Optional[Path]):
        kept = f"saved to {checkpoint}" if checkpoint is not None else "not saved"
        super().__init__(f"stopped after step {step}, {kept}")
        self.step = step
        self.checkpoint = checkpoint

    def __reduce__(self):  # raised in worker processes: rebuilt from its fields, not its message
        return EpisodeStopped, (self.step, self.checkpoint)


def check_obs_radius(name: str, planners, obs_radius: int) -> None:
    """Refuse, at start, planners that read another observation radius than the run's (a
    planner with an ``obs_radius`` attribute: the network planners, whose weights fix it)."""
    for p in planners[:1]:
        theirs = getattr(p, "obs_radius", None)
        if theirs is not None and theirs != obs_radius:
            raise ValueError(f"planner {name} reads obs_radius {theirs} (window {2 * theirs + 1}x{2 * theirs + 1}, "
                             f"its weights'), the run's obs_radius is {obs_radius}")


@dataclass
class EpisodeResult:
    """One episode. ``positions``: ``int64 [T+1, N, 2]`` when recorded."""

    map: str
    agents: int
    seed: int
    steps: int
    planner: str
    throughput: float
    goals_reached: int
    ms_per_decision: float
    wall_s: float
    positions: Optional[np.ndarray] = field(default=None, repr=False)
    cycles_broken: Optional[int] = None  # moves drawn by MATS-LP's cycle breaking, fleet total
    escapes: Optional[int] = None  # jam escapes started (``escape_after > 0``), fleet total

    def summary(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in ("map", "agents", "seed", "steps", "planner", "throughput",
                                             "goals_reached", "ms_per_decision", "wall_s")}
        if self.cycles_broken is not None:
            out["cycles_broken"] = self.cycles_broken
        if self.escapes is not None:
            out["escapes"] = self.escapes
        return out


def run_episode(grid: GridMap, agents: int, seed: int, planner: str, steps: int = 512,
                planner_config: dict[str, Any] | None = None, obs_radius: int = DEFAULT_OBS_RADIUS,
                record: bool = False, progress: Callable[[int, int, LifelongWorld], None] | None = None,
                on_decide: Callable[[LifelongWorld, list, list], None] | None = None,
                checkpoint: Optional[Path] = None, checkpoint_every_s: float = 300.0,
                stop: Callable[[], bool] | None = None) -> EpisodeResult:
    """Run one lifelong episode of ``steps`` steps.

    ``ms_per_decision`` is CPU time (``time.process_time``) spent in the planners, per robot per
    step, in milliseconds. ``on_decide(world, observations, actions)`` (if given) sees every
    step's observations and the planners' actions before the world applies them (recording).

    ``checkpoint``: a file (:mod:`.checkpoint`) the episode's state is saved to after a step once
    ``checkpoint_every_s`` seconds of wall time have passed since the last save (0: after every
    step); when it exists at the start the episode resumes from it (refused, naming the fields,
    when it belongs to another episode or other behaviour code); it is deleted when the episode
    ends. A resumed episode decides exactly as an uninterrupted one; its ``ms_per_decision`` and
    ``wall_s`` add up every part's.

    ``stop()`` (if given) is asked after every step; when it is true the run saves its checkpoint
    right away (when it has one) and raises :class:`EpisodeStopped`: a stop loses no step done.
    """
    ctg = CostToGo(grid)
    header = episode_header(grid, agents, seed, planner, steps, planner_config, obs_radius) if checkpoint else None
    if checkpoint is not None and Path(checkpoint).exists():
        world, planners, cpu, wall_before, trajectory = load_checkpoint(checkpoint, header, grid, ctg)
    else:
        world = LifelongWorld.for_map(grid, agents, seed, steps, obs_radius, ctg)
        planners = [make_planner(planner, grid, i, planner_config, planner_rng(seed, i), cost_to_go=ctg)
                    for i in range(agents)]
        trajectory = [world.positions.copy()] if record else None
        cpu, wall_before = 0.0, 0.0
    check_obs_radius(planner, planners, obs_radius)
    if record and trajectory is None:
        raise ValueError(f"{checkpoint}: the checkpointed run did not record positions; delete it to start over")
    wall0 = last_save = time.perf_counter()
    while not world.done:
        observations = world.observe()
        c0 = time.process_time()
        actions = act_all(planners, observations)
        cpu += time.process_time() - c0
        if on_decide is not None:
            on_decide(world, observations, actions)
        world.step(np.asarray(actions, dtype=np.int64))
        if record:
            trajectory.append(world.positions.copy())
        now = time.perf_counter()
        stopping = stop is not None and not world.done and stop()
        if checkpoint is not None and not world.done and (stopping or now - last_save >= checkpoint_every_s):
            state = (world, planners, cpu, wall_before + now - wall0, trajectory)
            save_checkpoint(checkpoint, header, state, grid, ctg)
            last_save = time.perf_counter()
        if stopping:
            raise EpisodeStopped(world.t, checkpoint)
        if progress is not None:
            progress(world.t, steps, world)
    wall = wall_before + time.perf_counter() - wall0
    if checkpoint is not None:
        Path(checkpoint).unlink(missing_ok=True)
    broken = [p.cycles_broken for p in planners if hasattr(p, "cycles_broken")]
    escapes = [p.escape.escapes for p in planners if getattr(p, "escape", None) is not None]
    return EpisodeResult(grid.name, agents, seed, steps, planner, world.throughput, world.total_reached,
                         1000.0 * cpu / (steps * agents), wall,
                         np.stack(trajectory) if record else None,
                         sum(broken) if broken else None, sum(escapes) if escapes else None)
