"""The planner registry and the one config helper every planner's options go through."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from typing import Optional

import pytest

from mats_ros.core.config import config_from_dict, parse_int_ranges
from mats_ros.core.maps import load_map
from mats_ros.core.observation import Observation
from mats_ros.eval.experiments import parse_planner
from mats_ros.planning.mats_lp import config_from_options
from mats_ros.planning.mcts import MatsLpConfig
from mats_ros.planning.registry import make_planner

OBS = Observation(0, 0, (0, 0), (7, 7), 0, (), 5)


def test_registering_a_planner_before_the_first_lookup_keeps_the_built_in_ones():
    # a fresh interpreter: the registry is process state, and the bug needs a register() first
    code = ("from mats_ros.planning import registry\n"
            "registry.register('mine', 'a test planner')(lambda *a, **k: None)\n"
            "print(' '.join(sorted(registry.planner_names())))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    names = done.stdout.split()
    assert {"mine", "greedy", "cost-tracer", "mats-lp", "mats-lp-no-proximal", "mats-lp-random-policy"} <= set(names)


def test_an_experiment_spec_passes_cost_tracer_options_as_strings():
    spec = parse_planner("cost-tracer:temperature=0.5,sample=false")
    assert spec.options == {"temperature": "0.5", "sample": "false"}
    planner = make_planner(spec.name, load_map("random-8-0-0"), 0, spec.options)
    assert planner.config.temperature == 0.5 and planner.config.sample is False
    with pytest.raises(ValueError, match=r"cost-tracer.temperature: cannot read 'warm' as float"):
        make_planner("cost-tracer", load_map("random-8-0-0"), 0, {"temperature": "warm"})
    with pytest.raises(ValueError, match="must be a positive number"):
        make_planner("cost-tracer", load_map("random-8-0-0"), 0, {"temperature": "-1"})


@dataclass(frozen=True)
class Example:
    count: int = 1
    rate: float = 0.5
    flag: bool = True
    name: str = "a"
    limit: Optional[float] = None

    def __post_init__(self):
        if self.count > 10 * self.rate + 100:
            raise ValueError("Example.count too large for rate")


def test_config_from_dict_reads_strings_as_the_declared_types():
    got = config_from_dict(Example, {"count": " 7", "rate": "2", "flag": "off", "name": "none", "limit": "null"},
                           "example")
    assert got == Example(7, 2.0, False, "none", None)  # a str field keeps "none"; Optional reads it as None
    assert config_from_dict(Example, {"limit": "1e3", "count": 3}, "example") == Example(3, limit=1000.0)
    assert config_from_dict(Example, {"rate": "9"}, "example", base=Example(count=4)) == Example(4, 9.0)


@pytest.mark.parametrize("values, message", [
    ({"cuont": 1}, "example: unknown config key(s) cuont; known: count, extra, flag, limit, name, rate"),
    ({"count": "1.5"}, "example.count: cannot read '1.5' as int"),
    ({"flag": "maybe"}, "example.flag: cannot read 'maybe' as bool"),
    ({"limit": "lots"}, "example.limit: cannot read 'lots' as float or none"),
    ({"count": "500"}, "Example.count too large for rate"),  # the dataclass's own cross-field check
])
def test_config_from_dict_names_the_bad_key(values, message):
    with pytest.raises(ValueError) as err:
        config_from_dict(Example, values, "example", extra=("extra",))
    assert str(err.value) == message


def test_ranges_of_robots_maps_and_seeds_read_in_the_order_given():
    assert parse_int_ranges("0-3,7", "--robots") == [0, 1, 2, 3, 7]
    assert parse_int_ranges("13-15, 2", "--maps") == [13, 14, 15, 2]
    assert parse_int_ranges("5", "--seeds") == [5]


@pytest.mark.parametrize("spec, message", [("3-1", "bad range '3-1'"), ("a", "bad range 'a'"), ("", "bad range ''"),
                                           ("-2", "bad range '-2'"), ("0-2,2", "lists a number twice")])
def test_a_bad_range_is_refused_naming_the_option_and_the_part(spec, message):
    with pytest.raises(ValueError, match=f"--seeds: .*{message}"):
        parse_int_ranges(spec, "--seeds")


def test_mats_lp_options_go_through_the_same_helper():
    c = config_from_options({"expansions": "125", "tree": "python", "cycle_breaking": "0"})
    assert (c.expansions, c.tree, c.cycle_breaking) == (125, "python", 0)
    assert MatsLpConfig.from_dict({"time_budget_ms": "none"}).time_budget_ms is None
    with pytest.raises(ValueError, match="known: .*weights"):
        config_from_options({"weigths": "x"})


def test_planners_of_one_process_share_one_evaluator_and_one_context_per_map():
    from mats_ros.core.distances import CostToGo
    from mats_ros.planning.shared import MAX_OWNERS, map_memo

    grid = load_map("random-8-0-0")
    ctg = CostToGo(grid)
    a, b = (make_planner("cost-tracer", grid, i, {}, cost_to_go=ctg) for i in range(2))
    m = make_planner("mats-lp", grid, 0, {"expansions": 2}, cost_to_go=ctg)
    assert a.evaluator is b.evaluator is m.evaluator  # the shipped weights, "auto" runtime, loaded once
    assert a._context(OBS) is b._context(OBS)
    assert make_planner("mats-lp", grid, 1, {}, cost_to_go=ctg).map_ctx is m.map_ctx
    # the memo is by identity: an equal-looking new map gets its own; old owners are dropped
    other = load_map("random-8-0-0")
    assert map_memo(other, ("x",), object) is not map_memo(grid, ("x",), object)
    assert map_memo(grid, ("x",), object) is map_memo(grid, ("x",), object)
    for _ in range(MAX_OWNERS):
        map_memo(object(), ("x",), object)
    first = map_memo(grid, ("x",), object)
    assert map_memo(grid, ("x",), object) is first
