"""Training throughput: agent-steps per second of the vectorised env alone, with the expert's
labels, and of whole training updates (rollout + gradient step) per network size.

    python bench/bench_training.py [--envs 16] [--agents 64] [--updates 3] [--filters 16 32]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--agents", type=int, default=64)
    ap.add_argument("--env-steps", type=int, default=30)
    ap.add_argument("--updates", type=int, default=3)
    ap.add_argument("--rollout", type=int, default=8)
    ap.add_argument("--filters", type=int, nargs="+", default=[16, 32])
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from mats_ros.policy.expert import ExpertConfig, expert_probs
    from mats_ros.policy.network import NetworkConfig
    from mats_ros.policy.train import TrainConfig, Trainer
    from mats_ros.policy.vec_env import EnvConfig, VecEnv

    env_cfg = EnvConfig(num_envs=args.envs, agents=args.agents, episode_length=10_000)
    env = VecEnv(env_cfg, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    rows = env.num_rows
    for label, with_features, with_expert in (("env step (random actions)", False, False),
                                              ("env step + features", True, False),
                                              ("env step + features + expert labels", True, True)):
        times = []
        for _ in range(args.env_steps):
            t0 = time.perf_counter()
            if with_features:
                env.features()
            if with_expert:
                for slot in env.envs:
                    expert_probs(slot.ctx, slot.world.positions, slot.world.goals, rng, ExpertConfig())
            env.step(rng.integers(0, 5, size=rows))
            times.append(time.perf_counter() - t0)
        print(f"{label:40s} {rows / statistics.median(times):10.0f} agent-steps/s  "
              f"({args.envs} envs x {args.agents} agents, median of {args.env_steps})")

    for filters in args.filters:
        for phase, bc_steps in (("bc", 10**9), ("ppo", 0)):
            cfg = TrainConfig(seed=0, rollout=args.rollout, bc_steps=bc_steps, env=env_cfg,
                              network=NetworkConfig(filters=filters))
            import tempfile

            with tempfile.TemporaryDirectory() as tmp:
                tr = Trainer(cfg, tmp, progress=False)
                times = []
                for _ in range(args.updates):
                    t0 = time.perf_counter()
                    batch = tr._rollout(bc_steps > 0)
                    tr._update(batch, bc_steps > 0)
                    times.append(time.perf_counter() - t0)
            n = args.rollout * rows
            print(f"train update {phase:3s} filters={filters:<3d}            {n / statistics.median(times):10.0f} "
                  f"agent-steps/s  (rollout {args.rollout} x {rows} rows, median of {args.updates})")


if __name__ == "__main__":
    main()
