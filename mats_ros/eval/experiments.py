"""The paper's experiment families: maps, robot counts and seeds, run, tabulated and plotted.

Families (``FAMILIES``; 512 steps each, as in the paper):

- ``random``: 20x20 random maps at 0, 10, 20, 30 % obstacles, 10 maps per density (40 maps, as
  in the paper) x 5 instances, 32 and 64 robots.
- ``mazes``: 10x10, 20x20 and 30x30 mazes (one-cell corridors; the project's generator, not
  PRIMAL2's, with 20 % of the inner walls reopened, ``maze-S-1-M-loops20``, because PRIMAL2's
  mazes have cycles and a perfect maze is a tree), 50 maps per size x 1 instance, 8/16/32/64
  robots (where they fit).
- ``warehouse``: the 33x46 RHCR warehouse, 10 instances, 32, 64, 96, 128, 160, 192 robots.
- ``ablation``: the warehouse again, CostTracer vs MATS-LP and its ablations (random policy,
  no proximal planning, 125 and 500 expansions).
- ``dense`` (256 steps, the POGEMA benchmark's dense-fleet instances, issue 13): the warehouse
  (instance seeds 0-4) with 96, 128 and 192 robots; and 64 robots on 10 random maps and 10 mazes
  of 17-21 cells a side drawn with the benchmark's generators (``scatter-...`` and
  ``wallmaze-...`` of map seeds 0-9, see :mod:`mats_ros.core.maps`), instance seed 0. These map
  seeds give the benchmark's validation maps 000-009 of its random and maze families, and the
  instance draw the start cells of its 64-robot scenarios (checked: random map 000, mazes 000
  and 001; test_core_maps.py). Default
  planners: ``DENSE_PLANNERS`` (congestion-aware MATS-LP with and without one-way lanes, the
  paper's MATS-LP, CostTracer alone, the Follower-style baselines, the best with lanes too).
- ``heldout`` (256 steps): 64 robots on 10 more random maps of 17-21 cells, map seeds 13-22
  (``HELDOUT_MAPS``: no planner option was chosen on them; seeds 0-9 are ``dense``'s, 10-12 the
  tuning maps), instance seed 0. Default planners: ``HELDOUT_PLANNERS`` (the paper's MATS-LP,
  congestion-aware MATS-LP with and without the jam escape, the distilled Follower-style baseline).

``--quick`` runs a reduced grid of each family (64 steps, fewer maps, robots and seeds; ``dense``:
16 steps, one instance of each of its three map kinds) that finishes in minutes; its numbers
show the trend, not the paper's figures.

A planner spec is a registered name, optionally with options and a label:
``mats-lp:expansions=125`` (label ``mats-lp:expansions=125``), ``mats-lp@K1:planning_agents=1`` or
``mats-lp:expansions=125;c_puct=3`` (several options: ``;``).
Results go to ``<out>/<family>.csv`` (one row per episode; an existing file is resumed: episodes
already in it are not run again) and ``<out>/<family>.png`` (throughput vs robots, mean and 95 %
confidence interval over maps and instances, one panel per map group). An episode still running
saves its state every 5 minutes to ``<out>/checkpoints/`` and the same command resumes it there
(:mod:`.checkpoint`; ``--no-checkpoints`` turns this off). SIGINT (Ctrl-C) or SIGTERM stops the
run after the running episodes' current step, saving them first (a second signal stops at once).
"""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

DEFAULT_PLANNERS = ("greedy", "cost-tracer", "mats-lp")
ABLATION_PLANNERS = ("cost-tracer", "mats-lp", "mats-lp-random-policy", "mats-lp-no-proximal",
                     "mats-lp:expansions=125", "mats-lp:expansions=500")
DENSE_PLANNERS = ("mats-lp-lanes", "mats-lp-congestion", "mats-lp", "cost-tracer", "follower",
                  "follower-ct@follower-ct-la3:lookahead=3",
                  "follower-ct@follower-ct-la3-distilled:lookahead=3;weights=costtracer-distilled",
                  "follower-ct@follower-ct-la3-distilled-lanes4:lookahead=3;weights=costtracer-distilled;lanes=4")
