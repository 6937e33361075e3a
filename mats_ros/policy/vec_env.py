"""Vectorised training world: ``E`` slots x ``N`` learning robots in one process.

Each slot holds one or more :class:`~mats_ros.core.world.LifelongWorld` (so moves, conflicts and
goal draws follow ``mats_ros.core`` exactly) whose robots together are its ``N`` rows, plus what
training needs on top: every robot's ``d_best`` (smallest distance to its current goal since it
was assigned), the CostTracer reward and the features of all ``E * N`` robots in one array. Rows
are slot-major: rows ``e * N .. (e + 1) * N`` are slot ``e``'s robots, world after world. Every
world of a slot starts and ends together (``episode_length`` steps), then the slot is redrawn.

Scenes (:class:`EnvConfig`): ``families`` draws one map per slot sized for ``N`` robots at
``robot_density`` (:mod:`.training_maps`, the shipped recipe). ``scenes`` instead draws the
benchmark's kinds of scene (:data:`SCENE_ROBOTS`): the 33x46 warehouse with 96-192 robots and
17-21 cell ``scatter``/``wallmaze`` maps with 64, at a share of those counts that rises linearly
over the first ``curriculum_ramp`` of the stage from ``curriculum[0]`` to ``curriculum[1]`` (the
density curriculum; the share is
set by the trainer through :attr:`VecEnv.progress`, the fraction of the stage done). A slot is
filled with such worlds until its ``N`` rows are used (no world holds fewer than
:data:`MIN_ROBOTS` or more than its scene's benchmark count). Map and instance seeds are drawn ``>= TRAINING_SEED_MIN`` (10,000), so no
benchmark map or instance (seeds 0-9) is trained on.

Reward (ALGORITHM_FACTS "CostTracer input and reward"): ``+reward`` when a robot's new distance
to its goal is strictly below its ``d_best`` (reaching the goal included); ``d_best`` then
follows. A new goal resets ``d_best`` to the distance to the new goal. Guidance never changes
the reward: it is the far goal's, the task the planner is measured on.

Guidance ``"congestion"`` (the input ``mats-lp-congestion`` gives the network at its IMDP root):
after every step (and when a world starts) each robot adds its own observation
(:meth:`LifelongWorld.observe`) to its :class:`~mats_ros.core.congestion.SeenCounts` (cleared
when its goal changes), re-plans its :class:`~mats_ros.core.congestion.CongestionPaths`
path (entry cost static + ``dynamic_weight`` x seen count) and takes the cell ``lookahead`` along
it as its target (:func:`~mats_ros.core.congestion.subgoal_on_path`). Its cost channel then
points at the target and the centre's progress signal keeps measuring its stagnation toward the
goal: the features get ``d_best' = d_target - (d_goal - d_best)``, exactly the IMDP's guided
situation key (:meth:`mats_ros.planning.imdp.Imdp._guided_keys` at the root, progress
``"subgoal"``; a test holds them equal). A robot whose target is its goal gets ``max(d_best, 1)``
as the IMDP gives it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from collections import OrderedDict

from ..core.congestion import CongestionPaths, SeenCounts, subgoal_on_path
from ..core.distances import CostToGo
from ..core.grid import GridMap
from ..core.instances import InstanceError, make_instance
from ..core.observation import DEFAULT_OBS_RADIUS
from ..core.world import LifelongWorld
from .features import DEFAULT_NORMALISATION, NORMALISATIONS, FeatureContext, features_batch
from .training_maps import FAMILIES, SCENE_ROBOTS, TRAINING_SEED_MIN, sample_map, sample_scene_map

#: What a learning robot's cost channel points at (see the module docstring).
GUIDANCE_CHOICES = ("none", "congestion")
#: The fewest robots a world of a ``scenes`` slot holds.
MIN_ROBOTS = 8
#: How many maps' distance caches, feature contexts and paths a :class:`VecEnv` keeps for reuse
#: (the warehouse is drawn again and again).
MAX_SHARED_MAPS = 4


@dataclass(frozen=True)
class EnvConfig:
    """The training worlds.

    Attributes:
        num_envs: parallel environments ``E`` (paper: 16).
        agents: robots per environment ``N`` (paper: 64-128).
        episode_length: steps before an environment is rebuilt on a fresh map.
        reward: reward for a step to a cell closer than ``d_best`` (paper: 0.1).
        families: map families to draw from (see :mod:`.training_maps`), uniformly.
        robot_density: range of the fraction of free cells holding a robot.
        obs_radius: ``R`` of the features (window ``2R+1``).
        normalisation: the cost channel's normalisation (:data:`.features.NORMALISATIONS`).
        scenes: if not empty, the benchmark-like scenes to draw from uniformly (a subset of
            :data:`.training_maps.SCENE_ROBOTS`: ``warehouse``, ``scatter``, ``wallmaze``)
            instead of ``families``/``robot_density``; ``agents`` is then the rows a slot holds
            (``>= MIN_ROBOTS``), split over as many worlds as needed.
        curriculum: with ``scenes``, ``(start, end)`` share of the scenes' benchmark robot counts
            at the start and the end of the stage (linear in between; ``(1, 1)``: the benchmark's
            counts throughout), each in ``(0, 1]``.
        curriculum_ramp: the fraction of the stage (``(0, 1]``) over which the share rises from
            ``curriculum[0]`` to ``curriculum[1]``; it stays at ``curriculum[1]`` after.
        guidance: ``"none"`` (the cost channel points at the goal) or ``"congestion"`` (at the
            subgoal on the robot's congestion-aware path; the module docstring).
        lookahead: with ``congestion``, how many path cells ahead the target lies (``>= 1``;
            ``mats-lp-congestion``'s default 3).
        dynamic_weight: with ``congestion``, the entry cost of one sighting (``>= 0``).
    """

    num_envs: int = 16
    agents: int = 64
    episode_length: int = 256
    reward: float = 0.1
    families: tuple[str, ...] = FAMILIES
    robot_density: tuple[float, float] = (0.05, 0.12)
    obs_radius: int = DEFAULT_OBS_RADIUS
    normalisation: str = DEFAULT_NORMALISATION
    scenes: tuple[str, ...] = ()
    curriculum: tuple[float, float] = (1.0, 1.0)
    curriculum_ramp: float = 1.0
    guidance: str = "none"
    lookahead: int = 3
    dynamic_weight: float = 1.0

    def __post_init__(self) -> None:
        if self.guidance not in GUIDANCE_CHOICES:
            raise ValueError(f"EnvConfig.guidance must be one of {GUIDANCE_CHOICES}, got {self.guidance!r}")
        if isinstance(self.lookahead, bool) or not isinstance(self.lookahead, int) or self.lookahead < 1:
            raise ValueError(f"EnvConfig.lookahead must be an integer >= 1, got {self.lookahead!r}")
        if not isinstance(self.dynamic_weight, (int, float)) or not self.dynamic_weight >= 0:
            raise ValueError(f"EnvConfig.dynamic_weight must be a number >= 0, got {self.dynamic_weight!r}")
        if any(sc not in SCENE_ROBOTS for sc in self.scenes) or len(set(self.scenes)) != len(self.scenes):
            raise ValueError(f"EnvConfig.scenes must be distinct names of {tuple(SCENE_ROBOTS)}, got {self.scenes!r}")
        if len(self.curriculum) != 2 or not all(0.0 < x <= 1.0 for x in self.curriculum):
            raise ValueError(f"EnvConfig.curriculum must be two shares in (0, 1], got {self.curriculum!r}")
        if not 0.0 < self.curriculum_ramp <= 1.0:
            raise ValueError(f"EnvConfig.curriculum_ramp must be in (0, 1], got {self.curriculum_ramp!r}")
        if self.scenes and self.agents < MIN_ROBOTS:
            raise ValueError(f"EnvConfig.agents must be >= {MIN_ROBOTS} with scenes (a slot's rows), got {self.agents!r}")
        if self.normalisation not in NORMALISATIONS:
            raise ValueError(f"EnvConfig.normalisation must be one of {NORMALISATIONS}, got {self.normalisation!r}")
        for name in ("num_envs", "agents", "episode_length", "obs_radius"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"EnvConfig.{name} must be a positive integer, got {v!r}")
        if not self.families or any(f not in FAMILIES for f in self.families):
            raise ValueError(f"EnvConfig.families must be a non-empty subset of {FAMILIES}, got {self.families!r}")
        lo, hi = self.robot_density
        if not 0.0 < lo <= hi < 1.0:
            raise ValueError(f"EnvConfig.robot_density must be 0 < lo <= hi < 1, got {self.robot_density!r}")
        if self.reward <= 0:
            raise ValueError(f"EnvConfig.reward must be positive, got {self.reward}")


class EnvSlot:
    """One world of a slot: its world, feature context, ``d_best`` per robot, its first row
    (``rows``, in the ``E * N`` order) and, with guidance, each robot's memory and target.

    Attributes (guidance ``"congestion"``; else ``targets`` is the goals and ``feature_d_best``
    is ``d_best``):
        memory: per robot its :class:`~mats_ros.core.congestion.SeenCounts` (the planner's).
        targets: ``int64 [n, 2]`` the cell each robot's cost channel points at.
        feature_d_best: ``int64 [n]`` the ``d_best`` its features get (module docstring).
    """

    def __init__(self, world: LifelongWorld, ctx: FeatureContext, rows: int = 0,
                 paths: CongestionPaths | None = None, lookahead: int = 3, dynamic_weight: float = 1.0):
        self.world = world
        self.ctx = ctx
        self.rows = int(rows)
        self.d_best = ctx.distances(world.positions, world.goals).astype(np.int64)
        self.paths = paths
        self.lookahead = int(lookahead)
        self.dynamic_weight = float(dynamic_weight)
        n = world.num_agents
        self.memory = [SeenCounts(world.grid.shape) for _ in range(n)] if paths is not None else []
        self.targets = world.goals
        self.feature_d_best = self.d_best
        self.guide()

    def __setstate__(self, state: dict) -> None:
        """Unpickle, also a slot of a checkpoint written before guidance existed (no guidance)."""
        self.__dict__.update(state)
        for name, default in (("rows", 0), ("paths", None), ("lookahead", 3), ("dynamic_weight", 1.0),
                              ("memory", [])):
            self.__dict__.setdefault(name, default)
        if "targets" not in self.__dict__:
            self.guide()

    @property
    def grid(self):
        return self.world.grid

    @property
    def num_agents(self) -> int:
        return self.world.num_agents

    @property
    def seen(self) -> np.ndarray:
        """``float64 [n, H, W]`` every robot's sightings per cell since its goal was assigned."""
        return np.stack([m.counts for m in self.memory]) if self.memory else np.zeros((0,) + self.grid.shape)

    def guide(self) -> None:
        """Update memories and targets from the current positions (once per world state)."""
        if self.paths is None:
            self.targets, self.feature_d_best = self.world.goals, self.d_best
            return
        w = self.world
        pos, goals = w.positions, w.goals
        targets = np.empty_like(pos)
        for i, (memory, o) in enumerate(zip(self.memory, w.observe())):
            counts = memory.update(o)
            path = self.paths.path(o.position, o.goal, counts, self.dynamic_weight)
            targets[i] = subgoal_on_path(path, o.goal, self.lookahead)
        guided = (targets != goals).any(axis=1)
        d_goal = self.ctx.distances(pos, goals).astype(np.int64)
        d_target = self.ctx.distances(pos, targets).astype(np.int64)
        self.targets = targets
        self.feature_d_best = np.where(guided, d_target - (d_goal - self.d_best), np.maximum(self.d_best, 1))


class VecEnv:
    """``E`` slots stepped together. ``rng`` draws maps and instance seeds.

    ``progress``: the fraction of the stage done (``0..1``), which sets the robot counts of
    newly drawn ``scenes`` worlds; the trainer sets it before every rollout.
    """

    def __init__(self, config: EnvConfig, rng: np.random.Generator):
        self.config = config
        self.rng = rng
        self.progress = 0.0
        self._maps: "OrderedDict[str, tuple[GridMap, CostToGo, FeatureContext, CongestionPaths | None]]" = OrderedDict()
        self.slots: list[list[EnvSlot]] = [self._new_slot(e) for e in range(config.num_envs)]
        self.goals_reached = 0  # over the whole life of the VecEnv
        self.steps_done = 0

    def __setstate__(self, state: dict) -> None:
        """Unpickle, also a checkpoint written before slots (one world per slot in ``envs``)."""
        if "slots" not in state:
            state = dict(state)
            state["slots"] = [[env] for env in state.pop("envs")]
            for e, slot in enumerate(state["slots"]):
                slot[0].rows = e * state["config"].agents
            state.setdefault("progress", 0.0)
            state.setdefault("_maps", OrderedDict())
        self.__dict__.update(state)

    @property
    def envs(self) -> list[EnvSlot]:
        """Every world, in row order (one per slot with ``families``)."""
        return [w for slot in self.slots for w in slot]

    @property
    def num_rows(self) -> int:
        return self.config.num_envs * self.config.agents

    def robot_share(self) -> float:
        """The share of the scenes' benchmark robot counts worlds drawn now get."""
        lo, hi = self.config.curriculum
        return lo + (hi - lo) * min(1.0, max(0.0, float(self.progress)) / self.config.curriculum_ramp)

    def _shared(self, grid: GridMap) -> tuple[GridMap, CostToGo, FeatureContext, CongestionPaths | None]:
        cfg = self.config
        key = grid.fingerprint()
        got = self._maps.get(key)
        if got is None:
            ctg = CostToGo(grid)
            ctx = FeatureContext(grid, cfg.obs_radius, ctg, all_goals=True, normalisation=cfg.normalisation)
            paths = CongestionPaths(grid) if cfg.guidance == "congestion" else None
            got = self._maps[key] = (grid, ctg, ctx, paths)
            while len(self._maps) > MAX_SHARED_MAPS:
                self._maps.popitem(last=False)
        else:
            self._maps.move_to_end(key)
        return got

    def _world(self, grid: GridMap, robots: int, rows: int) -> EnvSlot | None:
        cfg = self.config
        grid, ctg, ctx, paths = self._shared(grid)
        # scenes reuse the evaluation's maps (the warehouse): their instance seeds stay clear of its
        # 0-9; the families' draw is the shipped recipe's, unchanged (its runs reproduce bit for bit)
        seed = int(self.rng.integers(TRAINING_SEED_MIN, 2**31 - 1)) if cfg.scenes else int(self.rng.integers(2**31 - 1))
        try:
            inst = make_instance(grid, robots, seed,
                                 obs_radius=cfg.obs_radius, cost_to_go=ctg)
        except InstanceError:
            return None
        world = LifelongWorld(inst, cfg.episode_length, cfg.obs_radius, ctg)
        return EnvSlot(world, ctx, rows, paths, cfg.lookahead, cfg.dynamic_weight)

    def _new_slot(self, e: int) -> list[EnvSlot]:
        cfg = self.config
        first = e * cfg.agents
        if not cfg.scenes:
            while True:
                family = cfg.families[int(self.rng.integers(len(cfg.families)))]
                density = float(self.rng.uniform(*cfg.robot_density))
                got = self._world(sample_map(family, cfg.agents, density, self.rng), cfg.agents, first)
                if got is not None:
                    return [got]
        worlds: list[EnvSlot] = []
        left = cfg.agents
        share = self.robot_share()
        while left > 0:
            scene = cfg.scenes[int(self.rng.integers(len(cfg.scenes)))]
            lo, hi = SCENE_ROBOTS[scene]
            robots = max(MIN_ROBOTS, round(share * int(self.rng.integers(lo, hi + 1))))
            robots = min(robots, left)
            if 0 < left - robots < MIN_ROBOTS:  # no world under MIN_ROBOTS
                robots = left if left <= hi else left - MIN_ROBOTS
            got = self._world(sample_scene_map(scene, self.rng), robots, first + cfg.agents - left)
            if got is not None:
                worlds.append(got)
                left -= robots
        return worlds

    def features(self, out: np.ndarray | None = None) -> np.ndarray:
        """``float32 [E*N, 2, m, m]`` features of every robot (slot-major rows); with guidance
        the cost channel points at each robot's target (module docstring)."""
        m = 2 * self.config.obs_radius + 1
        if out is None:
            out = np.empty((self.num_rows, 2, m, m), dtype=np.float32)
        for env in self.envs:
            w = env.world
            n = w.num_agents
            occ = np.zeros((1,) + env.grid.shape, dtype=bool)
            occ[0, w.positions[:, 0], w.positions[:, 1]] = True
            features_batch(env.ctx, w.positions, env.targets, env.feature_d_best, occ, np.zeros(n, dtype=np.int64),
                           out=out[env.rows:env.rows + n])
        return out

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply ``actions int [E*N]``.

        Returns ``(reward float32 [E*N], done bool [E*N], reached bool [E*N])``; ``done`` marks
        the last step of an episode (that slot has been redrawn already).
        """
        cfg = self.config
        actions = np.asarray(actions, dtype=np.int64).reshape(-1)
        if actions.shape != (self.num_rows,):
            raise ValueError(f"expected {self.num_rows} actions, got shape {actions.shape}")
        reward = np.zeros(self.num_rows, dtype=np.float32)
        done = np.zeros(self.num_rows, dtype=bool)
        reached = np.zeros(self.num_rows, dtype=bool)
        for e, slot in enumerate(self.slots):
            for env in slot:
                w = env.world
                rows = slice(env.rows, env.rows + w.num_agents)
                old_goals = w.goals.copy()
                res = w.step(actions[rows])
                d_old_goal = env.ctx.distances(w.positions, old_goals)
                closer = d_old_goal < env.d_best
                reward[rows][closer] = cfg.reward
                env.d_best = np.minimum(env.d_best, d_old_goal)
                reached[rows] = res.reached
                if res.reached.any():
                    idx = np.flatnonzero(res.reached)
                    env.d_best[idx] = env.ctx.distances(w.positions[idx], w.goals[idx])
                self.goals_reached += int(res.reached.sum())
                if not w.done:
                    env.guide()
            if slot[0].world.done:
                done[e * cfg.agents:(e + 1) * cfg.agents] = True
                self.slots[e] = self._new_slot(e)
        self.steps_done += 1
        return reward, done, reached

    def expert_targets(self, rng: np.random.Generator, expert_config) -> np.ndarray:
        """``float32 [E*N, 5]`` the local expert's action distribution of every robot, toward
        the cell its cost channel points at (:func:`.expert.expert_probs`)."""
        from .expert import expert_probs

        out = np.empty((self.num_rows, 5), dtype=np.float32)
        for env in self.envs:
            w = env.world
            out[env.rows:env.rows + w.num_agents] = expert_probs(env.ctx, w.positions, env.targets, rng, expert_config)
        return out

    def state(self, e: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(positions [N, 2], goals [N, 2], d_best [N])`` of world ``e`` (in row order)."""
        env = self.envs[e]
        return env.world.positions, env.world.goals, env.d_best
