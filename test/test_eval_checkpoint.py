"""Episode checkpoints: a run stopped part-way and resumed in a fresh state ends exactly as the
same run uninterrupted; a checkpoint of another episode, other code or a damaged or hostile file
is refused by name."""

from __future__ import annotations

import io
import json
import os
import pickle
import subprocess
import sys
import zlib

import numpy as np
import pytest

from mats_ros.core.maps import load_map
from mats_ros.eval import checkpoint as ckpt
from mats_ros.eval.runner import run_episode


class Stop(Exception):
    pass


def stop_at(t_stop: int):
    def progress(t, steps, world):
        if t == t_stop:
            raise Stop
    return progress


def stopped_run(tmp_path, grid, agents, seed, planner, steps, config, t_stop, record=False):
    """The checkpoint a run leaves when it is stopped after step ``t_stop`` (saving every step)."""
    path = tmp_path / "episode.ckpt"
    with pytest.raises(Stop):
        run_episode(grid, agents, seed, planner, steps, config, record=record, progress=stop_at(t_stop),
                    checkpoint=path, checkpoint_every_s=0)
    assert path.exists()
    return path


def run_in_two_parts(tmp_path, grid, agents, seed, planner, steps, config, t_stop):
    path = stopped_run(tmp_path, grid, agents, seed, planner, steps, config, t_stop, record=True)
    resumed = run_episode(grid, agents, seed, planner, steps, config, record=True, checkpoint=path)
    assert not path.exists(), "a finished episode removes its checkpoint"
    return resumed


@pytest.mark.parametrize("planner, config", [
    ("mats-lp", {"expansions": 30}),
    ("mats-lp-lanes", {"expansions": 30, "escape_after": 4, "parked_after": 2}),
    ("follower-ct", {"lookahead": 3, "weights": "costtracer-distilled"}),
    ("cost-tracer", None),
    ("follower", {"parked_after": 2}),
])
def test_a_resumed_episode_ends_as_the_uninterrupted_one(tmp_path, planner, config):
    grid = load_map("warehouse")
    whole = run_episode(grid, 24, 3, planner, 14, config, record=True)
    resumed = run_in_two_parts(tmp_path, grid, 24, 3, planner, 14, config, t_stop=6)
    np.testing.assert_array_equal(resumed.positions, whole.positions)
    assert (resumed.throughput, resumed.goals_reached, resumed.cycles_broken, resumed.escapes) == \
        (whole.throughput, whole.goals_reached, whole.cycles_broken, whole.escapes)


def test_a_checkpoint_resumes_in_another_process(tmp_path):
    grid = load_map("random-20-20-0")
    path = stopped_run(tmp_path, grid, 12, 1, "mats-lp", 10, {"expansions": 20}, t_stop=4)
    code = ("import sys, json; from pathlib import Path; from mats_ros.core.maps import load_map; "
            "from mats_ros.eval.runner import run_episode; "
            "r = run_episode(load_map('random-20-20-0'), 12, 1, 'mats-lp', 10, {'expansions': 20}, "
            "checkpoint=Path(sys.argv[1])); print(json.dumps([r.throughput, r.goals_reached]))")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True)
    whole = run_episode(grid, 12, 1, "mats-lp", 10, {"expansions": 20})
    assert out.stdout.strip() == f"[{whole.throughput}, {whole.goals_reached}]"


def test_the_evaluator_and_the_map_are_saved_by_name_not_copied(tmp_path):
    grid = load_map("warehouse")
    path = stopped_run(tmp_path, grid, 8, 0, "mats-lp", 6, {"expansions": 10}, t_stop=2)
    header, body = ckpt.read_header(path)
    assert header["map"] == "warehouse" and header["agents"] == 8 and header["code"] == ckpt.code_digest()
    raw = zlib.decompress(body)
    assert b"InferenceSession" not in raw and b"Evaluator" not in raw and b"GridMap" not in raw
    assert b"costtracer.onnx" in raw  # the evaluator by its shipped file's name


@pytest.mark.parametrize("change, field", [
    ({"seed": 1}, "seed"), ({"planner_config": {"expansions": 11}}, "planner_config"), ({"agents": 9}, "agents"),
])
def test_a_checkpoint_of_another_episode_is_refused_naming_the_field(tmp_path, change, field):
    grid = load_map("warehouse")
    path = stopped_run(tmp_path, grid, 8, 0, "mats-lp", 6, {"expansions": 10}, t_stop=2)
    args = {"agents": 8, "seed": 0, "planner_config": {"expansions": 10}, **change}
    with pytest.raises(ValueError, match=f"checkpoint of another episode or code .*{field}: checkpoint"):
        run_episode(grid, args["agents"], args["seed"], "mats-lp", 6, args["planner_config"], checkpoint=path)
    assert path.exists(), "a refused checkpoint is kept"


