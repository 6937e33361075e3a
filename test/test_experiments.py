"""The experiment families: grids as documented, CSV + resume, statistics, plot."""

import csv
import math

import pytest

from mats_ros.eval import experiments as ex
from mats_ros.eval.experiments_cli import split_planners


def test_paper_grids():
    warehouse = ex.episodes("warehouse", ["mats-lp"])
    assert sorted({e.agents for e in warehouse}) == [32, 64, 96, 128, 160, 192]
    assert len(warehouse) == 6 * 10 and {e.steps for e in warehouse} == {512}
    random = ex.episodes("random", ["a", "b"])
    assert len({e.map for e in random}) == 40 and len(random) == 40 * 5 * 2 * 2
    mazes = ex.episodes("mazes", ["a"])
    assert {e.map.split("-")[1] for e in mazes} == {"10", "20", "30"}
    assert len({e.map for e in mazes}) == 150
    assert set(e.planner for e in ex.episodes("ablation", list(ex.ABLATION_PLANNERS))) == set(ex.ABLATION_PLANNERS)
    with pytest.raises(ValueError, match="unknown experiment family"):
        ex.episodes("moon", ["a"])


def test_planner_specs():
    assert split_planners("greedy,mats-lp:expansions=125;c_puct=3") == ["greedy", "mats-lp:expansions=125;c_puct=3"]
    s = ex.parse_planner("mats-lp@fast:expansions=125;c_puct=3")
    assert (s.label, s.name, s.options) == ("fast", "mats-lp", {"expansions": "125", "c_puct": "3"})
    assert ex.parse_planner("greedy").label == "greedy"
    with pytest.raises(ValueError, match="not key=value"):
        ex.parse_planner("mats-lp:expansions")


def test_mean_ci95_known_values():
    m, h = ex.mean_ci95([1.0, 2.0, 3.0])
    assert m == 2.0 and h == pytest.approx(4.302652729911275 / math.sqrt(3))
    assert ex.mean_ci95([5.0]) == (5.0, 0.0)


def test_quick_family_runs_writes_csv_resumes_and_plots(tmp_path):
    log = []
    path = ex.run_family("random", ["greedy"], tmp_path, quick=True, log=log.append)
    rows = ex.read_rows(path)
    assert len(rows) == len(ex.episodes("random", ["greedy"], quick=True)) == 8
    assert all(0.0 <= float(r["throughput"]) for r in rows) and {r["steps"] for r in rows} == {"64"}
    ex.run_family("random", ["greedy"], tmp_path, quick=True, log=log.append)   # resumes: nothing new
    assert len(ex.read_rows(path)) == 8
    assert "0 episodes to run" in log[-1]
    png = ex.plot(rows, tmp_path / "random.png", "random")
    assert png.stat().st_size > 1000
    summary = ex.summarize(rows)
    assert {s["group"] for s in summary} == {"10% obstacles", "30% obstacles"}
    assert all(s["episodes"] == 2 for s in summary)


def test_bad_csv_row_is_reported_with_its_line(tmp_path):
    p = tmp_path / "random.csv"
    with open(p, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=ex.CSV_FIELDS)
        w.writeheader()
        w.writerow({k: "1" for k in ex.CSV_FIELDS} | {"throughput": ""})
    with pytest.raises(ValueError, match=r"random.csv:2: row lacks throughput"):
        ex.read_rows(p)


