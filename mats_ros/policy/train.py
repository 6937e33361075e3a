"""Training the CostTracer: optional behaviour cloning of the local expert, then PPO.

Steps are *agent-steps* (one robot's transition): one vectorised step of ``E`` environments with
``N`` robots counts ``E * N``. A run writes into ``out_dir``:

- ``checkpoint.pt``: network + optimiser + counters + generator state + the training worlds
  (every ``checkpoint_minutes`` and at the end); ``--resume`` continues from it, and a resumed
  run is bit-identical to an uninterrupted one (one torch thread). Checkpoints without the
  worlds (``env`` key; e.g. the shipped ``costtracer.pt``) resume on fresh maps drawn from the
  restored generator;
- ``weights.pt``: the network alone (``{"config": NetworkConfig dict, "state_dict": ...}``), and a
  copy per checkpoint in ``snapshots/weights_<steps>.pt`` (plus ``weights_bc_end.pt`` when cloning ends);
- ``log.csv``: one row per update (see :data:`LOG_FIELDS`); a resumed run first drops the rows
  written after its checkpoint (they describe updates the checkpoint does not hold);
- ``config.json``: the :class:`TrainConfig` used.

Granularity: one update is ``rollout x num_envs x agents`` agent-steps
(:attr:`TrainConfig.update_steps`, 8 x 16 x 64 = 8,192 in the paper's setting); a run stops at
the first whole update at or past ``total_steps`` (``mats-ros train --steps`` only accepts
whole numbers of updates, see :mod:`.train_cli`), and cloning runs while ``steps < bc_steps``.
Multi-stage runs (the shipped weights' recipe) are :mod:`.recipe`.
"""

from __future__ import annotations

import csv
import io
import json
import os
import pickle
import threading
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..core.congestion import CongestionPaths
from ..core.distances import CostToGo
from .expert import ExpertConfig
from .features import FeatureContext
from .network import CostTracerNet, NetworkConfig, check_window_fits
from .ppo import gae, imitation_loss, ppo_loss
from .vec_env import EnvConfig, VecEnv

LOG_FIELDS = ("update", "steps", "wall_s", "phase", "lr", "expert_share", "losses/policy", "losses/value",
              "losses/bc", "losses/bc_argmax_agree", "losses/clipfrac", "losses/approx_kl", "entropy",
              "charts/reward", "charts/throughput", "perf/steps_per_s")


