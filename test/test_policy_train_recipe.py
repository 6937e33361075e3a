"""The shipped weights' recipe as the default of ``mats-ros train``: a two-stage run writes both
stages' checkpoints and the card, a SIGKILL inside stage 2 is resumed in stage 2 (stage 1 is not
run again), ``--steps`` is exact or refused with the nearest valid values, and the package's
default recipe is the card's (diffed against the shipped stage configs and logs)."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from mats_ros.cli import main as cli_main  # noqa: E402
from mats_ros.policy.heldout import HeldOutConfig, HeldOutSet  # noqa: E402
from mats_ros.policy.network import CostTracerNet, NetworkConfig  # noqa: E402
from mats_ros.policy.recipe import (load_recipe, make_plan, recipe_from_dict, scale_to_steps,  # noqa: E402
                                    stage_budget_minutes)
from mats_ros.policy.train import TrainConfig, load_network  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WEIGHTS = ROOT / "mats_ros" / "policy" / "weights"

# one update = rollout 4 x 2 envs x 8 robots = 64 agent-steps; a checkpoint after every update
_SMALL = {"rollout": 4, "batch_size": 64, "checkpoint_minutes": 1e-5,
          "env": {"num_envs": 2, "agents": 8, "episode_length": 16}, "network": {"filters": 4, "hidden": 8}}
TINY = {
    "name": "tiny",
    "heldout": {"maps": ["random-12-10-0", "maze-11-1-0"], "agents": 4, "steps": 8, "every_minutes": 0},
    "stages": [
        {"name": "stage1", "config": {**_SMALL, "seed": 1, "total_steps": 1024, "bc_steps": 384,
                                      "env": {**_SMALL["env"], "normalisation": "window"}}},
        {"name": "stage2", "init_from": "stage1",
         "config": {**_SMALL, "seed": 2, "total_steps": 3072, "bc_steps": 256, "bc_expert_share": [0.6, 0.2],
                    "env": {**_SMALL["env"], "normalisation": "centre"}}},
    ],
}


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _train_cmd(out, recipe, *extra):
    return [sys.executable, "-m", "mats_ros.cli", "train", "--out", str(out), "--config", str(recipe), *extra]


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT))


def kill_once_written(proc: subprocess.Popen, path: Path, what: str, timeout_s: float = 120.0) -> None:
    """SIGKILL a training process (stderr piped) as soon as ``path`` (its first checkpoint of
    ``what``) exists; fails if the process ends first or nothing is written in ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert proc.poll() is None, f"the run ended before {what} wrote a checkpoint: " + proc.stderr.read().decode()
        assert time.monotonic() < deadline, f"no {what} checkpoint within {timeout_s:.0f} s"
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL


