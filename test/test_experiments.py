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