def test_dense_family_grid_is_the_benchmarks_dense_instances():
    planners = ex.family_planners("dense")
    assert planners == ("mats-lp-lanes", "mats-lp-congestion", "mats-lp", "cost-tracer", "follower",
                        "follower-ct@follower-ct-la3:lookahead=3",
                        "follower-ct@follower-ct-la3-distilled:lookahead=3;weights=costtracer-distilled",
                        "follower-ct@follower-ct-la3-distilled-lanes4:lookahead=3;weights=costtracer-distilled;lanes=4")
    la3 = ex.parse_planner(planners[-3])
    assert (la3.label, la3.name, la3.options) == ("follower-ct-la3", "follower-ct", {"lookahead": "3"})
    distilled = ex.parse_planner(planners[-2])
    assert distilled.options == {"lookahead": "3", "weights": "costtracer-distilled"}
    lanes = ex.parse_planner(planners[-1])
    assert lanes.options == {"lookahead": "3", "weights": "costtracer-distilled", "lanes": "4"}
    eps = ex.episodes("dense", list(planners))
    assert len(eps) == (3 * 5 + 10 + 10) * 8 and {e.steps for e in eps} == {256}
    warehouse = [e for e in eps if e.map == "warehouse"]
    assert sorted({e.agents for e in warehouse}) == [96, 128, 192] and {e.seed for e in warehouse} == set(range(5))
    for prefix, group in (("scatter-", "random 17-21"), ("wallmaze-", "maze 17-21")):
        small = [e for e in eps if e.map.startswith(prefix)]
        assert len({e.map for e in small}) == 10 and {e.group for e in small} == {group}
        assert {e.agents for e in small} == {64} and {e.seed for e in small} == {0}
        assert {e.map.rsplit("-", 1)[1] for e in small} == {str(k) for k in range(10)}
        for e in small:
            sides = e.map.split("-")[1].split("x")
            assert all(17 <= int(s) <= 21 for s in sides)
    assert {e.planner for e in eps} == set(planners)


def test_dense_quick_runs_end_to_end(tmp_path):
    import argparse

    from mats_ros.eval import experiments_cli

    quick = ex.episodes("dense", ["greedy"], quick=True)
    assert [(e.group, e.agents, e.steps) for e in quick] == [
        ("warehouse 33x46", 96, 16), ("random 17-21", 64, 16), ("maze 17-21", 64, 16)]
    parser = argparse.ArgumentParser()
    experiments_cli.add_arguments(parser)
    args = parser.parse_args(["dense", "--quick", "--planners", "greedy,greedy@greedy-2", "--out", str(tmp_path)])
    assert experiments_cli.run(args) == 0
    rows = ex.read_rows(tmp_path / "dense.csv")
    assert len(rows) == 6 and {r["planner"] for r in rows} == {"greedy", "greedy-2"}
    assert {r["group"] for r in rows} == {"warehouse 33x46", "random 17-21", "maze 17-21"}
    assert all(float(r["throughput"]) >= 0.0 and r["steps"] == "16" for r in rows)
    assert (tmp_path / "dense.png").stat().st_size > 1000


def test_group_prefixes_run_part_of_a_family_and_the_rest_later_into_the_same_csv(tmp_path):
    log = []
    path = ex.run_family("dense", ["greedy"], tmp_path, quick=True, log=log.append, progress=False, groups=["maze"])
    assert [r["group"] for r in ex.read_rows(path)] == ["maze 17-21"]
    ex.run_family("dense", ["greedy"], tmp_path, quick=True, log=log.append, progress=False,
                  groups=["warehouse", "random"])
    assert sorted(r["group"] for r in ex.read_rows(path)) == ["maze 17-21", "random 17-21", "warehouse 33x46"]
    ex.run_family("dense", ["greedy"], tmp_path, quick=True, log=log.append, progress=False)  # all groups: all done
    assert log[-1].startswith("dense: 0 episodes to run (3 already in")
    with pytest.raises(ValueError, match="no group of 'dense' starts with 'city'; groups: 'maze 17-21'"):
        ex.run_family("dense", ["greedy"], tmp_path, quick=True, progress=False, groups=["city"])