HELDOUT_PLANNERS = ("mats-lp", "mats-lp-congestion@mats-lp-congestion-escape16:escape_after=16",
                    "follower-ct@follower-ct-la3-distilled:lookahead=3;weights=costtracer-distilled",
                    "mats-lp-congestion")
# Families whose default planners are not DEFAULT_PLANNERS.
FAMILY_PLANNERS = {"ablation": ABLATION_PLANNERS, "dense": DENSE_PLANNERS, "heldout": HELDOUT_PLANNERS}
CSV_FIELDS = ("family", "group", "map", "agents", "seed", "planner", "steps", "throughput", "goals_reached",
              "ms_per_decision", "wall_s")


@dataclass(frozen=True)
class Episode:
    """One run: ``map`` name, ``agents``, instance ``seed``, planner spec, ``steps``; ``group``
    is the panel it is plotted in."""

    family: str
    group: str
    map: str
    agents: int
    seed: int
    planner: str
    steps: int


@dataclass(frozen=True)
class PlannerSpec:
    label: str
    name: str
    options: dict = field(default_factory=dict)


def parse_planner(spec: str) -> PlannerSpec:
    """``name[@label][:key=value,...]`` -> :class:`PlannerSpec` (values parsed by the planner)."""
    text = spec.strip()
    if not text:
        raise ValueError("empty planner spec")
    head, _, opts = text.partition(":")
    name, _, label = head.partition("@")
    options = {}
    for item in filter(None, opts.replace(";", ",").split(",")):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"planner spec {spec!r}: option {item!r} is not key=value")
        options[key.strip()] = value.strip()
    return PlannerSpec(label or text, name, options)


def _maze_agents(size: int, counts: Sequence[int]) -> list[int]:
    from ..core.maps import maze_map

    free = maze_map(size, 1, 0).num_free
    return [n for n in counts if 2 * n <= free]


def family_planners(family: str) -> tuple[str, ...]:
    """The planner specs a family runs when none are given."""
    return FAMILY_PLANNERS.get(family, DEFAULT_PLANNERS)


DENSE_WAREHOUSE_AGENTS = (96, 128, 192)
DENSE_WAREHOUSE_SEEDS = range(5)
DENSE_SMALL_MAPS = range(10)        # map seeds of the 17-21 cell random maps and mazes
DENSE_SMALL_AGENTS = 64
DENSE_STEPS = 256
HELDOUT_MAPS = range(13, 23)        # map seeds of the held-out random maps


def _dense_episodes(planners: Sequence[str], quick: bool) -> list[Episode]:
    from ..core.maps import benchmark_maze_name, benchmark_random_name

    steps = 16 if quick else DENSE_STEPS
    agents = DENSE_WAREHOUSE_AGENTS[:1] if quick else DENSE_WAREHOUSE_AGENTS
    seeds = range(1) if quick else DENSE_WAREHOUSE_SEEDS
    maps = range(1) if quick else DENSE_SMALL_MAPS
    out = [Episode("dense", "warehouse 33x46", "warehouse", n, s, p, steps)
           for n in agents for s in seeds for p in planners]
    for group, name in (("random 17-21", benchmark_random_name), ("maze 17-21", benchmark_maze_name)):
        out += [Episode("dense", group, name(m), DENSE_SMALL_AGENTS, 0, p, steps) for m in maps for p in planners]
    return out


def _heldout_episodes(planners: Sequence[str], quick: bool) -> list[Episode]:
    """Planner-major order: the slowest planner (listed first) starts first, so two workers
    finish close together."""
    from ..core.maps import benchmark_random_name

    steps = 16 if quick else DENSE_STEPS
    maps = HELDOUT_MAPS[:1] if quick else HELDOUT_MAPS
    return [Episode("heldout", "random 17-21 held-out", benchmark_random_name(m), DENSE_SMALL_AGENTS, 0, p, steps)
            for p in planners for m in maps]


