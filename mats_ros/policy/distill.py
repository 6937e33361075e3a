"""Distillation: train a CostTracer's policy toward the moves its search made (expert iteration).

Input: search-target files of :mod:`mats_ros.eval.search_targets` (``features`` float16
``[N, 2, m, m]``, ``visits`` float32 ``[N, 5]``, ``action`` int8 ``[N]``) and the weights the
search ran with. The policy head (and the shared trunk) learns the target

    target = hard * onehot(action) + (1 - hard) * visits / sum(visits)          [N, 5]

by cross-entropy, while the value head is held to the starting network's values on the same
features (mean squared error, weight ``value_coef``): the search's leaf values keep their meaning,
only the priors and the other robots' modelled moves change. One sample in ``holdout`` (by a
seeded permutation) is kept out of training; its cross-entropy and agreement with the search's
move are logged every epoch, and the weights of the epoch with the lowest held-out loss are kept.

torch is imported inside :func:`distill`, so building the ``mats-ros`` parser (which reads
:class:`DistillConfig`) does not load it.
"""

from __future__ import annotations

import copy
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from ..core.actions import NUM_ACTIONS


@dataclass(frozen=True)
class DistillConfig:
    """Options of :func:`distill` (see the module docstring)."""

    epochs: int = 8
    batch_size: int = 512
    lr: float = 3e-4
    hard: float = 1.0
    value_coef: float = 1.0
    holdout: float = 0.1
    seed: int = 0
    threads: int = 1  # torch threads; with 1 a run is deterministic on one machine

    def __post_init__(self) -> None:
        if not 0.0 <= self.hard <= 1.0:
            raise ValueError(f"hard must be in [0, 1], got {self.hard!r}")
        if not 0.0 < self.holdout < 1.0:
            raise ValueError(f"holdout must be in (0, 1), got {self.holdout!r}")
        if self.epochs < 1 or self.batch_size < 1 or self.threads < 1 or not self.lr > 0:
            raise ValueError("epochs, batch_size and threads must be >= 1 and lr > 0")


def load_targets(paths: Sequence[str | Path]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(features float32 [N, 2, m, m], visit shares float32 [N, 5], action int64 [N])``,
    concatenated over the search-target files ``paths``."""
    feats, visits, actions = [], [], []
    for p in paths:
        with np.load(p, allow_pickle=False) as d:
            for k in ("features", "visits", "action"):
                if k not in d.files:
                    raise ValueError(f"{p}: not a search-target file (no {k!r} entry)")
            feats.append(d["features"])
            visits.append(d["visits"])
            actions.append(d["action"])
    f = np.concatenate(feats).astype(np.float32)
    v = np.concatenate(visits).astype(np.float32)
    a = np.concatenate(actions).astype(np.int64)
    total = v.sum(axis=1, keepdims=True)
    probs = np.where(total > 0, v / np.maximum(total, 1e-9), 1.0 / NUM_ACTIONS)
    return f, probs, a


def distill(base: str | Path, data: Sequence[str | Path], out: str | Path, config: DistillConfig = DistillConfig(),
            log: Optional[Callable[[dict], None]] = None) -> dict:
    """Train from the ``.pt`` weights ``base`` on the search targets ``data``; writes ``out``
    (a ``.pt`` with the base's normalisation and a ``distill`` record). Returns the record."""
    import torch

    from .evaluator import load_normalisation
    from .train import load_network, save_weights

    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    features, visit_probs, action = load_targets(data)
    net = load_network(base)
    n = len(features)
    x = torch.from_numpy(features)
    with torch.no_grad():
        old_logits, old_values = [], []
        for lo in range(0, n, 4096):
            lg, vv = net(x[lo:lo + 4096])
            old_logits.append(lg)
            old_values.append(vv)
        old_logits, old_values = torch.cat(old_logits), torch.cat(old_values)
    target = config.hard * np.eye(NUM_ACTIONS, dtype=np.float32)[action] + (1.0 - config.hard) * visit_probs
    target = torch.from_numpy(target.astype(np.float32))
    act = torch.from_numpy(action)
    perm = np.random.default_rng(config.seed).permutation(n)
    n_hold = max(1, int(round(config.holdout * n)))
    hold, train = torch.from_numpy(perm[:n_hold]), torch.from_numpy(perm[n_hold:])

    def held_out(model) -> dict:
        model.eval()
        with torch.no_grad():
            lg, vv = model(x[hold])
            ce = -(target[hold] * torch.log_softmax(lg, 1)).sum(1).mean().item()
            agree = (lg.argmax(1) == act[hold]).float().mean().item()
            vmse = ((vv - old_values[hold]) ** 2).mean().item()
        model.train()
        return {"heldout_ce": ce, "heldout_agree": agree, "heldout_value_mse": vmse}

    record = {"base": str(base), "data": [str(p) for p in data], "samples": n, "config": asdict(config),
              "epochs": []}
    first = held_out(net)
    first["epoch"] = 0
    record["epochs"].append(first)
    if log:
        log(first)
    best, best_state = first["heldout_ce"], copy.deepcopy(net.state_dict())
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    gen = torch.Generator().manual_seed(config.seed)
    net.train()
    for epoch in range(1, config.epochs + 1):
        order = train[torch.randperm(len(train), generator=gen)]
        total = 0.0
        for lo in range(0, len(order), config.batch_size):
            idx = order[lo:lo + config.batch_size]
            lg, vv = net(x[idx])
            loss = -(target[idx] * torch.log_softmax(lg, 1)).sum(1).mean() \
                + config.value_coef * ((vv - old_values[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        row = {"epoch": epoch, "train_loss": total / len(order), **held_out(net)}
        record["epochs"].append(row)
        if log:
            log(row)
        if row["heldout_ce"] < best:
            best, best_state = row["heldout_ce"], copy.deepcopy(net.state_dict())
    net.load_state_dict(best_state)
    record["kept_epoch"] = min(record["epochs"], key=lambda r: r["heldout_ce"])["epoch"]
    extra = {"distill": json.dumps(record), "normalisation": load_normalisation(base)}
    save_weights(net, Path(out), extra)
    return record
