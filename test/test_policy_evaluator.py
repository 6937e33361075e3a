"""The numpy and onnx runtimes compute the torch network's function; weights come from the package."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from mats_ros.policy.evaluator import Evaluator, load_normalisation, load_params, save_npz, shipped_weights  # noqa: E402
from mats_ros.policy.network import CostTracerNet, NetworkConfig, num_parameters  # noqa: E402
from mats_ros.policy.train import save_weights  # noqa: E402


def test_paper_size_has_about_162k_parameters():
    assert num_parameters(CostTracerNet(NetworkConfig())) == 161_734


def _random_net(tmp_path, **cfg):
    torch.manual_seed(3)
    net = CostTracerNet(NetworkConfig(**cfg))
    # orthogonal init with zero biases and 0.01 heads is too tame to test with: perturb everything
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.1 * torch.randn_like(p))
    save_weights(net, tmp_path / "net.pt")
    params, config = load_params(tmp_path / "net.pt")
    save_npz(tmp_path / "net.npz", params, config)
    return net.eval()


def assert_same_network(ev, net, x):
    """The evaluator's logits and values equal the torch network's on ``x``; returns the logits."""
    with torch.inference_mode():
        logits, values = net(torch.from_numpy(x))
    lg, vl = ev.logits_values(x)
    np.testing.assert_allclose(lg, logits.numpy(), atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(vl, values.numpy(), atol=1e-5, rtol=1e-5)
    return logits


def _features(b, m=11, seed=0):
    rng = np.random.default_rng(seed)
    x = np.zeros((b, 2, m, m), dtype=np.float32)
    x[:, 0] = rng.random((b, m, m)) < 0.15
    x[:, 1] = rng.uniform(-1, 1, size=(b, m, m))
    return x


@pytest.mark.parametrize("cfg", [dict(filters=16), dict(filters=8, blocks=1, hidden=16), dict(filters=4, window=7)])
def test_numpy_equals_torch(tmp_path, cfg):
    net = _random_net(tmp_path, **cfg)
    x = _features(37, cfg.get("window", 11))
    ev = Evaluator(tmp_path / "net.npz", "numpy")
    logits = assert_same_network(ev, net, x)
    probs, v2 = ev.evaluate(x)
    np.testing.assert_allclose(probs, torch.softmax(logits, -1).numpy(), atol=1e-5)
    np.testing.assert_allclose(probs.sum(1), 1.0, atol=1e-6)
    # the torch runtime of the evaluator is the same network
    tp, tv = Evaluator(tmp_path / "net.pt", "torch").evaluate(x)
    np.testing.assert_allclose(tp, probs, atol=1e-5)


def test_onnx_equals_torch(tmp_path):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from mats_ros.policy.evaluator import export_onnx

    net = _random_net(tmp_path, filters=16)
    export_onnx(tmp_path / "net.pt", tmp_path / "net.onnx")
    x = _features(20)
    ev = Evaluator(tmp_path / "net.onnx", "onnx")
    assert_same_network(ev, net, x)
    assert ev.m == 11


@pytest.mark.parametrize("runtime", ["numpy", "onnx"])
def test_rows_do_not_depend_on_the_batch(tmp_path, runtime):
    """act() evaluates one robot, act_batch() all of them: they must decide alike. Up to float
    rounding: BLAS may sum a row in another order for another batch size (measured with numpy's
    OpenBLAS on an AMD EPYC: differences ~1e-8, none on the Intel Xeon of earlier runs)."""
    _random_net(tmp_path, filters=16)
    if runtime == "onnx":
        pytest.importorskip("onnxruntime")
        pytest.importorskip("onnx")
        from mats_ros.policy.evaluator import export_onnx

        export_onnx(tmp_path / "net.pt", tmp_path / "net.onnx")
    ev = Evaluator(tmp_path / ("net.npz" if runtime == "numpy" else "net.onnx"), runtime)
    x = _features(64, seed=5)
    full, full_values = ev.evaluate(x)
    for lo, hi in ((0, 1), (5, 6), (3, 11), (40, 64)):
        part, values = ev.evaluate(x[lo:hi])
        np.testing.assert_allclose(part, full[lo:hi], rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(values, full_values[lo:hi], rtol=1e-5, atol=1e-6)


def test_shipped_weights_are_found_through_the_package(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = shipped_weights()
    assert path.is_file() and path.parent.name == "weights" and path.parent.parent.name == "policy"
    probs, values = Evaluator().evaluate(_features(4))
    assert probs.shape == (4, 5) and values.shape == (4,)


def test_bad_input_is_rejected(tmp_path):
    _random_net(tmp_path, filters=4)
    ev = Evaluator(tmp_path / "net.npz", "numpy")
    with pytest.raises(ValueError, match="features must be"):
        ev.evaluate(np.zeros((2, 3, 11, 11), dtype=np.float32))
    with pytest.raises(ValueError, match="runtime"):
        Evaluator(tmp_path / "net.npz", "tensorflow")
    with pytest.raises(FileNotFoundError):
        Evaluator(tmp_path / "missing.npz", "numpy")


class _OpensAFile:
    """A pickled object that, when unpickled, creates a file: what an unsafe ``torch.load`` runs."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_a_pt_file_holding_pickled_code_is_refused_without_running_it(tmp_path):
    # a weights path can come from a ROS parameter: loading must never unpickle arbitrary objects
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pt"
    torch.save({"config": dict(NetworkConfig().to_dict()), "state_dict": {}, "normalisation": "centre",
                "payload": _OpensAFile(marker)}, evil)
    for load in (load_params, lambda p: Evaluator(str(p), runtime="torch"), load_normalisation):
        with pytest.raises(ValueError, match="refused"):
            load(evil)
    assert not marker.exists()


def test_the_shipped_weights_load_as_plain_data_and_record_the_centre_normalisation():
    path = shipped_weights(suffix=".pt")
    params, config = load_params(path)
    assert config["window"] == 11 and load_normalisation(path) == "centre"
    assert {Evaluator(None, runtime=r).normalisation for r in ("torch", "numpy")} == {"centre"}