def test_a_checkpoint_of_other_behaviour_code_is_refused(tmp_path, monkeypatch):
    grid = load_map("warehouse")
    path = stopped_run(tmp_path, grid, 8, 0, "greedy", 6, None, t_stop=2)
    monkeypatch.setattr(ckpt, "code_digest", lambda: "0123456789abcdef")
    with pytest.raises(ValueError, match="code: checkpoint '[0-9a-f]{16}', this run '0123456789abcdef'"):
        run_episode(grid, 8, 0, "greedy", 6, None, checkpoint=path)


def test_a_damaged_or_foreign_file_is_refused_by_name(tmp_path):
    grid = load_map("warehouse")
    path = tmp_path / "episode.ckpt"
    path.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a mats_ros episode checkpoint"):
        run_episode(grid, 8, 0, "greedy", 6, None, checkpoint=path)
    header = ckpt.episode_header(grid, 8, 0, "greedy", 6, None, 5)
    head = json.dumps(header, sort_keys=True).encode()
    path.write_bytes(ckpt.MAGIC + len(head).to_bytes(4, "big") + head + b"\x00garbage")
    with pytest.raises(ValueError, match="damaged checkpoint"):
        run_episode(grid, 8, 0, "greedy", 6, None, checkpoint=path)


class Payload:
    def __reduce__(self):
        return (os.system, ("echo pwned > pwned.txt",))


def test_the_unpickler_admits_no_function_outside_an_episodes_state(tmp_path):
    grid = load_map("warehouse")
    header = ckpt.episode_header(grid, 8, 0, "greedy", 6, None, 5)
    path = tmp_path / "episode.ckpt"
    ckpt.save_checkpoint(path, header, Payload(), grid, None)
    with pytest.raises(pickle.UnpicklingError, match="not part of an episode's state"):
        ckpt.load_checkpoint(path, header, grid, None)
    # a mats_ros function is refused too: only classes of state are admitted
    buf = io.BytesIO()
    pickle.Pickler(buf, protocol=5).dump(load_map)
    with pytest.raises(pickle.UnpicklingError, match="mats_ros.core.maps.load_map"):
        ckpt._Unpickler(io.BytesIO(buf.getvalue()), grid, None).load()
    assert not (tmp_path / "pwned.txt").exists() and not os.path.exists("pwned.txt")


def test_the_status_of_a_checkpoint_is_its_episode_and_how_far_it_got(tmp_path, monkeypatch, capsys):
    from mats_ros.eval.experiments_cli import show_status

    grid = load_map("warehouse")
    seen = {}

    def stop_after_4(t, steps, world):
        if t == 4:
            seen.update(goals=world.total_reached)
            raise Stop

    path = tmp_path / "checkpoints" / "episode.ckpt"
    with pytest.raises(Stop):
        run_episode(grid, 12, 1, "cost-tracer", 9, None, progress=stop_after_4, checkpoint=path, checkpoint_every_s=0)
    status = ckpt.checkpoint_status(path)
    assert {k: status[k] for k in ("map", "agents", "seed", "planner", "steps", "resumes", "step", "goals")} == {
        "map": "warehouse", "agents": 12, "seed": 1, "planner": "cost-tracer", "steps": 9, "resumes": True,
        "step": 4, "goals": seen["goals"]}
    assert status["cpu_s"] > 0.0
    assert show_status(tmp_path / "checkpoints") == 0
    assert f"episode.ckpt: warehouse x12 seed 1 cost-tracer: step 4/9, {seen['goals']} goals" in capsys.readouterr().out

    monkeypatch.setattr(ckpt, "code_digest", lambda: "0123456789abcdef")
    status = ckpt.checkpoint_status(path)
    assert not status["resumes"] and "step" not in status and "this checkout 0123456789abcdef" in status["reason"]
    (tmp_path / "checkpoints" / "junk.ckpt").write_bytes(b"not a checkpoint")
    assert show_status(tmp_path / "checkpoints") == 2
    captured = capsys.readouterr()
    assert "episode.ckpt: warehouse x12 seed 1 cost-tracer: will be refused, made by other behaviour code" in captured.out
    assert "junk.ckpt: not a mats_ros episode checkpoint" in captured.err
    assert show_status(tmp_path / "nothing") == 0
    assert "no episode saved part-way" in capsys.readouterr().out
