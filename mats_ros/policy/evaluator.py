"""Fast batched CostTracer inference for planning: ``evaluate(features) -> (probs, values)``.

Three runtimes compute the same function from the same weights:

- ``numpy`` (default): a pure-numpy forward pass (NHWC, im2col + one BLAS matmul per conv);
  equals torch to ~1e-6 and never imports torch;
- ``onnx``: onnxruntime on the graph exported from the torch network (one intra-op thread);
- ``torch``: the training network under ``torch.inference_mode``.

Weights files: ``*.npz`` (numpy arrays named like the torch ``state_dict`` plus a ``config``
JSON string), ``*.pt`` (``{"config", "state_dict"}``, see :mod:`.train`), ``*.onnx``. Each also
records the feature normalisation it was trained with (``normalisation``; files without it are
``"window"``); :attr:`Evaluator.normalisation` tells planners which features to build.
The shipped weights live in ``mats_ros/policy/weights/`` and are found through the package
(:func:`shipped_weights`), never through the working directory.
"""

from __future__ import annotations

import json
import os
import pickle
import warnings
from importlib import resources
from pathlib import Path
from typing import Mapping

import numpy as np

from .features import DEFAULT_NORMALISATION, UNRECORDED_NORMALISATION

#: File name stem of the shipped weights inside ``mats_ros/policy/weights/``.
SHIPPED_NAME = "costtracer"
RUNTIMES = ("numpy", "onnx", "torch")


def shipped_weights(name: str = SHIPPED_NAME, suffix: str = ".npz") -> Path:
    """Path of a weights file shipped in the package (``mats_ros/policy/weights/<name><suffix>``)."""
    path = Path(str(resources.files("mats_ros.policy").joinpath("weights", name + suffix)))
    if not path.exists():
        raise FileNotFoundError(f"no shipped weights {name + suffix!r} in {path.parent}")
    return path


def resolve_weights(weights: str | os.PathLike | None, suffix: str = ".npz") -> Path:
    """``None`` -> the shipped default; a bare name (no ``/``, no suffix) -> a shipped file;
    anything else -> that path (it must exist)."""
    if weights is None:
        return shipped_weights(SHIPPED_NAME, suffix)
    text = str(weights)
    if os.sep not in text and "." not in text:
        return shipped_weights(text, suffix)
    path = Path(text)
    if not path.exists():
        raise FileNotFoundError(f"weights file {text!r} does not exist")
    return path


def _softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=1, keepdims=True)
    np.exp(z, out=z)
    z /= z.sum(axis=1, keepdims=True)
    return z


