"""Episode checkpoints: an in-process episode stopped part-way resumes where it stopped.

The paper's MATS-LP takes hours per dense episode here (docs/BENCHMARKS.md), longer than a
working session, so :func:`~mats_ros.eval.runner.run_episode` can save its state every few
minutes and take it up again in another process. A checkpoint holds what evolves during the
episode: the world (positions, goal streams, counters), every planner's memory and generator
state, and the runner's tallies (CPU and wall time so far, the trajectory when recorded).

What every planner only reads is saved by name and rebuilt on load, not copied:

- the run's map and its :class:`~mats_ros.core.distances.CostToGo` (the resuming run builds them
  again from the map name, and the header's map digest checks they are the same map);
- network evaluators (by weights file, runtime, threads and chunk);
- the run's per-map precomputation (:class:`~mats_ros.planning.imdp.MapContext`,
  :class:`~mats_ros.core.congestion.CongestionPaths`, :class:`~mats_ros.policy.features.FeatureContext`,
  when they are the process's shared ones) and situation caches
  (:class:`~mats_ros.planning.search_states.SituationCache`): a resumed run builds them again,
  their caches empty. They are pure memos (distance fields; the network's row for a situation,
  from a batch-invariant evaluator), so the decisions stay the same; ``test_eval_checkpoint.py``
  checks whole resumed episodes against uninterrupted ones. Saving them by value took 8 s and
  19 MB per save at 192 robots (their tables are millions of small Python objects).

A checkpoint also records a digest of the behaviour code (``mats_ros/core``, ``planning``,
``policy`` and the shipped weights): one made by other code is refused, so a row never mixes two
versions of a planner. Files are written atomically (a temporary file, then a rename) and loaded
with an unpickler that admits only the classes an episode's state is made of.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import zlib
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..core.congestion import CongestionPaths
from ..core.distances import CostToGo
from ..core.grid import GridMap
from ..planning.cost_tracer_planner import shared_context
from ..planning.imdp import MapContext
from ..planning.mats_lp import shared_contexts
from ..planning.search_states import SituationCache
from ..planning.shared import shared_paths
from ..policy.evaluator import Evaluator
from ..policy.features import FeatureContext

MAGIC = b"mats_ros episode checkpoint\n"
FORMAT = 1
_BEHAVIOUR_DIRS = ("core", "planning", "policy")


def code_digest() -> str:
    """sha256 (first 16 hex digits) of the behaviour code: every ``.py``, ``.c`` and weights file
    under ``mats_ros/core``, ``planning`` and ``policy``, in path order."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for sub in _BEHAVIOUR_DIRS:
        for path in sorted((root / sub).rglob("*")):
            if path.suffix in (".py", ".c", ".pt", ".npz", ".onnx", ".json", ".yaml") and path.is_file():
                h.update(str(path.relative_to(root)).encode())
                h.update(path.read_bytes())
    return h.hexdigest()[:16]


def map_digest(grid: GridMap) -> str:
    """sha256 (first 16 hex digits) of the map's shape and obstacle cells."""
    obstacles = np.ascontiguousarray(grid.obstacles, dtype=bool)
    return hashlib.sha256(repr(obstacles.shape).encode() + obstacles.tobytes()).hexdigest()[:16]


def episode_header(grid: GridMap, agents: int, seed: int, planner: str, steps: int,
                   planner_config: Optional[dict[str, Any]], obs_radius: int) -> dict[str, Any]:
    """What identifies an episode; a checkpoint resumes only the episode of an equal header.
    Planner options are compared as text (``20`` and ``"20"``, as a CLI passes it, are one)."""
    return {"format": FORMAT, "map": grid.name, "map_digest": map_digest(grid), "agents": int(agents),
            "seed": int(seed), "planner": planner, "steps": int(steps),
            "planner_config": {str(k): str(v) for k, v in sorted((planner_config or {}).items())},
            "obs_radius": int(obs_radius), "code": code_digest()}