def episodes(family: str, planners: Sequence[str], quick: bool = False) -> list[Episode]:
    """Every episode of a family (see the module docstring)."""
    steps = 64 if quick else 512
    out: list[Episode] = []
    if family == "dense":
        return _dense_episodes(planners, quick)
    if family == "heldout":
        return _heldout_episodes(planners, quick)
    if family == "random":
        densities = (10, 30) if quick else (0, 10, 20, 30)
        maps = range(2) if quick else range(10)
        instances = range(1) if quick else range(5)
        agents = (16, 32) if quick else (32, 64)
        for d in densities:
            for m in maps:
                for s in instances:
                    for n in agents:
                        for p in planners:
                            out.append(Episode(family, f"{d}% obstacles", f"random-20-{d}-{m}", n, s, p, steps))
    elif family == "mazes":
        sizes = (10, 20) if quick else (10, 20, 30)
        maps = range(2) if quick else range(50)
        counts = (8, 16) if quick else (8, 16, 32, 64)
        for size in sizes:
            for m in maps:
                for n in _maze_agents(size, counts):
                    for p in planners:
                        out.append(Episode(family, f"maze {size}x{size}", f"maze-{size}-1-{m}-loops20", n, m, p, steps))
    elif family in ("warehouse", "ablation"):
        if family == "warehouse":
            agents = (32, 64) if quick else (32, 64, 96, 128, 160, 192)
            seeds = range(1) if quick else range(10)
        else:
            agents = (16, 32) if quick else (32, 64, 96, 128, 160, 192)
            seeds = range(1) if quick else range(10)
        for n in agents:
            for s in seeds:
                for p in planners:
                    out.append(Episode(family, "warehouse 33x46", "warehouse", n, s, p, steps))
    else:
        raise ValueError(f"unknown experiment family {family!r}; known: {', '.join(FAMILIES)}")
    return out


FAMILIES = {
    "random": "20x20 random maps, 0-30 % obstacles, 40 maps x 5 instances, 32/64 robots",
    "mazes": "10x10, 20x20, 30x30 mazes, 50 maps each, 8-64 robots",
    "warehouse": "the 33x46 warehouse, 10 instances, 32-192 robots",
    "ablation": "warehouse: CostTracer, MATS-LP and its ablations",
    "dense": "256 steps: the warehouse, 5 instances, 96/128/192 robots; 64 robots on 10 random maps and "
             "10 mazes of 17-21 cells (the POGEMA benchmark's generators)",
    "heldout": "256 steps: 64 robots on 10 random maps of 17-21 cells (map seeds 13-22) no option was tuned on",
}


def checkpoint_path(checkpoints: Path, episode: Episode) -> Path:
    """Where ``episode`` keeps its checkpoint under ``checkpoints``: a readable name plus a digest
    of the episode with its full planner spec (specs hold characters a file name should not)."""
    import hashlib

    label = parse_planner(episode.planner).label
    key = repr((episode.family, episode.map, episode.agents, episode.seed, episode.planner, episode.steps))
    readable = re.sub(r"[^A-Za-z0-9._-]+", "_", f"{episode.map}-x{episode.agents}-s{episode.seed}-{label}")[:80]
    return checkpoints / f"{readable}-{hashlib.sha256(key.encode()).hexdigest()[:8]}.ckpt"


# ----------------------------------------------------------------------------- stopping on a signal

_stop_event = None  # while run_family runs: an Event its worker processes share
_stop_signals: list[int] = []  # the signals this process has received since _install_stop


class ExperimentStopped(Exception):
    """``run_family`` stopped on a signal (``signum``): the rows of the finished episodes are
    written and the running ones saved to ``saved`` (checkpoint files); the same call resumes."""

    def __init__(self, signum: int, written: int, saved: Sequence[Path]):
        names = ", ".join(p.name for p in saved) or "none"
        super().__init__(f"stopped by signal {signum}: {written} episode(s) written, {len(saved)} saved part-way "
                         f"({names}); the same command resumes them")
        self.signum, self.written, self.saved = signum, written, list(saved)