@dataclass(frozen=True)
class TrainConfig:
    """One training run. Defaults are the paper's PPO hyper-parameters (ALGORITHM_FACTS).

    Attributes:
        seed: seeds the map/instance generator, the sampling and torch's initialisation.
        total_steps: agent-steps to train (paper: 75M).
        max_minutes: wall-time budget; the run stops (with a checkpoint) when it is spent. 0 = none.
        gamma: discount (0.96). gae_lambda: GAE lambda (0.95). lr: Adam learning rate (1.3e-4).
        clip: PPO ratio clip (0.2). epochs: passes over each rollout (1).
        batch_size: samples per gradient step (2048). rollout: vectorised steps per update.
        entropy_coef: entropy bonus (0.0688). value_coef: value-loss weight. max_grad_norm: clip.
        bc_steps: agent-steps of behaviour cloning before PPO (0 = pure PPO as in the paper).
        bc_lr: learning rate while cloning (0 = ``lr``).
        bc_expert_share: (start, end) share of environments driven by the expert during cloning,
            decreasing linearly (the rest follow the student, DAgger style; labels always expert).
        checkpoint_minutes: minutes between checkpoints.
        init_weights: a ``.pt`` file to start the network from (fine-tuning); "" = fresh init.
        env, network, expert: the worlds, the network size and the cloned expert.
    """

    seed: int = 0
    total_steps: int = 75_000_000
    max_minutes: float = 0.0
    gamma: float = 0.96
    gae_lambda: float = 0.95
    lr: float = 1.3e-4
    clip: float = 0.2
    epochs: int = 1
    batch_size: int = 2048
    rollout: int = 8
    entropy_coef: float = 0.0688
    value_coef: float = 0.5
    max_grad_norm: float = 4.0
    bc_steps: int = 0
    bc_lr: float = 0.0
    bc_expert_share: tuple[float, float] = (1.0, 0.3)
    checkpoint_minutes: float = 5.0
    init_weights: str = ""
    env: EnvConfig = field(default_factory=EnvConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)

    def __post_init__(self) -> None:
        positive = ("total_steps", "epochs", "batch_size", "rollout")
        for name in positive:
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"TrainConfig.{name} must be a positive integer, got {v!r}")
        for name in ("gamma", "gae_lambda"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"TrainConfig.{name} must be in [0, 1], got {v!r}")
        for name in ("lr", "clip", "checkpoint_minutes"):
            if getattr(self, name) <= 0:
                raise ValueError(f"TrainConfig.{name} must be positive, got {getattr(self, name)!r}")
        for name in ("entropy_coef", "value_coef", "max_grad_norm", "max_minutes", "bc_steps", "bc_lr"):
            if getattr(self, name) < 0:
                raise ValueError(f"TrainConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        lo_hi = self.bc_expert_share
        if len(lo_hi) != 2 or not all(0.0 <= x <= 1.0 for x in lo_hi):
            raise ValueError(f"TrainConfig.bc_expert_share must be two numbers in [0, 1], got {lo_hi!r}")
        check_window_fits(self.network.window, self.env.obs_radius, "TrainConfig")

    @property
    def update_steps(self) -> int:
        """Agent-steps of one update: ``rollout x num_envs x agents``."""
        return self.rollout * self.env.num_envs * self.env.agents

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        """Build from a (partial) dict, e.g. a JSON/YAML ``--config`` file; unknown keys are errors."""
        subs = {"env": EnvConfig, "network": NetworkConfig, "expert": ExpertConfig}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown TrainConfig field(s): {', '.join(unknown)}")
        kwargs: dict[str, Any] = {}
        for k, v in d.items():
            if k in subs:
                sub_known = {f.name for f in fields(subs[k])}
                bad = sorted(set(v) - sub_known)
                if bad:
                    raise ValueError(f"unknown TrainConfig.{k} field(s): {', '.join(bad)}")
                v = {kk: tuple(vv) if isinstance(vv, list) else vv for kk, vv in v.items()}
                kwargs[k] = subs[k](**v)
            elif isinstance(v, list):
                kwargs[k] = tuple(v)
            else:
                kwargs[k] = v
        return cls(**kwargs)


_STOP = threading.Event()


def request_stop() -> None:
    """Ask running trainers to stop after the update in progress (with a checkpoint that an
    uninterrupted run would also have passed through). Set from a signal handler."""
    _STOP.set()


def stop_requested() -> bool:
    return _STOP.is_set()


def clear_stop() -> None:
    _STOP.clear()


def save_weights(net: CostTracerNet, path: Path, extra: dict[str, Any] | None = None) -> None:
    """The network alone: ``{"config": NetworkConfig dict, "state_dict": ..., **extra}``."""
    tmp = Path(str(path) + ".tmp")
    torch.save({"config": net.config.to_dict(), "state_dict": net.state_dict(), **(extra or {})}, tmp)
    os.replace(tmp, path)


def load_network(path: str | Path) -> CostTracerNet:
    """A :class:`CostTracerNet` from ``weights.pt`` or ``checkpoint.pt``."""
    blob = torch.load(path, map_location="cpu", weights_only=False)
    net = CostTracerNet(NetworkConfig(**blob["config"]))
    net.load_state_dict(blob["state_dict"])
    net.eval()
    return net


class _WorldPickler(pickle.Pickler):
    """Pickles a :class:`VecEnv` without what its maps determine: cost-to-go fields and feature
    contexts (and guided training's congestion paths) become references rebuilt on load (a few MB of caches per world otherwise, ~0.5 MB
    left for 16 worlds), and the generator it shares with the trainer becomes the trainer's."""

    def __init__(self, file: io.BytesIO, rng: np.random.Generator):
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self._rng = rng

    def persistent_id(self, obj: Any) -> Any:
        if obj is self._rng:
            return ("rng",)
        if isinstance(obj, CostToGo):
            return ("cost_to_go", obj.grid, obj.cache_size)
        if isinstance(obj, FeatureContext):
            return ("features", obj.grid, obj.radius, obj.cost_to_go, obj.normalisation)
        if isinstance(obj, CongestionPaths):
            return ("paths", obj.grid, obj.cache_size)
        return None


class _WorldUnpickler(pickle.Unpickler):
    def __init__(self, file: io.BytesIO, rng: np.random.Generator):
        super().__init__(file)
        self._rng = rng
        self._built: dict[tuple, Any] = {}  # one object per (kind, map), as before pickling

    def persistent_load(self, pid: Any) -> Any:
        kind = pid[0]
        if kind == "rng":
            return self._rng
        key = (kind, id(pid[1]))
        if key not in self._built:
            if kind == "cost_to_go":
                self._built[key] = CostToGo(pid[1], cache_size=pid[2])
            elif kind == "features":
                _, grid, radius, ctg, normalisation = pid
                self._built[key] = FeatureContext(grid, radius, ctg, all_goals=True, normalisation=normalisation)
            elif kind == "paths":
                self._built[key] = CongestionPaths(pid[1], cache_size=pid[2])
            else:
                raise pickle.UnpicklingError(f"unknown reference {kind!r} in the checkpoint's worlds")
        return self._built[key]


def dump_worlds(env: VecEnv, rng: np.random.Generator) -> bytes:
    buf = io.BytesIO()
    _WorldPickler(buf, rng).dump(env)
    return buf.getvalue()


def load_worlds(data: bytes, rng: np.random.Generator) -> VecEnv:
    return _WorldUnpickler(io.BytesIO(data), rng).load()


class Trainer:
    """Runs one training configuration into ``out_dir`` (see the module docstring).

    ``reporter``: called as ``reporter.update(trainer, row)`` after every update and
    ``reporter.close(trainer)`` when the run stops (e.g. :class:`.train_progress.ProgressLine`);
    ``progress=True`` without one prints a :class:`~.train_progress.ProgressLine` on stderr.
    After :meth:`run`, ``stopped_by`` is ``"steps"``, ``"wall budget"`` or ``"interrupted"``.
    """

    def __init__(self, config: TrainConfig, out_dir: str | Path, resume: bool = False,
                 progress: bool = True, reporter: Any = None):
        self.config = config
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        if reporter is None and progress:
            from .train_progress import ProgressLine

            reporter = ProgressLine()
        self.reporter = reporter
        self.stopped_by = ""
        torch.manual_seed(config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.net = CostTracerNet(config.network)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=config.lr, eps=1e-6)
        self.steps = 0
        self.updates = 0
        self.wall = 0.0  # training seconds over all sessions
        self.env: VecEnv | None = None
        ckpt = self.out / "checkpoint.pt"
        if config.init_weights and not resume:
            init = load_network(config.init_weights)
            if init.config != config.network:
                raise ValueError(f"TrainConfig.init_weights {config.init_weights} holds network {init.config}, "
                                 f"config asks for {config.network}")
            self.net.load_state_dict(init.state_dict())
        if resume:
            if not ckpt.exists():
                raise FileNotFoundError(f"--resume: no checkpoint at {ckpt}")
            self._load(ckpt)
        (self.out / "config.json").write_text(json.dumps(config.to_dict(), indent=2))
        if self.env is None:
            self.env = VecEnv(config.env, self.rng)

    # ------------------------------------------------------------------ checkpoints

    def _load(self, path: Path) -> None:
        blob = torch.load(path, map_location="cpu", weights_only=False)
        if blob["config"] != self.config.network.to_dict():
            raise ValueError(f"checkpoint {path} holds network {blob['config']}, config asks for "
                             f"{self.config.network.to_dict()}")
        self.net.load_state_dict(blob["state_dict"])
        self.opt.load_state_dict(blob["optimizer"])
        self.steps, self.updates, self.wall = blob["steps"], blob["updates"], blob["wall"]
        self.rng.bit_generator.state = blob["rng"]
        torch.set_rng_state(blob["torch_rng"])
        if blob.get("env") is not None:
            env = load_worlds(blob["env"], self.rng)
            if env.config == self.config.env:  # else: new worlds for the new settings
                self.env = env

    def save_checkpoint(self) -> None:
        meta = {"steps": self.steps, "seed": self.config.seed, "normalisation": self.config.env.normalisation}
        extra = {**meta, "optimizer": self.opt.state_dict(), "updates": self.updates,
                 "wall": self.wall, "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                 "train_config": self.config.to_dict(), "env": dump_worlds(self.env, self.rng)}
        save_weights(self.net, self.out / "checkpoint.pt", extra)
        save_weights(self.net, self.out / "weights.pt", meta)
        snapshots = self.out / "snapshots"
        snapshots.mkdir(exist_ok=True)
        save_weights(self.net, snapshots / f"weights_{self.steps:010d}.pt", meta)

    # ------------------------------------------------------------------ loop

    def _expert_share(self) -> float:
        lo, hi = self.config.bc_expert_share
        frac = min(1.0, self.steps / max(1, self.config.bc_steps))
        return lo + (hi - lo) * frac

    def _rollout(self, imitation: bool) -> dict[str, np.ndarray]:
        cfg = self.config
        env = self.env
        t_len, b, n = cfg.rollout, env.num_rows, cfg.env.agents
        m = 2 * cfg.env.obs_radius + 1
        obs = np.empty((t_len, b, 2, m, m), dtype=np.float32)
        acts = np.empty((t_len, b), dtype=np.int64)
        logp = np.empty((t_len, b), dtype=np.float32)
        vals = np.empty((t_len, b), dtype=np.float32)
        rews = np.empty((t_len, b), dtype=np.float32)
        dones = np.empty((t_len, b), dtype=bool)
        targets = np.zeros((t_len, b, 5), dtype=np.float32) if imitation else None
        goals0 = env.goals_reached
        env.progress = self.steps / cfg.total_steps  # the density curriculum's position
        share = self._expert_share() if imitation else 0.0
        for t in range(t_len):
            env.features(out=obs[t])
            with torch.inference_mode():
                logits, v = self.net(torch.from_numpy(obs[t]))
                probs = torch.softmax(logits, -1).numpy().astype(np.float64)
            probs /= probs.sum(1, keepdims=True)
            u = self.rng.random((b, 1))
            a = (u > np.cumsum(probs, 1)).sum(1).clip(0, 4)
            if imitation:
                targets[t] = env.expert_targets(self.rng, cfg.expert)
                driven = np.repeat(self.rng.random(cfg.env.num_envs) < share, n)
                tp = targets[t].astype(np.float64)
                ea = (self.rng.random((b, 1)) > np.cumsum(tp, 1)).sum(1).clip(0, 4)
                a = np.where(driven, ea, a)
            acts[t] = a
            logp[t] = np.log(np.maximum(probs[np.arange(b), a], 1e-12))
            vals[t] = v.numpy()
            rews[t], dones[t], _ = env.step(a)
        env_feats = env.features()
        with torch.inference_mode():
            _, last_v = self.net(torch.from_numpy(env_feats))
        adv, ret = gae(rews, vals, dones, last_v.numpy(), cfg.gamma, cfg.gae_lambda)
        out = {"obs": obs.reshape(t_len * b, 2, m, m), "acts": acts.ravel(), "logp": logp.ravel(),
               "adv": adv.ravel(), "ret": ret.ravel(), "reward": float(rews.mean()),
               "goals": env.goals_reached - goals0, "share": share}
        if imitation:
            out["targets"] = targets.reshape(t_len * b, 5)
        return out

    def _update(self, batch: dict[str, np.ndarray], imitation: bool) -> dict[str, float]:
        cfg = self.config
        total = len(batch["acts"])
        stats: dict[str, list[float]] = {}
        for _ in range(cfg.epochs):
            order = self.rng.permutation(total)
            for lo in range(0, total, cfg.batch_size):
                idx = order[lo:lo + cfg.batch_size]
                x = torch.from_numpy(batch["obs"][idx])
                logits, values = self.net(x)
                ret = torch.from_numpy(batch["ret"][idx])
                if imitation:
                    loss, s = imitation_loss(logits, values, torch.from_numpy(batch["targets"][idx]), ret,
                                             cfg.value_coef)
                else:
                    loss, s = ppo_loss(logits, values, torch.from_numpy(batch["acts"][idx]),
                                       torch.from_numpy(batch["logp"][idx]), torch.from_numpy(batch["adv"][idx]),
                                       ret, cfg.clip, cfg.value_coef, cfg.entropy_coef)
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.net.parameters(), cfg.max_grad_norm)
                self.opt.step()
                for k, v in s.items():
                    stats.setdefault(k, []).append(v)
        out = {k: float(np.mean(v)) for k, v in stats.items()}
        if not all(np.isfinite(v) for v in out.values()):
            raise FloatingPointError(f"non-finite training statistics at update {self.updates}: {out}")
        return out

    def run(self) -> dict[str, Any]:
        """Train until ``total_steps`` or the wall budget; returns the last log row."""
        cfg = self.config
        log_path = self.out / "log.csv"
        new_log = not log_path.exists() or self.steps == 0
        if not new_log:
            self._drop_log_rows_after_checkpoint(log_path)
        log_file = open(log_path, "w" if new_log else "a", newline="")
        writer = csv.DictWriter(log_file, fieldnames=LOG_FIELDS, extrasaction="ignore")
        if new_log:
            writer.writeheader()
        session0 = time.perf_counter()
        wall0 = self.wall
        last_ckpt = session0
        row: dict[str, Any] = {}
        try:
            while self.steps < cfg.total_steps:
                if cfg.max_minutes and self.wall >= 60.0 * cfg.max_minutes:
                    break
                if _STOP.is_set():
                    break
                t0 = time.perf_counter()
                imitation = self.steps < cfg.bc_steps
                lr = cfg.bc_lr if imitation and cfg.bc_lr > 0 else cfg.lr
                for group in self.opt.param_groups:
                    group["lr"] = lr
                batch = self._rollout(imitation)
                stats = self._update(batch, imitation)
                n_new = len(batch["acts"])
                self.steps += n_new
                if imitation and self.steps >= cfg.bc_steps:
                    save_weights(self.net, self.out / "weights_bc_end.pt",
                                 {"steps": self.steps, "seed": cfg.seed, "normalisation": cfg.env.normalisation})
                self.updates += 1
                dt = time.perf_counter() - t0
                self.wall = wall0 + (time.perf_counter() - session0)
                row = {"update": self.updates, "steps": self.steps, "wall_s": round(self.wall, 1),
                       "phase": "bc" if imitation else "ppo", "lr": lr,
                       "expert_share": round(batch["share"], 3),
                       "charts/reward": batch["reward"],
                       "charts/throughput": batch["goals"] / (cfg.rollout * cfg.env.num_envs),
                       "perf/steps_per_s": n_new / dt, **stats}
                writer.writerow(row)
                log_file.flush()
                if self.reporter is not None:
                    self.reporter.update(self, row)
                if time.perf_counter() - last_ckpt >= 60.0 * cfg.checkpoint_minutes:
                    self.save_checkpoint()
                    last_ckpt = time.perf_counter()
        finally:
            self.wall = wall0 + (time.perf_counter() - session0)
            self.save_checkpoint()
            log_file.close()
            if self.steps >= cfg.total_steps:
                self.stopped_by = "steps"
            elif cfg.max_minutes and self.wall >= 60.0 * cfg.max_minutes:
                self.stopped_by = "wall budget"
            else:
                self.stopped_by = "interrupted"
            if self.reporter is not None:
                self.reporter.close(self)
        return row

    def _drop_log_rows_after_checkpoint(self, log_path: Path) -> None:
        """Keep the log rows up to the checkpoint's step count (a kill between two checkpoints
        leaves rows of updates that the resumed run repeats)."""
        with open(log_path, newline="") as f:
            rows = list(csv.DictReader(f))
        kept = [r for r in rows if r.get("steps", "").isdigit() and int(r["steps"]) <= self.steps]
        if len(kept) == len(rows):
            return
        tmp = log_path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=LOG_FIELDS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(kept)
        os.replace(tmp, log_path)


def override(config: TrainConfig, **changes: Any) -> TrainConfig:
    """``dataclasses.replace`` that skips ``None`` values (CLI flags left unset)."""
    return replace(config, **{k: v for k, v in changes.items() if v is not None})
