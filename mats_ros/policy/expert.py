"""A hand-written local expert to bootstrap the policy by imitation (behaviour cloning).

It sees what the CostTracer features show: the distances of its four neighbours to its goal and
which neighbour cells hold robots. Per robot it scores every action

    score(a) = (d(next) - d(here))                     (-1 forward, 0 sideways/wait, +1 back)
             + occupied_penalty * [next cell holds a robot]
             + wait_penalty * [a == wait]
             + noise * U(0, 1)

(blocked moves excluded) and takes the lowest score. With ``occupied_penalty`` below 1 it still
pushes toward an occupied cell on its shortest path (soft collisions: it moves if the occupant
leaves), and the noise breaks head-on deadlocks by letting one side step aside sometimes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.actions import MOVES
from ..core.distances import UNREACHABLE
from .features import FeatureContext


@dataclass(frozen=True)
class ExpertConfig:
    """Weights of the expert's action score (see the module docstring)."""

    occupied_penalty: float = 2.0
    wait_penalty: float = 2.0
    noise: float = 3.0

    def __post_init__(self) -> None:
        for name in ("occupied_penalty", "noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"ExpertConfig.{name} must be >= 0, got {getattr(self, name)}")


def expert_scores(ctx: FeatureContext, positions: np.ndarray, goals: np.ndarray,
                  occupied: np.ndarray, config: ExpertConfig) -> np.ndarray:
    """``float64 [N, 5]`` noise-free scores; ``inf`` for moves into obstacles / off the map.

    ``positions``/``goals``: ``int [N, 2]``; ``occupied``: ``bool [H, W]`` robot cells.
    """
    r = ctx.radius
    slots = ctx.slots(np.asarray(goals, dtype=np.int64))
    rows = positions[:, 0, None] + MOVES[None, :, 0] + r  # padded [N, 5]
    cols = positions[:, 1, None] + MOVES[None, :, 1] + r
    d = ctx._bank[slots[:, None], rows, cols].astype(np.float64)
    here = d[:, :1]
    score = d - here
    score[d >= UNREACHABLE] = np.inf
    h, w = ctx.grid.shape
    occ_padded = np.zeros(ctx.shape_padded, dtype=bool)
    occ_padded[r:r + h, r:r + w] = occupied
    occ = occ_padded[rows, cols]
    occ[:, 0] = False
    score += config.occupied_penalty * occ
    score[:, 0] += config.wait_penalty
    return score


def expert_actions(ctx: FeatureContext, positions: np.ndarray, goals: np.ndarray,
                   rng: np.random.Generator, config: ExpertConfig = ExpertConfig()) -> np.ndarray:
    """``int64 [N]`` expert actions of all ``N`` robots of one world."""
    positions = np.asarray(positions, dtype=np.int64)
    occupied = np.zeros(ctx.grid.shape, dtype=bool)
    occupied[positions[:, 0], positions[:, 1]] = True
    score = expert_scores(ctx, positions, goals, occupied, config)
    score = score + config.noise * rng.random(score.shape)
    return np.argmin(score, axis=1).astype(np.int64)


def expert_probs(ctx: FeatureContext, positions: np.ndarray, goals: np.ndarray,
                 rng: np.random.Generator, config: ExpertConfig = ExpertConfig(),
                 samples: int = 16) -> np.ndarray:
    """``float32 [N, 5]`` the expert's action distribution, estimated from ``samples`` noise draws
    (the imitation target: softer and less noisy than one sampled action)."""
    positions = np.asarray(positions, dtype=np.int64)
    occupied = np.zeros(ctx.grid.shape, dtype=bool)
    occupied[positions[:, 0], positions[:, 1]] = True
    score = expert_scores(ctx, positions, goals, occupied, config)
    noisy = score[None] + config.noise * rng.random((samples,) + score.shape)
    choice = np.argmin(noisy, axis=2)  # [samples, N]
    n = len(positions)
    probs = np.zeros((n, 5), dtype=np.float32)
    np.add.at(probs, (np.broadcast_to(np.arange(n), choice.shape), choice), 1.0 / samples)
    return probs
