"""Distillation of MATS-LP into its network: the search targets are what the search saw and
chose, and training moves the policy toward them while holding the values."""

import json

import numpy as np
import pytest

from mats_ros.core.instances import make_instance
from mats_ros.core.maps import load_map
from mats_ros.core.world import LifelongWorld
from mats_ros.eval.runner import planner_rng
from mats_ros.eval.search_targets import collect_episode, root_targets
from mats_ros.planning.registry import make_planner
from mats_ros.policy.features import features_from_observations


def test_root_features_are_what_the_policy_alone_sees():
    """With an IMDP that holds every robot in view, the planning robot's root features equal
    the cost-tracer planner's features of the same observation (same d_best)."""
    grid = load_map("random-16-20-1")
    world = LifelongWorld(make_instance(grid, 24, 3), 12, 5)
    ct = [make_planner("cost-tracer", grid, i, {}, planner_rng(3, i)) for i in range(24)]
    ml = [make_planner("mats-lp", grid, i, {"imdp_radius": 99, "expansions": 20}, planner_rng(3, i))
          for i in range(24)]
    checked = 0
    while not world.done:
        obs = world.observe()
        moves = []
        for c, m, o in zip(ct, ml, obs):
            moves.append(m.act(o))
            c._remember(o)
            got, visits = root_targets(m)
            want = features_from_observations(c._context(o), [o], [m.d_best])[0]
            np.testing.assert_allclose(got, want, atol=1e-6)
            assert visits.sum() > 0
            checked += 1
        world.step(np.array(moves))
    assert checked == 12 * 24


def test_collect_episode_records_every_decision_and_the_move_made():
    grid = load_map("random-16-20-1")
    got = collect_episode(grid, 16, 4, 10, "mats-lp-congestion", {"expansions": 30, "cycle_breaking": 0})
    assert got["features"].shape == (160, 2, 11, 11) and got["features"].dtype == np.float16
    assert got["visits"].shape == (160, 5) and got["action"].shape == (160,)
    # without cycle breaking the move is the most visited own action (ties excepted)
    top = got["visits"].max(axis=1)
    assert np.all(got["visits"][np.arange(160), got["action"]] == top)
    with pytest.raises(ValueError, match="not a MATS-LP planner"):
        collect_episode(grid, 4, 0, 2, "cost-tracer")


def test_distill_moves_the_policy_to_the_targets_and_holds_the_values(tmp_path):
    torch = pytest.importorskip("torch")
    from mats_ros.policy.distill import DistillConfig, distill
    from mats_ros.policy.evaluator import shipped_weights
    from mats_ros.policy.train import load_network

    grid = load_map("random-16-20-1")
    got = collect_episode(grid, 16, 4, 12, "mats-lp", {"expansions": 20})
    # a target the shipped policy does not follow: always the move "after" the search's
    forced = ((got["action"].astype(np.int64) % 4) + 1).astype(np.int8)
    np.savez(tmp_path / "t.npz", features=got["features"], visits=got["visits"], action=forced)
    base = shipped_weights(suffix=".pt")
    record = distill(base, [tmp_path / "t.npz"], tmp_path / "d.pt",
                     DistillConfig(epochs=30, lr=3e-3, batch_size=64, holdout=0.2))
    first, kept = record["epochs"][0], record["epochs"][record["kept_epoch"]]
    assert kept["heldout_agree"] > first["heldout_agree"] + 0.3
    old, new = load_network(base), load_network(tmp_path / "d.pt")
    x = torch.from_numpy(got["features"].astype(np.float32))
    with torch.no_grad():
        (lo, vo), (ln, vn) = old(x), new(x)
    assert (ln.argmax(1).numpy() == forced).mean() > 0.8
    drift = float(((vn - vo) ** 2).mean())
    distill(base, [tmp_path / "t.npz"], tmp_path / "free.pt",
                   DistillConfig(epochs=30, lr=3e-3, batch_size=64, holdout=0.2, value_coef=0.0))
    with torch.no_grad():
        free_drift = float(((load_network(tmp_path / "free.pt")(x)[1] - vo) ** 2).mean())
    assert drift < 0.5 * free_drift  # the value anchor is what holds the values
    assert json.loads(torch.load(tmp_path / "d.pt", weights_only=True)["distill"])["samples"] == 16 * 12


def test_distill_cli_writes_loadable_weights(tmp_path):
    pytest.importorskip("torch")
    from mats_ros.cli import main
    from mats_ros.policy.evaluator import Evaluator

    t = tmp_path / "t.npz"
    assert main(["distill", "collect", "--map", "random-16-20-1", "--agents", "8", "--seed", "1", "--steps", "4",
                 "--planner", "mats-lp", "--option", "expansions=10", "--out", str(t)]) == 0
    assert main(["distill", "train", str(t), "--out", str(tmp_path / "w"), "--epochs", "1"]) == 0
    ev = Evaluator(str(tmp_path / "w" / "costtracer.npz"))
    probs, values = ev.evaluate(np.load(t)["features"].astype(np.float32))
    assert probs.shape == (32, 5) and np.allclose(probs.sum(1), 1, atol=1e-5)
    record = json.loads((tmp_path / "w" / "distill.json").read_text())
    assert record["samples"] == 32 and len(record["epochs"]) == 2


def test_the_shipped_distilled_weights_are_the_shipped_network_distilled():
    """``costtracer-distilled`` loads by name, has the shipped network's size and features, and its
    record names the data and the epoch kept (mats_ros/policy/weights/CARD.md)."""
    from importlib import resources

    from mats_ros.policy.evaluator import Evaluator

    shipped, distilled = Evaluator(), Evaluator("costtracer-distilled")
    assert (distilled.m, distilled.normalisation) == (shipped.m, shipped.normalisation)
    record = json.loads(resources.files("mats_ros.policy").joinpath("weights", "distill_record.json").read_text())
    assert record["samples"] == 73728 and len(record["data"]) == 3
    kept = record["epochs"][record["kept_epoch"]]
    assert kept["heldout_ce"] == min(e["heldout_ce"] for e in record["epochs"])
    grid = load_map("random-16-20-1")
    x = collect_episode(grid, 8, 2, 3, "mats-lp", {"expansions": 10})["features"].astype(np.float32)
    assert not np.allclose(shipped.evaluate(x)[0], distilled.evaluate(x)[0])  # not a copy
