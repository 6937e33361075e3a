"""Turn a training run's ``.pt`` file into the files the planners load.

``ship(pt, out_dir, name)`` copies the ``.pt`` as ``<name>.pt`` (given a ``checkpoint.pt`` it
keeps the optimiser and counters, so a run can resume from what the repository holds), and
writes ``<name>.npz`` (numpy runtime) and, when the ``onnx`` package is installed,
``<name>.onnx`` (onnxruntime) into ``out_dir``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from .evaluator import export_onnx, load_normalisation, load_params, save_npz


def ship(pt_path: str | Path, out_dir: str | Path, name: str = "costtracer") -> list[Path]:
    """Write the weights in every runtime's format; returns the files written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    params, config = load_params(pt_path)
    written = []
    pt_out = out_dir / f"{name}.pt"
    if Path(pt_path).resolve() != pt_out.resolve():
        shutil.copyfile(pt_path, pt_out)
    written.append(pt_out)
    save_npz(out_dir / f"{name}.npz", params, config, load_normalisation(pt_path))
    written.append(out_dir / f"{name}.npz")
    try:
        import onnx  # noqa: F401
    except ImportError:
        return written
    export_onnx(pt_out, out_dir / f"{name}.onnx")
    written.append(out_dir / f"{name}.onnx")
    return written


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pt")
    ap.add_argument("out_dir")
    ap.add_argument("--name", default="costtracer")
    a = ap.parse_args()
    for p in ship(a.pt, a.out_dir, a.name):
        print(p)
