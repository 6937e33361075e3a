"""CostTracer inference cost: microseconds per observation at batch 1, 8 and 64, per runtime.

    python bench/bench_inference.py [--weights NAME_OR_PATH_STEM] [--repeats 15] [--filters 16 32]

Each figure is the median over ``--repeats`` timed runs of ``evaluate()`` (softmax included,
feature building excluded), one thread everywhere (torch.set_num_threads(1), onnxruntime
intra-op 1, OPENBLAS/OMP 1). Without ``--weights`` it times freshly initialised networks of each
``--filters`` size (speed does not depend on the weight values); with it, the shipped/given
weights (``STEM.pt``, ``STEM.npz``, ``STEM.onnx`` next to each other, or a shipped name).
Also prints the feature-building cost per row (``features_batch``) for the same batch sizes.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

BATCHES = (1, 8, 64)


def time_per_obs(fn, x: np.ndarray, batch: int, repeats: int) -> float:
    calls = max(1, 256 // batch)
    fn(x[:batch])
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn(x[:batch])
        samples.append((time.perf_counter() - t0) / (calls * batch) * 1e6)
    return statistics.median(samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default=None, help="shipped name or path stem (without suffix)")
    ap.add_argument("--filters", type=int, nargs="+", default=[16, 32])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from mats_ros.core.maps import load_map
    from mats_ros.policy.evaluator import Evaluator, resolve_weights
    from mats_ros.policy.features import FeatureContext, features_batch
    from mats_ros.policy.network import CostTracerNet, NetworkConfig, num_parameters
    from mats_ros.policy.ship import ship
    from mats_ros.policy.train import save_weights

    x = np.random.default_rng(0).random((64, 2, 11, 11)).astype(np.float32)
    print(f"{'network':28s} {'runtime':8s} " + " ".join(f"{'b=' + str(b):>9s}" for b in BATCHES) + "   (us/observation)")
    with tempfile.TemporaryDirectory() as tmp:
        stems = []
        if args.weights:
            pt = Path(args.weights + ".pt") if os.sep in args.weights else resolve_weights(args.weights, ".pt")
            stems.append((f"{pt.stem}", pt.with_suffix("")))
        else:
            for f in args.filters:
                net = CostTracerNet(NetworkConfig(filters=f))
                save_weights(net, Path(tmp) / f"net{f}.pt")
                ship(Path(tmp) / f"net{f}.pt", tmp, f"net{f}")
                stems.append((f"filters={f} ({num_parameters(net):,} params)", Path(tmp) / f"net{f}"))
        for label, stem in stems:
            for runtime, suffix in (("torch", ".pt"), ("numpy", ".npz"), ("onnx", ".onnx")):
                if not Path(str(stem) + suffix).exists():
                    print(f"{label:28s} {runtime:8s} (no {suffix} file)")
                    continue
                ev = Evaluator(str(stem) + suffix, runtime)
                figs = [time_per_obs(ev.evaluate, x, b, args.repeats) for b in BATCHES]
                print(f"{label:28s} {runtime:8s} " + " ".join(f"{v:9.1f}" for v in figs))

    grid = load_map("random-24-15-0")
    ctx = FeatureContext(grid)
    rng = np.random.default_rng(0)
    free = np.argwhere(grid.free)
    b = 64
    centres = free[rng.choice(len(free), b, replace=False)]
    goals = free[rng.integers(len(free), size=b)]
    d_best = ctx.distances(centres, goals)
    occ = ctx.occupancy(centres, rng.integers(0, 16, size=b), 16)
    state = rng.integers(0, 16, size=b)
    feats = [time_per_obs(lambda c: features_batch(ctx, c, goals[:len(c)], d_best[:len(c)], occ, state[:len(c)]),
                          centres, bb, args.repeats) for bb in BATCHES]
    print(f"{'features_batch':28s} {'numpy':8s} " + " ".join(f"{v:9.1f}" for v in feats) + "   (us/row)")


if __name__ == "__main__":
    main()