def _stop_requested() -> bool:
    return _stop_event is not None and _stop_event.is_set()


def _on_stop_signal(signum, frame) -> None:
    _stop_signals.append(signum)
    if len(_stop_signals) > 1:
        raise KeyboardInterrupt  # asked twice: stop now, losing what the last checkpoint does not hold
    _stop_event.set()


def _install_stop(event, announce: bool = False) -> dict:
    """Make SIGINT and SIGTERM set ``event``: the episodes of this process (and of every process
    sharing ``event``) save and stop after their current step. Returns the handlers replaced (none
    outside the main thread, where Python cannot take signals)."""
    global _stop_event
    _stop_event = event
    _stop_signals.clear()
    if threading.current_thread() is not threading.main_thread():
        return {}
    handler = _on_stop_signal
    if announce:
        def handler(signum, frame):
            if not _stop_signals:  # os.write: a print here could re-enter a print the signal interrupted
                os.write(2, b"stopping after the current step of each running episode (saving it); "
                            b"signal again to stop at once\n")
            _on_stop_signal(signum, frame)
    return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}


def _uninstall_stop(previous: dict) -> None:
    global _stop_event
    for s, h in previous.items():
        signal.signal(s, h)
    _stop_event = None


def run_one(episode: Episode, checkpoints: Path | None = None) -> dict[str, Any]:
    """Run (or resume, from its file under ``checkpoints``) one episode and return its CSV row (a
    plain dict; picklable, for worker processes). Inside ``run_family``, a stop signal makes it
    save and raise :class:`~.runner.EpisodeStopped` (at once when the episode has not started)."""
    from ..core.maps import load_map
    from .runner import EpisodeStopped, run_episode

    if _stop_requested():
        raise EpisodeStopped(0, None)
    spec = parse_planner(episode.planner)
    grid = load_map(episode.map)
    res = run_episode(grid, episode.agents, episode.seed, spec.name, episode.steps, spec.options,
                      checkpoint=None if checkpoints is None else checkpoint_path(checkpoints, episode),
                      stop=_stop_requested)
    return {
        "family": episode.family, "group": episode.group, "map": episode.map, "agents": episode.agents,
        "seed": episode.seed, "planner": spec.label, "steps": episode.steps,
        "throughput": res.throughput, "goals_reached": res.goals_reached,
        "ms_per_decision": res.ms_per_decision, "wall_s": res.wall_s,
    }


def _row_key(row: dict) -> tuple:
    return (row["family"], row["map"], int(row["agents"]), int(row["seed"]), row["planner"], int(row["steps"]))


def read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for i, row in enumerate(rows, start=2):
        missing = [k for k in CSV_FIELDS if k not in row or row[k] in (None, "")]
        if missing:
            raise ValueError(f"{path}:{i}: row lacks {', '.join(missing)}")
    return rows