class NumpyCostTracer:
    """The CostTracer forward pass in numpy (float32).

    ``params``: the torch ``state_dict`` as numpy arrays; ``config``: the ``NetworkConfig`` dict.
    """

    def __init__(self, params: Mapping[str, np.ndarray], config: Mapping[str, int]):
        self.config = dict(config)
        self.m = int(config["window"])
        self.filters = int(config["filters"])
        f, m = self.filters, self.m

        def conv(prefix: str) -> tuple[np.ndarray, np.ndarray]:
            w = np.asarray(params[prefix + ".weight"], dtype=np.float32)  # [F, C, 3, 3]
            # im2col columns are ordered (dy, dx, c): weight -> [9*C, F]
            wm = np.ascontiguousarray(w.transpose(2, 3, 1, 0).reshape(-1, w.shape[0]))
            return wm, np.asarray(params[prefix + ".bias"], dtype=np.float32)

        self.stem = conv("stem")
        self.blocks = [(conv(f"blocks.{i}.conv1"), conv(f"blocks.{i}.conv2")) for i in range(int(config["blocks"]))]
        fc_w = np.asarray(params["fc.weight"], dtype=np.float32)  # [hidden, F*m*m] in (c, y, x) order
        hidden = fc_w.shape[0]
        self.fc_w = np.ascontiguousarray(fc_w.reshape(hidden, f, m, m).transpose(2, 3, 1, 0).reshape(m * m * f, hidden))
        self.fc_b = np.asarray(params["fc.bias"], dtype=np.float32)
        head_w = np.concatenate([params["action_head.weight"], params["value_head.weight"]], 0).astype(np.float32)
        self.head_w = np.ascontiguousarray(head_w.T)  # [hidden, 6]
        self.head_b = np.concatenate([params["action_head.bias"], params["value_head.bias"]]).astype(np.float32)
        self._buffers: dict[tuple[int, int], np.ndarray] = {}

    def _padded(self, b: int, c: int) -> np.ndarray:
        key = (b, c)
        buf = self._buffers.get(key)
        if buf is None:
            buf = np.zeros((b, self.m + 2, self.m + 2, c), dtype=np.float32)  # border stays 0
            self._buffers[key] = buf
        return buf

    def _conv(self, x: np.ndarray, wb: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """3x3 'same' conv of NHWC ``x [B, m, m, C]`` -> ``[B, m, m, F]``."""
        b, m, _, c = x.shape
        pad = self._padded(b, c)
        pad[:, 1:-1, 1:-1, :] = x
        cols = np.empty((b, m, m, 3, 3, c), dtype=np.float32)
        for dy in range(3):
            for dx in range(3):
                cols[:, :, :, dy, dx, :] = pad[:, dy:dy + m, dx:dx + m, :]
        w, bias = wb
        out = cols.reshape(b * m * m, 9 * c) @ w
        out += bias
        return out.reshape(b, m, m, -1)

    def logits_values(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``features [B, 2, m, m]`` -> ``(logits [B, 5], values [B])``."""
        x = np.ascontiguousarray(np.asarray(features, dtype=np.float32).transpose(0, 2, 3, 1))
        x = self._conv(x, self.stem)
        np.maximum(x, 0, out=x)
        for c1, c2 in self.blocks:
            y = self._conv(np.maximum(x, 0), c1)
            np.maximum(y, 0, out=y)
            x = x + self._conv(y, c2)
        np.maximum(x, 0, out=x)
        h = x.reshape(len(x), -1) @ self.fc_w
        h += self.fc_b
        np.maximum(h, 0, out=h)
        out = h @ self.head_w
        out += self.head_b
        return out[:, :5], out[:, 5]


class Evaluator:
    """``evaluate(features float32 [B, 2, m, m]) -> (probs float32 [B, 5], values float32 [B])``.

    Args:
        weights: a weights file path or shipped name (``None`` = the shipped default).
        runtime: ``"auto"`` (default: onnx when onnxruntime is installed and an ``.onnx`` file of
            the weights exists, else numpy), ``"numpy"``, ``"onnx"`` or ``"torch"``.
        threads: intra-op threads of the onnx/torch runtimes (numpy follows its BLAS setting).
        chunk: evaluate in zero-padded chunks of exactly this many rows (0 = one call), so that a
            row's result does not depend on the batch it came in (BLAS picks different kernels for
            different sizes: numpy differs by ~1e-6 between batch 1 and 64 otherwise). Default: 8
            for numpy, 0 for onnx and torch (onnxruntime's results measured batch-invariant).
    """

    def __init__(self, weights: str | os.PathLike | None = None, runtime: str = "auto", threads: int = 1,
                 chunk: int | None = None):
        if runtime == "auto":
            runtime = _auto_runtime(weights)
        if runtime not in RUNTIMES:
            raise ValueError(f"runtime must be one of {RUNTIMES}, got {runtime!r}")
        if chunk is not None and (not isinstance(chunk, int) or chunk < 0):
            raise ValueError(f"chunk must be a non-negative integer, got {chunk!r}")
        self.runtime = runtime
        self.chunk = (8 if runtime == "numpy" else 0) if chunk is None else chunk
        self.threads = threads
        if runtime == "onnx":
            self.path = resolve_weights(weights, ".onnx")
            self._init_onnx(threads)
        else:
            self.path = _find_weights(weights, (".npz", ".pt") if runtime == "numpy" else (".pt", ".npz"))
            params, config = load_params(self.path)
            self.config = config
            self.normalisation = load_normalisation(self.path)
            if runtime == "numpy":
                self._np = NumpyCostTracer(params, config)
            else:
                self._init_torch(params, config, threads)
        self.m = int(self.config["window"])

    def _init_onnx(self, threads: int) -> None:
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        self._sess = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        meta = self._sess.get_modelmeta().custom_metadata_map
        self.config = json.loads(meta["config"]) if "config" in meta else {"window": 11}
        self.normalisation = meta.get("normalisation", UNRECORDED_NORMALISATION)

    def _init_torch(self, params, config, threads: int) -> None:
        import torch

        from .network import CostTracerNet, NetworkConfig

        torch.set_num_threads(threads)
        self._torch = torch
        net = CostTracerNet(NetworkConfig(**config))
        net.load_state_dict({k: torch.from_numpy(np.asarray(v)) for k, v in params.items()})
        self._net = net.eval()

    def logits_values(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(logits float32 [B, 5], values float32 [B])``."""
        x = np.asarray(features, dtype=np.float32)
        if x.ndim != 4 or x.shape[1:] != (2, self.m, self.m):
            raise ValueError(f"features must be [B, 2, {self.m}, {self.m}], got {x.shape}")
        if self.chunk:
            n, c = len(x), self.chunk
            if n % c:
                x = np.concatenate([x, np.zeros((c - n % c,) + x.shape[1:], dtype=np.float32)])
            parts = [self._run(x[i:i + c]) for i in range(0, len(x), c)]
            return np.concatenate([p[0] for p in parts])[:n], np.concatenate([p[1] for p in parts])[:n]
        return self._run(x)

    def _run(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.runtime == "numpy":
            return self._np.logits_values(x)
        if self.runtime == "onnx":
            logits, values = self._sess.run(None, {"features": np.ascontiguousarray(x)})
            return logits, values.reshape(-1)
        torch = self._torch
        with torch.inference_mode():
            logits, values = self._net(torch.from_numpy(np.ascontiguousarray(x)))
        return logits.numpy(), values.numpy()

    def evaluate(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(probs float32 [B, 5], values float32 [B])``; no autograd."""
        logits, values = self.logits_values(features)
        return _softmax(np.array(logits, dtype=np.float32)), np.asarray(values, dtype=np.float32)

    __call__ = evaluate

    def rebuild_args(self) -> tuple:
        """What :meth:`rebuild` needs to load this evaluator again (a shipped file by its name, so
        that another checkout resolves it to its own copy; any other file by its absolute path)."""
        shipped = Path(str(resources.files("mats_ros.policy").joinpath("weights")))
        path = Path(self.path).resolve()
        where = ("shipped", path.name) if path.parent == shipped.resolve() else ("file", str(path))
        return where + (self.runtime, self.threads, self.chunk)

    @classmethod
    def rebuild(cls, where: str, name: str, runtime: str, threads: int, chunk: int) -> "Evaluator":
        """An evaluator of the same weights file, runtime, threads and chunk as the one whose
        :meth:`rebuild_args` these are."""
        if where not in ("shipped", "file") or not isinstance(name, str):
            raise ValueError(f"rebuild: bad weights reference {(where, name)!r}")
        path = Path(str(resources.files("mats_ros.policy").joinpath("weights"))) / Path(name).name \
            if where == "shipped" else Path(name)
        return cls(path, runtime, threads, chunk)


def _auto_runtime(weights) -> str:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return "numpy"
    if weights is None or (os.sep not in str(weights) and "." not in str(weights)):
        try:
            resolve_weights(weights, ".onnx")
            return "onnx"
        except FileNotFoundError:
            return "numpy"
    return "onnx" if str(weights).endswith(".onnx") else "numpy"


def _find_weights(weights, suffixes: tuple[str, ...]) -> Path:
    if weights is not None and (os.sep in str(weights) or "." in str(weights)):
        return resolve_weights(weights)
    last: Exception | None = None
    for suffix in suffixes:
        try:
            return resolve_weights(weights, suffix)
        except FileNotFoundError as exc:
            last = exc
    raise last  # type: ignore[misc]


def load_params(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict]:
    """``(state_dict as numpy arrays, NetworkConfig dict)`` from a ``.npz`` or ``.pt`` file."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            if "config" not in data:
                raise ValueError(f"{path}: not a CostTracer weights file (no 'config' entry)")
            config = json.loads(str(data["config"]))
            params = {k: data[k] for k in data.files if k not in ("config", "normalisation")}
        return params, config
    if path.suffix == ".pt":
        blob = _load_pt(path)
        if not isinstance(blob, dict) or "state_dict" not in blob or "config" not in blob:
            raise ValueError(f"{path}: not a CostTracer weights file (needs 'config' and 'state_dict')")
        return {k: v.detach().numpy() for k, v in blob["state_dict"].items()}, dict(blob["config"])
    raise ValueError(f"{path}: unknown weights format {path.suffix!r} (expected .npz or .pt)")


def _load_pt(path: str | os.PathLike) -> dict:
    """A ``.pt`` weights file read with ``torch.load(weights_only=True)``: tensors, dicts, lists and
    plain numbers only, never arbitrary pickled objects (the path may come from a ROS parameter).
    A file that holds anything else is refused with a ValueError."""
    import torch

    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise ValueError(f"{path}: refused, it holds more than tensors and plain data "
                         f"(torch.load weights_only=True): {str(exc).splitlines()[0]}") from None
    if not isinstance(blob, dict):
        raise ValueError(f"{path}: not a CostTracer weights file (a {type(blob).__name__}, not a dict)")
    return blob


def save_npz(path: str | os.PathLike, params: Mapping[str, np.ndarray], config: Mapping,
             normalisation: str = DEFAULT_NORMALISATION) -> None:
    """Write numpy weights (``config`` as a JSON string entry, plus the features' normalisation)."""
    np.savez(path, config=np.array(json.dumps(dict(config))), normalisation=np.array(normalisation),
             **{k: np.asarray(v, np.float32) for k, v in params.items()})


def load_normalisation(path: str | os.PathLike) -> str:
    """The feature normalisation a weights file was trained with (:data:`UNRECORDED_NORMALISATION`
    if it records none)."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            return str(data["normalisation"]) if "normalisation" in data.files else UNRECORDED_NORMALISATION
    if path.suffix == ".pt":
        import torch

        return str(_load_pt(path).get("normalisation", UNRECORDED_NORMALISATION))
    if path.suffix == ".onnx":
        import onnxruntime as ort

        meta = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).get_modelmeta()
        return meta.custom_metadata_map.get("normalisation", UNRECORDED_NORMALISATION)
    raise ValueError(f"{path}: unknown weights format {path.suffix!r}")


def export_onnx(pt_path: str | os.PathLike, onnx_path: str | os.PathLike) -> None:
    """Export a ``.pt`` network to ONNX (needs the ``onnx`` package; dynamic batch axis)."""
    import onnx
    import torch

    from .train import load_network

    net = load_network(pt_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notices
        _export(net, onnx_path)
    model = onnx.load(str(onnx_path))
    for key, value in (("config", json.dumps(net.config.to_dict())), ("normalisation", load_normalisation(pt_path))):
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(model, str(onnx_path))


def _export(net, onnx_path) -> None:
    import torch

    torch.onnx.export(net, torch.zeros(1, 2, net.config.window, net.config.window), str(onnx_path),
                      input_names=["features"], output_names=["logits", "value"],
                      dynamic_axes={"features": {0: "batch"}, "logits": {0: "batch"}, "value": {0: "batch"}},
                      dynamo=False)
