"""The ``costtracer-dense`` recipe (issue 13's retraining) and ``--from-shipped``.

Specification: the default recipe stays the shipped weights' two stages; ``costtracer-dense`` is
those two stages (the same files) plus a guided, dense ``stage3`` from stage 2. A run started
from the shipped weights records the skipped stages as done, trains only the stages after them
(a tiny guided dense stage here: a few thousand agent-steps, a tiny network), writes the stage's
checkpoint and the card, and a SIGKILL inside it is resumed from its last checkpoint."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from mats_ros.policy.network import CostTracerNet, NetworkConfig  # noqa: E402
from mats_ros.policy.recipe import load_recipe, make_plan, recipe_from_dict  # noqa: E402
from mats_ros.policy.train import load_network, save_weights  # noqa: E402
from test_policy_train_recipe import kill_once_written  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TINY_NET = {"filters": 4, "hidden": 8}
# dense: one update = rollout 4 x 2 slots x 24 robots = 192 agent-steps; a checkpoint after every update
TINY = {
    "name": "tiny-dense",
    "heldout": {"maps": ["random-12-10-0"], "agents": 4, "steps": 8, "every_minutes": 0},
    "shipped_through": "base",
    "stages": [
        {"name": "base", "config": {"rollout": 4, "batch_size": 64, "total_steps": 64, "network": TINY_NET,
                                    "env": {"num_envs": 2, "agents": 8, "episode_length": 16}}},
        {"name": "dense", "init_from": "base",
         "config": {"seed": 3, "rollout": 4, "batch_size": 96, "total_steps": 192 * 16, "checkpoint_minutes": 1e-5,
                    "network": TINY_NET,
                    "env": {"num_envs": 2, "agents": 24, "episode_length": 24, "scenes": ["scatter", "wallmaze"],
                            "curriculum": [0.25, 0.5], "curriculum_ramp": 0.5, "guidance": "congestion",
                            "lookahead": 3}}},
    ],
}


def test_the_default_recipe_is_unchanged_and_dense_adds_a_guided_stage3_from_stage2():
    default = load_recipe()
    dense = load_recipe("costtracer-dense")
    assert default.name == "costtracer" and [s.name for s in default.stages] == ["stage1", "stage2"]
    assert [s.name for s in dense.stages] == ["stage1", "stage2", "stage3"]
    assert [s.config for s in dense.stages[:2]] == [s.config for s in default.stages]
    assert dense.shipped_through == "stage2"
    s3 = dense.stages[2]
    assert s3.init_from == "stage2" and s3.config.bc_steps == 0 and s3.config.network == default.stages[1].config.network
    env = s3.config.env
    assert (env.guidance, env.lookahead, env.normalisation) == ("congestion", 3, "centre")
    assert set(env.scenes) == {"warehouse", "scatter", "wallmaze"} and env.curriculum[1] == 1.0
    assert env.agents == 192  # a slot holds the benchmark's largest warehouse fleet
    plan = make_plan(dense, from_shipped=True)
    assert plan["from_shipped"]["through"] == "stage2" and Path(plan["from_shipped"]["weights"]).name == "costtracer.pt"
    with pytest.raises(ValueError, match="shipped_through"):
        make_plan(default, from_shipped=True)


def test_from_shipped_scales_only_the_stages_that_run():
    recipe = recipe_from_dict(TINY)
    plan = make_plan(recipe, steps=192 * 5, from_shipped=True, shipped_weights=__file__)
    assert [s["config"]["total_steps"] for s in plan["stages"]] == [64, 192 * 5]


_RUN = """
import sys
from mats_ros.policy.recipe import RecipeRun, make_plan, recipe_from_dict
import json
recipe = recipe_from_dict(json.loads(open(sys.argv[1]).read()))
plan = make_plan(recipe, from_shipped=True, shipped_weights=sys.argv[3])
RecipeRun.start(plan, sys.argv[2], "test start", progress=False).run()
"""


def test_a_tiny_dense_stage_from_shipped_weights_checkpoints_writes_the_card_and_resumes(tmp_path):
    recipe_file = tmp_path / "tiny.json"
    recipe_file.write_text(json.dumps(TINY))
    shipped = tmp_path / "shipped.pt"
    torch.manual_seed(0)
    save_weights(CostTracerNet(NetworkConfig(**TINY_NET)), shipped, {"normalisation": "centre"})
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", _RUN, str(recipe_file), str(out), str(shipped)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    ckpt = out / "dense" / "checkpoint.pt"
    kill_once_written(proc, ckpt, "the dense stage")
    killed = torch.load(ckpt, map_location="cpu", weights_only=False)
    assert 0 < killed["steps"] < 192 * 16 and killed["steps"] == 192 * killed["updates"]
    base_done = json.loads((out / "base" / "done.json").read_text())
    assert base_done["stopped_by"] == "shipped weights" and base_done["weights"] == "shipped.pt"
    assert (out / "base" / "shipped.pt").read_bytes() == shipped.read_bytes()
    assert not (out / "base" / "checkpoint.pt").exists()  # not trained here

    from mats_ros.policy.recipe import RecipeRun

    results = RecipeRun.resume(out, "test resume", progress=False).run()
    assert [r["name"] for r in results] == ["base", "dense"]
    assert results[1]["steps"] == 192 * 16 and results[1]["stopped_by"] == "steps"
    final = torch.load(ckpt, map_location="cpu", weights_only=False)
    assert (final["steps"], final["normalisation"]) == (192 * 16, "centre")
    assert final["train_config"]["env"]["guidance"] == "congestion"
    load_network(out / "dense" / "weights.pt")
    assert (out / "costtracer.npz").exists()
    card = (out / "CARD.md").read_text()
    assert "--from-shipped" in card and "guidance congestion (lookahead 3" in card
    assert "| base | fresh |" in card and "shipped weights" in card and "| dense | base |" in card
    plan = json.loads((out / "plan.json").read_text())
    assert [s["command"] for s in plan["sessions"]] == ["test start", "test resume"]


@pytest.mark.parametrize("argv, message", [
    (["--recipe", "costtracer", "--from-shipped"], "names no shipped_through"),
    (["--recipe", "no-such-recipe"], "no shipped recipe 'no-such-recipe'"),
    (["--recipe", "costtracer-dense", "--config", "x.json"], "not both"),
    (["--recipe", "costtracer-dense", "--from-shipped", "--resume"], "--resume continues"),
])
def test_recipe_flags_refuse_what_they_cannot_do(tmp_path, capsys, argv, message):
    from mats_ros.cli import main as cli_main

    assert cli_main(["train", "--out", str(tmp_path / "run"), "--no-progress", *argv]) == 2
    assert message in capsys.readouterr().err


def test_shipped_stages_are_recorded_with_the_cloning_they_ran_and_the_command_names_the_flags(tmp_path):
    from mats_ros.policy.recipe import RecipeRun
    from mats_ros.policy.train_cli import _command, add_arguments

    import argparse

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--out", "runs/d", "--recipe", "costtracer-dense", "--from-shipped", "--minutes", "190"])
    assert _command(args) == "mats-ros train --out runs/d --recipe costtracer-dense --from-shipped --minutes 190"
    run = RecipeRun(make_plan(load_recipe("costtracer-dense"), from_shipped=True), tmp_path, progress=False)
    run._record_shipped()
    # the shipped card: cloning ran 5,005,312 and 1,507,328 agent-steps (whole updates of 8,192)
    assert [run.done(s)["bc_steps_run"] for s in ("stage1", "stage2")] == [5_005_312, 1_507_328]
    assert [run.done(s)["steps"] for s in ("stage1", "stage2")] == [10_788_864, 14_180_352]
    assert run.done("stage3") is None and (tmp_path / "stage2" / "shipped.pt").exists()