def run_family(family: str, planners: Sequence[str], out_dir: Path, quick: bool = False, jobs: int = 1,
               log: Callable[[str], None] | None = None, progress: bool = True,
               groups: Sequence[str] = (), checkpoints: bool = True) -> Path:
    """Run (or resume) a family; write ``<family>.csv``; return its path.

    ``checkpoints``: every episode saves its state every 5 minutes to
    ``<out>/checkpoints/<episode>.ckpt`` (:mod:`.checkpoint`) and, run again, resumes from it, so
    an episode longer than a working session finishes over several; its file is removed when its
    row is written.

    ``log`` gets one line per episode (default: printed above the progress bar on stderr);
    ``progress`` shows a bar with episodes done, rate and ETA (when stderr is a terminal);
    ``groups``: run only the episodes whose ``group`` starts with one of these prefixes (all when
    empty); a prefix that matches no group of the family is refused (``ValueError``).
    SIGINT / SIGTERM: the running episodes save and stop after their current step, then
    :class:`ExperimentStopped` is raised (rows finished before it are written).
    """
    from ..core.progress import Progress
    from .runner import EpisodeStopped

    for p in planners:
        parse_planner(p)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / f"{family}.csv"
    done_rows = read_rows(csv_path)
    done = {_row_key(r) for r in done_rows}
    grid = episodes(family, planners, quick)
    if groups:
        known = sorted({e.group for e in grid})
        unmatched = [g for g in groups if not any(k.startswith(g) for k in known)]
        if unmatched:
            raise ValueError(f"no group of {family!r} starts with {', '.join(map(repr, unmatched))}; "
                             f"groups: {', '.join(map(repr, known))}")
        grid = [e for e in grid if any(e.group.startswith(g) for g in groups)]
    todo = [e for e in grid
            if (e.family, e.map, e.agents, e.seed, parse_planner(e.planner).label, e.steps) not in done]
    total = len(todo) + len(done)
    bar = Progress(len(todo), family, unit="episode", force=False) if progress else None
    if log is None:
        log = bar.write if bar is not None else (lambda s: print(s, file=sys.stderr, flush=True))
    log(f"{family}: {len(todo)} episodes to run ({len(done)} already in {csv_path})")
    new_file = not csv_path.exists()
    t0 = time.perf_counter()
    stopped: list[EpisodeStopped] = []
    event = _stop_context(jobs).Event()
    previous = _install_stop(event, announce=True)
    try:
        with open(csv_path, "a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
            if new_file:
                writer.writeheader()
            k = 0
            for row in _execute(todo, jobs, out_dir / "checkpoints" if checkpoints else None, event):
                if isinstance(row, EpisodeStopped):
                    stopped.append(row)
                    continue
                k += 1
                writer.writerow(row)
                f.flush()
                elapsed = time.perf_counter() - t0
                eta = elapsed / k * (len(todo) - k)
                log(f"[{len(done) + k}/{total}] {row['map']} x{row['agents']} seed {row['seed']} {row['planner']}: "
                    f"throughput {row['throughput']:.3f}, {row['ms_per_decision']:.1f} ms/decision "
                    f"(elapsed {elapsed:.0f}s, eta {eta:.0f}s)")
                if bar is not None:
                    bar.step()
    finally:
        _uninstall_stop(previous)
    if bar is not None:
        bar.close()
    if event.is_set():
        raise ExperimentStopped(_stop_signals[0] if _stop_signals else signal.SIGTERM, k,
                                [s.checkpoint for s in stopped if s.checkpoint is not None])
    return csv_path


def _stop_context(jobs: int):
    """Where the stop Event lives: shared with worker processes when there are any."""
    if jobs <= 1:
        return threading
    import multiprocessing

    return multiprocessing.get_context()


def _execute(todo: Sequence[Episode], jobs: int, checkpoints: Path | None, event) -> Iterable:
    """Each episode's row (dict), or its :class:`~.runner.EpisodeStopped` once ``event`` is set."""
    from .runner import EpisodeStopped

    if jobs <= 1:
        for e in todo:
            try:
                yield run_one(e, checkpoints)
            except EpisodeStopped as stop:
                yield stop
                return
        return
    from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=jobs, initializer=_install_stop, initargs=(event,)) as pool:
        futures = [pool.submit(run_one, e, checkpoints) for e in todo]
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except EpisodeStopped as stop:
                for other in futures:
                    other.cancel()
                yield stop
            except CancelledError:
                pass


# ----------------------------------------------------------------------------- statistics and plot