def test_an_episode_stopped_part_way_resumes_from_its_checkpoint_into_the_same_row(tmp_path):
    from mats_ros.core.maps import load_map
    from mats_ros.eval.runner import run_episode

    episode = ex.Episode("dense", "warehouse 33x46", "warehouse", 16, 2, "mats-lp@small:expansions=20", 12)
    path = ex.checkpoint_path(tmp_path, episode)
    assert path.parent == tmp_path and path.name.startswith("warehouse-x16-s2-small-") and path.suffix == ".ckpt"
    other = ex.Episode("dense", "warehouse 33x46", "warehouse", 16, 2, "mats-lp@small:expansions=21", 12)
    assert ex.checkpoint_path(tmp_path, other) != path  # same label, other options: another file

    class Stop(Exception):
        pass

    def stop(t, steps, world):
        if t == 5:
            raise Stop

    with pytest.raises(Stop):  # what a killed worker leaves behind
        run_episode(load_map("warehouse"), 16, 2, "mats-lp", 12, {"expansions": 20}, checkpoint=path,
                    checkpoint_every_s=0, progress=stop)
    resumed = ex.run_one(episode, tmp_path)
    whole = ex.run_one(episode)
    assert not path.exists()
    keep = ("planner", "throughput", "goals_reached")
    assert {k: resumed[k] for k in keep} == {k: whole[k] for k in keep}


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_stop_signal_saves_the_running_episodes_and_the_same_call_finishes_them_into_the_same_rows(tmp_path, jobs):
    import os
    import signal
    import threading

    planners, groups = ["mats-lp@small:expansions=20"], ["warehouse", "random"][:jobs]  # about 5-10 s each
    before = signal.getsignal(signal.SIGTERM)
    timer = threading.Timer(3.0, os.kill, (os.getpid(), signal.SIGTERM))  # part-way through the episodes

    def start_timer(line):
        if line.startswith("dense:"):  # logged just before the episodes start
            timer.start()

    with pytest.raises(ex.ExperimentStopped) as stopped:
        ex.run_family("dense", planners, tmp_path / "run", quick=True, jobs=jobs, log=start_timer, progress=False,
                      groups=groups)
    assert signal.getsignal(signal.SIGTERM) is before  # the handlers are put back
    assert stopped.value.signum == signal.SIGTERM and stopped.value.written == 0
    assert stopped.value.saved and all(p.exists() and p.parent == tmp_path / "run" / "checkpoints"
                                       for p in stopped.value.saved)
    assert ex.read_rows(tmp_path / "run" / "dense.csv") == []

    ex.run_family("dense", planners, tmp_path / "run", quick=True, jobs=jobs, log=lambda s: None, progress=False,
                  groups=groups)
    ex.run_family("dense", planners, tmp_path / "whole", quick=True, jobs=jobs, log=lambda s: None, progress=False,
                  groups=groups, checkpoints=False)
    keep = ("map", "agents", "planner", "throughput", "goals_reached")
    rows = {d: sorted(tuple(r[k] for k in keep) for r in ex.read_rows(tmp_path / d / "dense.csv"))
            for d in ("run", "whole")}
    assert len(rows["run"]) == jobs and rows["run"] == rows["whole"]
    assert not any((tmp_path / "run" / "checkpoints").iterdir())


def test_heldout_family_is_ten_random_maps_disjoint_from_the_dense_and_tuning_maps():
    from mats_ros.core.maps import benchmark_random_name

    planners = ex.family_planners("heldout")
    assert [ex.parse_planner(p).label for p in planners] == [
        "mats-lp", "mats-lp-congestion-escape16", "follower-ct-la3-distilled", "mats-lp-congestion"]
    assert ex.parse_planner(planners[1]).options == {"escape_after": "16"}
    eps = ex.episodes("heldout", list(planners))
    assert len(eps) == 10 * 4 and {(e.agents, e.seed, e.steps) for e in eps} == {(64, 0, 256)}
    assert {e.group for e in eps} == {"random 17-21 held-out"}
    held = {e.map for e in eps}
    dense = {e.map for e in ex.episodes("dense", ["greedy"]) if e.map.startswith("scatter-")}
    tuning = {benchmark_random_name(s) for s in (10, 11, 12)}
    assert len(held) == 10 and not held & dense and not held & tuning
    assert {m.rsplit("-", 1)[1] for m in held} == {str(s) for s in range(13, 23)}
    assert [e.planner for e in eps[:10]] == ["mats-lp"] * 10   # slowest first: two workers end together
    quick = ex.episodes("heldout", ["greedy"], quick=True)
    assert [(e.map, e.steps) for e in quick] == [(benchmark_random_name(13), 16)]