class _Pickler(pickle.Pickler):
    def __init__(self, file, grid: GridMap, cost_to_go: CostToGo):
        super().__init__(file, protocol=5)
        self._grid, self._ctg = grid, cost_to_go
        self._caches: dict[int, int] = {}

    def persistent_id(self, obj: Any) -> Optional[tuple]:
        if obj is self._grid:
            return ("grid",)
        if self._ctg is None:
            return None
        if obj is self._ctg:
            return ("cost-to-go",)
        if isinstance(obj, Evaluator):
            return ("evaluator",) + obj.rebuild_args()
        if isinstance(obj, SituationCache):
            return ("situation-cache", self._caches.setdefault(id(obj), len(self._caches)))
        # the run's per-map memos (of the process-wide ones in planning.shared): rebuilt on load
        if isinstance(obj, MapContext) and obj is shared_contexts(self._grid, self._ctg, obj.radius)[0]:
            return ("map-context", obj.radius)
        if isinstance(obj, CongestionPaths) and obj is shared_paths(self._grid, obj.lanes):
            return ("congestion-paths", obj.lanes)
        if isinstance(obj, FeatureContext) and obj is shared_context(self._grid, obj.radius, self._ctg,
                                                                     obj.normalisation):
            return ("features", obj.radius, obj.normalisation)
        return None


# numpy, scipy and builtins names an episode's state pickles to (numpy 1.x and 2.x spellings)
_ALLOWED = {
    "builtins": {"set", "frozenset", "slice", "range", "complex", "bytearray"},
    "collections": {"OrderedDict", "deque", "defaultdict", "Counter"},
    "copyreg": {"_reconstructor"},
    "numpy": {"ndarray", "dtype"},
    "numpy.core.multiarray": {"_reconstruct", "scalar"},
    "numpy._core.multiarray": {"_reconstruct", "scalar"},
    "numpy.core.numeric": {"_frombuffer"},
    "numpy._core.numeric": {"_frombuffer"},
    "numpy.random._pickle": {"__generator_ctor", "__bit_generator_ctor", "__randomstate_ctor"},
    "numpy.random._pcg64": {"PCG64"},
    "numpy.random._generator": {"Generator"},
    "scipy.sparse._csr": {"csr_matrix", "csr_array"},
    "scipy.sparse._csc": {"csc_matrix", "csc_array"},
}
_MATS_ROS_STATE = ("mats_ros.core.", "mats_ros.planning.", "mats_ros.policy.features")


class _Unpickler(pickle.Unpickler):
    def __init__(self, file, grid: GridMap, cost_to_go: CostToGo):
        super().__init__(file)
        self._grid, self._ctg = grid, cost_to_go
        self._evaluators: dict[tuple, Any] = {}
        self._caches: dict[int, Any] = {}

    def find_class(self, module: str, name: str) -> Any:
        if name in _ALLOWED.get(module, ()):
            return super().find_class(module, name)
        if module.startswith(_MATS_ROS_STATE):
            found = super().find_class(module, name)
            if isinstance(found, type):  # classes of state only, never a function to call
                return found
        raise pickle.UnpicklingError(f"checkpoint refers to {module}.{name}, which is not part of an episode's state")

    def persistent_load(self, pid: Any) -> Any:
        kind = pid[0] if isinstance(pid, tuple) and pid else None
        if kind == "grid":
            return self._grid
        if kind == "cost-to-go":
            return self._ctg
        if kind == "evaluator":
            if pid not in self._evaluators:
                self._evaluators[pid] = Evaluator.rebuild(*pid[1:])
            return self._evaluators[pid]
        if kind == "situation-cache":
            return self._caches.setdefault(pid[1], SituationCache())
        if self._ctg is not None and kind == "map-context" and len(pid) == 2 and isinstance(pid[1], int):
            return shared_contexts(self._grid, self._ctg, pid[1])[0]
        if kind == "congestion-paths" and len(pid) == 2 and isinstance(pid[1], float):
            return shared_paths(self._grid, pid[1])
        if self._ctg is not None and kind == "features" and len(pid) == 3 and isinstance(pid[1], int):
            return shared_context(self._grid, pid[1], self._ctg, pid[2])
        raise pickle.UnpicklingError(f"checkpoint names an unknown shared object {pid!r}")


def save_checkpoint(path: Path, header: dict[str, Any], state: Any, grid: GridMap, cost_to_go: CostToGo) -> int:
    """Write ``state`` (any picklable episode state) under ``header`` to ``path`` atomically;
    return the file's size in bytes. ``grid`` and ``cost_to_go`` are saved by name."""
    buf = io.BytesIO()
    _Pickler(buf, grid, cost_to_go).dump(state)
    head = json.dumps(header, sort_keys=True).encode()
    blob = MAGIC + len(head).to_bytes(4, "big") + head + zlib.compress(buf.getvalue(), 1)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(blob)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return len(blob)