def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """``(mean, half-width)`` of a Student-t 95 % confidence interval (half-width 0 for one value)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan
    m = sum(values) / n
    if n == 1:
        return m, 0.0
    from scipy.stats import t

    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    return m, float(t.ppf(0.975, n - 1)) * sd / math.sqrt(n)


def summarize(rows: Sequence[dict]) -> list[dict]:
    """One line per (group, planner, agents): episodes, mean throughput, CI half-width, ms/decision."""
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        cells.setdefault((r["group"], r["planner"], int(r["agents"])), []).append(r)
    out = []
    for (group, planner, agents), rs in sorted(cells.items()):
        m, h = mean_ci95([float(r["throughput"]) for r in rs])
        ms = sum(float(r["ms_per_decision"]) for r in rs) / len(rs)
        out.append({"group": group, "planner": planner, "agents": agents, "episodes": len(rs),
                    "throughput": m, "ci95": h, "ms_per_decision": ms})
    return out


def plot(rows: Sequence[dict], path: Path, title: str) -> Path:
    """Throughput vs robots, mean with a shaded 95 % CI, one panel per group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = summarize(rows)
    groups = sorted({s["group"] for s in summary}, key=_group_order)
    planners = list(dict.fromkeys(r["planner"] for r in rows))
    fig, axes = plt.subplots(1, len(groups), figsize=(4.2 * len(groups), 3.6), squeeze=False)
    for ax, group in zip(axes[0], groups):
        for planner in planners:
            pts = sorted((s["agents"], s["throughput"], s["ci95"]) for s in summary
                         if s["group"] == group and s["planner"] == planner)
            if not pts:
                continue
            x = [p[0] for p in pts]
            y = [p[1] for p in pts]
            h = [p[2] for p in pts]
            ax.plot(x, y, marker="o", label=planner)
            ax.fill_between(x, [a - b for a, b in zip(y, h)], [a + b for a, b in zip(y, h)], alpha=0.2)
        ax.set_title(group)
        ax.set_xlabel("robots")
        ax.set_ylabel("throughput (goals / step)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def throughput_by_robots(rows: Sequence[dict]) -> list[dict]:
    """Throughput against robot count per planner, pooled over every map of the rows: one line
    per (planner, robots) with episodes, mean throughput and the 95 % CI half-width."""
    cells: dict[tuple, list[float]] = {}
    for r in rows:
        cells.setdefault((r["planner"], int(r["agents"])), []).append(float(r["throughput"]))
    order = list(dict.fromkeys(r["planner"] for r in rows))
    out = []
    for (planner, agents), values in sorted(cells.items(), key=lambda kv: (order.index(kv[0][0]), kv[0][1])):
        m, h = mean_ci95(values)
        out.append({"planner": planner, "agents": agents, "episodes": len(values), "throughput": m, "ci95": h})
    return out


def plot_throughput_vs_robots(rows: Sequence[dict], path: Path, title: str) -> Path:
    """One panel: throughput (goals/step) against robots, one line per planner (mean and 95 % CI
    over all maps and seeds); also writes the numbers as ``<path>.csv`` next to the PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = throughput_by_robots(rows)
    with open(Path(path).with_suffix(".csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=("planner", "agents", "episodes", "throughput", "ci95"))
        writer.writeheader()
        writer.writerows(table)
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    for planner in dict.fromkeys(t["planner"] for t in table):
        pts = [t for t in table if t["planner"] == planner]
        x = [t["agents"] for t in pts]
        y = [t["throughput"] for t in pts]
        h = [t["ci95"] for t in pts]
        ax.errorbar(x, y, yerr=h, marker="o", capsize=3, label=planner)
    ax.set_xlabel("robots")
    ax.set_ylabel("throughput (goals / step)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _group_order(group: str):
    digits = "".join(ch if ch.isdigit() else " " for ch in group).split()
    return (int(digits[0]) if digits else 0, group)


def format_table(summary: Sequence[dict]) -> str:
    lines = [f"{'group':18s} {'planner':28s} {'robots':>6s} {'runs':>4s} {'throughput':>10s} {'+-95%':>7s} {'ms/dec':>8s}"]
    for s in summary:
        lines.append(f"{s['group']:18s} {s['planner']:28s} {s['agents']:6d} {s['episodes']:4d} "
                     f"{s['throughput']:10.3f} {s['ci95']:7.3f} {s['ms_per_decision']:8.2f}")
    return "\n".join(lines)