def test_two_stage_run_killed_in_stage_2_resumes_in_stage_2(tmp_path):
    recipe = tmp_path / "tiny.json"
    recipe.write_text(json.dumps(TINY))
    out = tmp_path / "run"
    proc = subprocess.Popen(_train_cmd(out, recipe), env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first_ckpt = out / "stage2" / "checkpoint.pt"
    kill_once_written(proc, first_ckpt, "stage 2")

    killed = torch.load(first_ckpt, map_location="cpu", weights_only=False)
    c_steps, c_updates = killed["steps"], killed["updates"]
    assert 0 < c_steps < 3072 and c_steps == 64 * c_updates
    assert (out / "stage1" / "done.json").exists() and not (out / "stage2" / "done.json").exists()
    stage1_log = (out / "stage1" / "log.csv").read_bytes()
    stage1_ckpt = (out / "stage1" / "checkpoint.pt").stat().st_mtime_ns
    stage2_before = [r for r in _rows(out / "stage2" / "log.csv") if int(r["steps"]) <= c_steps]

    # the same command with --resume (as the card tells a user)
    res = subprocess.run(_train_cmd(out, recipe, "--resume"), env=_env(), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "stage1: done (1,024 agent-steps, stopped by steps); not run again" in res.stderr
    assert f"stage2: resuming from its checkpoint at {c_steps:,d} agent-steps (update {c_updates})" in res.stderr

    # stage 1 untouched
    assert (out / "stage1" / "log.csv").read_bytes() == stage1_log
    assert (out / "stage1" / "checkpoint.pt").stat().st_mtime_ns == stage1_ckpt
    assert [int(r["steps"]) for r in _rows(out / "stage1" / "log.csv")] == list(range(64, 1025, 64))
    # stage 2 went on from its checkpoint: the rows up to it are the killed session's, then one row per update
    rows2 = _rows(out / "stage2" / "log.csv")
    assert [int(r["update"]) for r in rows2] == list(range(1, 49))
    assert [int(r["steps"]) for r in rows2] == list(range(64, 3073, 64))
    assert rows2[:c_updates] == stage2_before
    assert float(rows2[c_updates]["wall_s"]) >= killed["wall"] - 0.05  # the clock goes on (the log rounds to 0.1 s)
    assert [r["phase"] for r in rows2].count("bc") == 4  # 256 steps of cloning, not repeated
    final2 = torch.load(out / "stage2" / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert (final2["steps"], final2["updates"], final2["normalisation"]) == (3072, 48, "centre")
    final1 = torch.load(out / "stage1" / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert (final1["steps"], final1["updates"], final1["normalisation"]) == (1024, 16, "window")
    # stage 2 started from stage 1's last weights
    cfg2 = json.loads((out / "stage2" / "config.json").read_text())
    assert cfg2["init_weights"] == str(out / "stage1" / "snapshots" / "weights_0000001024.pt")

    done = [json.loads((out / s / "done.json").read_text()) for s in ("stage1", "stage2")]
    assert [(d["steps"], d["stopped_by"], d["bc_steps_run"]) for d in done] == [(1024, "steps", 384),
                                                                                (3072, "steps", 256)]
    card = (out / "CARD.md").read_text()
    assert f"`mats-ros train --out {out} --config {recipe}`" in card
    assert f"`mats-ros train --out {out} --config {recipe} --resume`" in card
    assert "| stage1 | fresh | window | 1 |" in card and "| stage2 | stage1 | centre | 2 |" in card
    assert "| 1,024 | 1,024 |" in card and "| 3,072 | 3,072 |" in card
    # the shipped files, from the last stage
    assert load_network(out / "costtracer.pt").config == NetworkConfig(filters=4, hidden=8)
    assert (out / "costtracer.npz").exists()
    assert len(_rows(out / "stage2" / "heldout.csv")) >= 2


def test_steps_is_exact_or_refused_with_the_nearest_valid_values(tmp_path, capsys):
    # the default recipe: one update is 8 x 16 x 64 = 8,192 agent-steps
    assert cli_main(["train", "--out", str(tmp_path / "a"), "--steps", "4000"]) == 2
    err = capsys.readouterr().err
    assert "--steps 4,000 cannot be honoured" in err and "8,192 agent-steps" in err
    assert "nearest valid: 16,384" in err  # two stages need one update each
    assert cli_main(["train", "--out", str(tmp_path / "a"), "--steps", "20000"]) == 2
    assert "nearest valid: 16,384 or 24,576" in capsys.readouterr().err
    # one config (the shipped stage-1 file): whole updates of 8,192
    assert cli_main(["train", "--out", str(tmp_path / "b"), "--config", str(WEIGHTS / "train_config_stage1.json"),
                     "--steps", "4000"]) == 2
    assert "nearest valid: 8,192" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()

    # a scaled recipe sums to exactly N in whole updates, in proportion to the recipe's stages
    default = load_recipe()
    for n in (16_384, 1_007_616, 24_969_216, 50_003_968):
        cfgs = scale_to_steps(default, n)
        assert sum(c.total_steps for c in cfgs) == n
        assert all(c.total_steps % 8192 == 0 and 0 < c.bc_steps <= c.total_steps for c in cfgs)
    one = scale_to_steps(default, 24_969_216)  # the recipe's own total: unchanged
    assert [(c.total_steps, c.bc_steps) for c in one] == [(10_788_864, 5_000_000), (14_180_352, 1_500_000)]
    half = scale_to_steps(default, 1317 * 8192)  # 1317 of the recipe's 3048 updates
    assert [c.total_steps // 8192 for c in half] == [569, 748]  # 1317 * 1317/3048 = 569.05
    assert half[0].bc_steps == round(611 * 569 / 1317) * 8192  # cloning keeps its share of the stage

    # and a run does exactly that many: 20 updates of the tiny recipe, split 5 + 15
    recipe = tmp_path / "tiny.json"
    recipe.write_text(json.dumps(TINY))
    assert cli_main(["train", "--out", str(tmp_path / "c"), "--config", str(recipe), "--steps", "1280",
                     "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [s["steps"] for s in summary["stages"]] == [320, 960]
    assert int(_rows(tmp_path / "c" / "stage2" / "log.csv")[-1]["steps"]) == 960


def test_minutes_split_between_stages_by_steps():
    default = load_recipe()
    plan = make_plan(default, minutes=108)
    s1, s2 = 10_788_864, 14_180_352
    assert [s["planned_minutes"] for s in plan["stages"]] == [round(108 * s1 / (s1 + s2), 3),
                                                             round(108 * s2 / (s1 + s2), 3)]
    # a stage gets what is left times its share of the steps left: stage 1 used 50 of 108 min
    assert stage_budget_minutes(108, 50 * 60, [s2]) == pytest.approx(58.0)
    assert stage_budget_minutes(120, 0, [1, 3]) == pytest.approx(30.0)
    assert 0 < stage_budget_minutes(10, 3600, [1]) < 1e-3  # spent: no update, but a budget (0 means none)
    with pytest.raises(ValueError, match="--minutes"):
        make_plan(default, minutes=0)


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = tuple(v) if isinstance(v, list) else v
    return out


#: Every difference between the default recipe and the shipped stage configs, and why.
INTENDED = {
    "stage1": {
        # the card's stage 1 was stopped by hand at 10,788,864 (the last row of train_log_stage1.csv);
        # its config's 40M / 100 min were caps that never bound. The recipe is defined in steps.
        "total_steps": (40_000_000, 10_788_864),
        "max_minutes": (100, 0),
    },
    "stage2": {
        # stopped by its 53-minute budget at 14,180,352 (last row of train_log_stage2.csv): in steps
        "total_steps": (40_000_000, 14_180_352),
        "max_minutes": (53, 0),
        # the hand-made path into runs/ct16 becomes init_from stage1 (the run's own stage-1 weights)
        "init_weights": ("runs/ct16/snapshots/weights_0010788864.pt", ""),
    },
}


def test_default_recipe_is_the_cards_recipe():
    recipe = load_recipe()
    plan = make_plan(recipe)
    assert [s.name for s in recipe.stages] == ["stage1", "stage2"]
    assert [s.init_from for s in recipe.stages] == ["", "stage1"]
    fields = set(_flat(TrainConfig().to_dict()))
    for i, stage in enumerate(plan["stages"], start=1):
        shipped = json.loads((WEIGHTS / f"train_config_stage{i}.json").read_text())
        a = _flat(TrainConfig.from_dict(shipped).to_dict())
        b = _flat(stage["config"])
        diff = {k: (a[k], b[k]) for k in fields if a[k] != b[k]}
        assert diff == INTENDED[stage["name"]]
        # the package's stage file names every field (a change of TrainConfig's defaults cannot
        # change the recipe unseen)
        raw = json.loads((ROOT / "mats_ros" / "policy" / "recipes" / "costtracer" / f"stage{i}.json").read_text())
        assert set(_flat(raw)) == fields
        # the steps are where the shipped logs end, and cloning ends after as many updates
        log = _rows(WEIGHTS / f"train_log_stage{i}.csv")
        assert int(log[-1]["steps"]) == stage["config"]["total_steps"]
        bc_updates = sum(r["phase"] == "bc" for r in log)
        assert bc_updates == -(-stage["config"]["bc_steps"] // 8192)
    assert plan["total_steps"] == 10_788_864 + 14_180_352


def test_recipe_errors_name_the_stage():
    bad = json.loads(json.dumps(TINY))
    bad["stages"][1]["config"]["total_steps"] = 1000
    with pytest.raises(ValueError, match=r"stage stage2: total_steps 1,000 is not a whole number of updates.*"
                                         r"nearest valid: 960 or 1,024"):
        recipe_from_dict(bad)
    bad = json.loads(json.dumps(TINY))
    bad["stages"][1]["init_from"] = "stage3"
    with pytest.raises(ValueError, match="stage stage2: init_from 'stage3' is not an earlier stage"):
        recipe_from_dict(bad)
    bad = json.loads(json.dumps(TINY))
    bad["stages"][0]["config"]["gama"] = 1
    with pytest.raises(ValueError, match="stage stage1: unknown TrainConfig field"):
        recipe_from_dict(bad)


def test_heldout_set_is_fixed_and_tells_a_trained_policy_from_an_untrained_one():
    torch.set_num_threads(1)
    held = HeldOutSet(HeldOutConfig(), obs_radius=5, normalisation="centre")
    shipped = load_network(WEIGHTS / "costtracer.pt")
    a, b = held.evaluate(shipped), held.evaluate(shipped)
    assert a == b and set(a) == {"random-24-20-0", "maze-25-2-0-loops20", "mean"}
    torch.manual_seed(0)
    untrained = held.evaluate(CostTracerNet(NetworkConfig(filters=16)))
    # measured: shipped 0.66 goals/step, a fresh network 0.02
    assert a["mean"] > 0.3 and untrained["mean"] < 0.1


def test_resume_drops_log_rows_written_after_the_checkpoint(tmp_path):
    """A kill between two checkpoints leaves log rows the checkpoint does not hold; the resumed
    run repeats those updates, so their stale rows go."""
    import shutil

    from mats_ros.policy.train import Trainer

    torch.set_num_threads(1)
    cfg = TrainConfig.from_dict({**_SMALL, "seed": 4, "total_steps": 128, "bc_steps": 64, "checkpoint_minutes": 60})
    Trainer(cfg, tmp_path, progress=False).run()  # updates 1-2, checkpoint at 128
    shutil.copy(tmp_path / "checkpoint.pt", tmp_path / "at128.pt")
    Trainer(TrainConfig.from_dict({**cfg.to_dict(), "total_steps": 192}), tmp_path, resume=True, progress=False).run()
    stale = _rows(tmp_path / "log.csv")[2]
    shutil.copy(tmp_path / "at128.pt", tmp_path / "checkpoint.pt")  # as if killed before the 192 checkpoint
    again = Trainer(TrainConfig.from_dict({**cfg.to_dict(), "total_steps": 256}), tmp_path, resume=True,
                    progress=False)
    assert again.steps == 128
    again.run()
    rows = _rows(tmp_path / "log.csv")
    assert [(int(r["update"]), int(r["steps"])) for r in rows] == [(1, 64), (2, 128), (3, 192), (4, 256)]
    assert rows[2] != stale  # update 3 was run again (a later wall clock, other samples)


def test_cli_neither_overwrites_a_run_nor_resumes_nothing(tmp_path, capsys):
    recipe = tmp_path / "tiny.json"
    recipe.write_text(json.dumps(TINY))
    assert cli_main(["train", "--out", str(tmp_path / "none"), "--resume"]) == 2
    assert "holds no run" in capsys.readouterr().err
    assert cli_main(["train", "--out", str(tmp_path / "none"), "--resume", "--config", str(recipe)]) == 2
    assert "holds no recipe run" in capsys.readouterr().err
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "plan.json").write_text(json.dumps(make_plan(recipe_from_dict(TINY), steps=1280)))
    assert cli_main(["train", "--out", str(tmp_path / "run"), "--config", str(recipe)]) == 2
    assert "already holds a recipe run" in capsys.readouterr().err
    # --resume keeps the plan: a different --steps or recipe is refused before anything runs
    assert cli_main(["train", "--out", str(tmp_path / "run"), "--resume", "--steps", "2560"]) == 2
    assert "cannot change it" in capsys.readouterr().err
    other = json.loads(json.dumps(TINY))
    other["stages"][1]["config"]["seed"] = 7
    (tmp_path / "other.json").write_text(json.dumps(other))
    assert cli_main(["train", "--out", str(tmp_path / "run"), "--resume", "--config", str(tmp_path / "other.json"),
                     "--steps", "1280"]) == 2
    assert "differ from" in capsys.readouterr().err
    assert not (tmp_path / "run" / "stage1").exists()


def test_a_resumed_run_is_bit_identical_to_an_uninterrupted_one(tmp_path):
    """The checkpoint holds the training worlds, so stopping (as a first SIGTERM does: after the
    update in progress) and resuming changes nothing: same log, same weights."""
    from mats_ros.policy.train import Trainer, clear_stop, request_stop

    torch.set_num_threads(1)
    base = {**_SMALL, "seed": 5, "bc_steps": 128, "checkpoint_minutes": 60}
    whole = Trainer(TrainConfig.from_dict({**base, "total_steps": 384}), tmp_path / "a", progress=False)
    whole.run()

    class StopAtUpdate3:
        def update(self, trainer, row):
            if trainer.updates == 3:
                request_stop()

        def close(self, trainer):
            pass

    first = Trainer(TrainConfig.from_dict({**base, "total_steps": 384}), tmp_path / "b", progress=False,
                    reporter=StopAtUpdate3())
    try:
        first.run()
    finally:
        clear_stop()
    assert (first.stopped_by, first.steps) == ("interrupted", 192)
    second = Trainer(TrainConfig.from_dict({**base, "total_steps": 384}), tmp_path / "b", resume=True, progress=False)
    assert second.steps == 192
    second.run()
    assert second.stopped_by == "steps"

    def rows(d):
        return [{k: v for k, v in r.items() if k not in ("wall_s", "perf/steps_per_s")} for r in _rows(d / "log.csv")]

    assert len(rows(tmp_path / "b")) == 6 and rows(tmp_path / "b") == rows(tmp_path / "a")
    for (k, p), q in zip(whole.net.state_dict().items(), second.net.state_dict().values()):
        assert torch.equal(p, q), k
    assert whole.rng.bit_generator.state == second.rng.bit_generator.state