def read_header(path: Path) -> tuple[dict[str, Any], bytes]:
    """``(header, compressed state)`` of a checkpoint file; ValueError naming the file when it is
    not one."""
    data = Path(path).read_bytes()
    if not data.startswith(MAGIC) or len(data) < len(MAGIC) + 4:
        raise ValueError(f"{path}: not a mats_ros episode checkpoint")
    n = int.from_bytes(data[len(MAGIC):len(MAGIC) + 4], "big")
    try:
        header = json.loads(data[len(MAGIC) + 4:len(MAGIC) + 4 + n])
    except ValueError as e:
        raise ValueError(f"{path}: unreadable checkpoint header ({e})") from None
    if not isinstance(header, dict):
        raise ValueError(f"{path}: unreadable checkpoint header")
    return header, data[len(MAGIC) + 4 + n:]


def load_checkpoint(path: Path, header: dict[str, Any], grid: GridMap, cost_to_go: CostToGo) -> Any:
    """The state saved in ``path``, for the episode of ``header`` (its grid and cost-to-go are
    the resuming run's). ValueError naming the file and the header fields that differ."""
    saved, body = read_header(path)
    differ = sorted(k for k in set(saved) | set(header) if saved.get(k) != header.get(k))
    if differ:
        detail = "; ".join(f"{k}: checkpoint {saved.get(k)!r}, this run {header.get(k)!r}" for k in differ)
        raise ValueError(f"{path}: checkpoint of another episode or code ({detail}); delete it to start over")
    try:
        raw = zlib.decompress(body)
    except zlib.error as e:
        raise ValueError(f"{path}: damaged checkpoint ({e}); delete it to start over") from None
    return _Unpickler(io.BytesIO(raw), grid, cost_to_go).load()


def checkpoint_status(path: Path) -> dict[str, Any]:
    """What the checkpoint ``path`` holds, without running it: its episode (``map``, ``agents``,
    ``seed``, ``planner``, ``planner_config``, ``steps``), ``resumes`` (this checkout would take it
    up) and, when it does, ``step`` (steps done), ``goals`` (goals reached so far), ``cpu_s`` (CPU
    seconds in the planners so far) and ``wall_s``; otherwise ``reason``. ValueError naming the
    file when it is not a checkpoint."""
    from ..core.maps import load_map

    header, _ = read_header(path)
    out: dict[str, Any] = {k: header.get(k) for k in ("map", "agents", "seed", "planner", "planner_config", "steps")}
    if header.get("code") != code_digest():
        return {**out, "resumes": False, "reason": f"made by other behaviour code (digest {header.get('code')}, "
                                                   f"this checkout {code_digest()})"}
    try:
        grid = load_map(str(header.get("map")))
    except (ValueError, OSError) as e:
        return {**out, "resumes": False, "reason": f"its map does not load here ({e})"}
    if map_digest(grid) != header.get("map_digest"):
        return {**out, "resumes": False, "reason": f"map {grid.name!r} here differs from the checkpoint's"}
    world, _planners, cpu, wall, _trajectory = load_checkpoint(path, header, grid, CostToGo(grid))
    return {**out, "resumes": True, "step": int(world.t), "goals": int(world.total_reached),
            "cpu_s": float(cpu), "wall_s": float(wall)}


def describe_status(status: dict[str, Any]) -> str:
    """One line for a person: ``checkpoint_status``'s fields."""
    options = ";".join(f"{k}={v}" for k, v in (status.get("planner_config") or {}).items())
    what = (f"{status['map']} x{status['agents']} seed {status['seed']} {status['planner']}"
            + (f":{options}" if options else ""))
    if not status["resumes"]:
        return f"{what}: will be refused, {status['reason']}; delete it to start over"
    rate = status["goals"] / status["step"] if status["step"] else 0.0
    return (f"{what}: step {status['step']}/{status['steps']}, {status['goals']} goals (throughput so far "
            f"{rate:.3f}), {status['cpu_s']:.0f} CPU s, {status['wall_s']:.0f} s wall; resumes")
