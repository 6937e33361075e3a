"""The fleet's message contract and step protocol, without DDS (plain pytest, no rclpy)."""

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from mats_ros.core.maps import load_map, parse_pogema_text
from mats_ros.eval.runner import planner_rng, run_episode
from mats_ros.planning.registry import make_planner
from mats_ros.ros import codecs, map_codec
from mats_ros.ros.coordinator import FleetCoordinator
from mats_ros.ros.dds import PROFILE_NAME, fastdds_profile_xml, run_env
from mats_ros.ros.fleet_adapter import FleetAdapter, SimulatedFleet
from mats_ros.ros.fleet_processes import default_processes, split_robots
from mats_ros.ros.scenario import Scenario
from mats_ros.ros.schemas import load_schema, validator
from mats_ros.ros.step_collector import StepCollector


def move(robot, step, action, **extra):
    return json.dumps({"schema": "mats_ros/move", "version": 1, "robot": robot, "step": step, "action": action, **extra})


# ----------------------------------------------------------------------------- schemas and codecs

@pytest.mark.parametrize("kind", ["observation", "goal_assignment", "move", "fleet_metrics"])
def test_every_schema_is_versioned_and_its_examples_validate(kind):
    doc = load_schema(kind)
    assert doc["properties"]["schema"]["const"] == f"mats_ros/{kind}"
    assert doc["properties"]["version"]["const"] == 1
    for example in doc.get("examples", []):
        assert validator(kind).is_valid(example)


def test_observation_round_trips_and_validates():
    world = SimulatedFleet(load_map("warehouse"), 12, 4, 8).world
    for obs in world.observe():
        text = codecs.encode_observation(obs, deadline_s=1.0)
        assert validator("observation").is_valid(json.loads(text))
        assert codecs.decode_observation(text, obs.robot, world.grid) == obs


def test_observation_for_another_robot_or_off_the_map_is_rejected():
    world = SimulatedFleet(load_map("random-8-0-0"), 2, 0, 8).world
    obs = world.observe()[0]
    text = codecs.encode_observation(obs)
    assert codecs.decode_observation(text, 1).reason == "wrong_robot"
    off = json.loads(text)
    off["goal"] = [8, 0]
    r = codecs.decode_observation(json.dumps(off), 0, world.grid)
    assert (r.reason, r.field) == ("out_of_range", "goal")


@pytest.mark.parametrize("text, reason, field", [
    ("{", "malformed_json", ""),
    ("", "malformed_json", ""),
    ('{"schema":"mats_ros/move","version":1,"robot":1,"step":0,"action":1,"decision_ms":NaN}', "malformed_json", ""),
    ("[" * 3000, "malformed_json", ""),
    ("[1, 2]", "not_an_object", ""),
    ("null", "not_an_object", ""),
    ("x" * 5000, "oversize", ""),
    ('{"version":1,"robot":1,"step":0,"action":1}', "wrong_schema", "schema"),
    ('{"schema":"mats_ros/observation","version":1,"robot":1,"step":0,"action":1}', "wrong_schema", "schema"),
    ('{"schema":"mats_ros/move","version":2,"robot":1,"step":0,"action":1}', "wrong_version", "version"),
    ('{"schema":"mats_ros/move","version":true,"robot":1,"step":0,"action":1}', "wrong_version", "version"),
    ('{"schema":"mats_ros/move","version":1,"robot":1,"step":0}', "missing_field", "action"),
    (move(1, 0, 1, speed=2), "unexpected_field", "speed"),
    (move(1, 0, "up"), "wrong_type", "action"),
    (move(1, 1.5, 1), "wrong_type", "step"),
    (move("1", 0, 1), "wrong_type", "robot"),
    (move(1, 0, True), "wrong_type", "action"),
    (move(1, -1, 1), "out_of_range", "step"),
    (move(1, 0, 1, decision_ms=-3), "out_of_range", "decision_ms"),
    (move(1, 0, 1, expansions=-1), "out_of_range", "expansions"),
    (move(1, 0, 1, expansions=2.5), "wrong_type", "expansions"),
    (move(1, 0, 1, expansions="7"), "wrong_type", "expansions"),
    (move(1, 0, 1, budget_ms=-0.5), "out_of_range", "budget_ms"),
    (move(1, 0, 1, budget_ms="10"), "wrong_type", "budget_ms"),
    (move(1, 0, 5), "illegal_action", "action"),
    (move(1, 0, -1), "illegal_action", "action"),
])
def test_bad_move_payloads_are_rejected_naming_reason_and_field(text, reason, field):
    r = codecs.decode_move(text)
    assert isinstance(r, codecs.Rejection)
    assert (r.reason, r.field) == (reason, field)
    assert r.reason in codecs.REASONS


def test_a_move_round_trips():
    assert codecs.decode_move(codecs.encode_move(3, 12, 4, 0.25)) == codecs.Move(3, 12, 4, 0.25)
    assert codecs.decode_move(move(3, 12, 0)) == codecs.Move(3, 12, 0, None)
    full = codecs.encode_move(3, 12, 4, decision_ms=9.5, expansions=180, budget_ms=10.0)
    assert json.loads(full)["expansions"] == 180 and json.loads(full)["budget_ms"] == 10.0
    assert codecs.decode_move(full) == codecs.Move(3, 12, 4, 9.5, expansions=180, budget_ms=10.0)
    assert "expansions" not in codecs.encode_move(3, 12, 4, 9.5) and "budget_ms" not in codecs.encode_move(3, 12, 4)


# ----------------------------------------------------------------------------- step collection

def test_collector_accepts_one_move_per_robot_for_the_open_step_only():
    c = StepCollector(3, deadline_s=0)
    assert c.offer(0, move(0, 0, 1), now=0.0).reason == "future_step"  # nothing open yet
    c.open(0, now=10.0)
    assert c.offer(0, move(0, 0, 1), now=10.1) == codecs.Move(0, 0, 1)
    assert c.offer(0, move(0, 0, 2), now=10.2).reason == "duplicate_move"
    assert c.offer(1, move(7, 0, 2), now=10.2).reason == "unknown_robot"
    assert c.offer(1, move(2, 0, 2), now=10.2).reason == "wrong_robot"
    assert c.offer(1, move(1, 1, 2), now=10.2).reason == "future_step"
    assert not c.ready(now=1e9)  # deadline 0: waits forever
    assert c.offer(2, move(2, 0, 3), now=10.3) == codecs.Move(2, 0, 3)
    assert c.offer(1, move(1, 0, 4), now=10.4) == codecs.Move(1, 0, 4)
    assert c.ready(now=10.4)
    closed = c.close()
    assert closed.actions.tolist() == [1, 4, 3] and closed.missed == ()
    assert closed.response_ms == pytest.approx((100.0, 300.0, 400.0))
    c.open(1, now=11.0)
    assert c.offer(0, move(0, 0, 2), now=11.1).reason == "stale_step"


def test_a_byte_identical_copy_of_an_accepted_move_changes_nothing_and_is_not_rejected():
    c = StepCollector(2, deadline_s=0)
    c.open(0, now=0.0)
    assert c.offer(0, move(0, 0, 1), now=0.1) == codecs.Move(0, 0, 1)
    assert c.offer(0, move(0, 0, 1), now=0.2) == codecs.Move(0, 0, 1)  # re-sent: the same move back
    assert c.offer(1, move(0, 0, 1), now=0.2).reason == "wrong_robot"  # a copy on another topic is not
    assert c.answered == 1 and not c.ready(now=1e9) and c.resent == 1
    assert c.offer(1, move(1, 0, 3), now=0.3) == codecs.Move(1, 0, 3)
    closed = c.close()
    assert closed.actions.tolist() == [1, 3] and closed.response_ms == pytest.approx((100.0, 300.0))
    c.open(1, now=1.0)
    assert c.offer(1, move(1, 0, 3), now=1.1) == codecs.Move(1, 0, 3)  # a copy that crossed the close
    assert c.offer(1, move(1, 0, 4), now=1.1).reason == "stale_step"  # not a copy: stale
    assert c.answered == 0 and c.resent == 2
    c.close()
    c.open(2, now=2.0)
    assert c.offer(1, move(1, 0, 3), now=2.1).reason == "stale_step"  # two steps back: stale


def test_collector_deadline_makes_missing_robots_wait():
    c = StepCollector(4, deadline_s=0.5)
    c.open(5, now=100.0)
    c.offer(1, move(1, 5, 2, decision_ms=1.5), now=100.1)
    assert not c.ready(now=100.49)
    assert c.ready(now=100.5)
    closed = c.close()
    assert closed.actions.tolist() == [0, 2, 0, 0]
    assert closed.missed == (0, 2, 3)
    assert closed.decision_ms == (1.5,)


def test_a_move_after_its_deadline_is_late_once_then_stale():
    c = StepCollector(2, deadline_s=0.5)
    c.open(0, now=0.0)
    c.offer(0, move(0, 0, 1), now=0.1)
    assert c.ready(now=0.6)
    assert c.close().missed == (1,)
    c.open(1, now=0.6)
    assert c.offer(1, move(1, 0, 2), now=0.7).reason == "late_move"
    assert c.offer(1, move(1, 0, 2), now=0.7).reason == "stale_step"  # only once
    assert c.offer(0, move(0, 0, 2), now=0.7).reason == "stale_step"  # robot 0 was not late
    assert c.answered == 0


def test_collector_rejects_a_bad_deadline():
    with pytest.raises(ValueError, match="deadline_s"):
        StepCollector(2, deadline_s=-1)


# ----------------------------------------------------------------------------- coordinator = in-process runner

def _drive(coordinator, planners, hostile=()):
    """Run the coordinator to the end, answering each observation like a planner node would."""
    now = 0.0
    while not coordinator.done:
        out = coordinator.begin_step(now)
        for make_text in hostile:
            for robot in range(len(planners)):
                assert isinstance(coordinator.offer(robot, make_text(robot), now), codecs.Rejection)
        for robot, text in reversed(out.observations):
            obs = codecs.decode_observation(text, robot)
            coordinator.offer(robot, codecs.encode_move(robot, obs.step, planners[robot].act(obs)), now)
        assert coordinator.ready(now)
        coordinator.finish_step(now)
        now += 1.0


def test_coordinator_over_the_simulator_reproduces_run_episode():
    grid, n, seed, steps = load_map("random-16-20-3"), 10, 3, 40
    fleet = SimulatedFleet(grid, n, seed, steps)
    assert isinstance(fleet, FleetAdapter)
    coordinator = FleetCoordinator(fleet, steps, deadline_s=0)
    planners = [make_planner("greedy", grid, i, {}, planner_rng(seed, i)) for i in range(n)]
    hostile = [lambda r: move(r, 999, 1), lambda r: "{", lambda r: move(99, 0, 1), lambda r: move((r + 1) % n, 0, 1)]
    _drive(coordinator, planners, hostile)
    reference = run_episode(grid, n, seed, "greedy", steps, record=True)
    assert np.array_equal(np.stack(coordinator.trajectory), reference.positions)
    summary = coordinator.summary()
    assert summary["goals_reached"] == reference.goals_reached
    assert summary["throughput"] == pytest.approx(reference.throughput)
    assert summary["rejected"] == {"future_step": steps * n, "malformed_json": steps * n, "unknown_robot": steps * n,
                                   "wrong_robot": steps * n}
    assert summary["missed_moves"] == 0 and summary["final"] is True
    assert validator("fleet_metrics").is_valid(json.loads(coordinator.metrics_json(final=True)))


def test_goal_assignments_go_out_at_the_start_and_when_a_goal_changes():
    grid = parse_pogema_text("....\n....")
    fleet = SimulatedFleet(grid, 2, 0, 20)
    coordinator = FleetCoordinator(fleet, 20, deadline_s=0)
    first = coordinator.begin_step(0.0)
    assert [r for r, _ in first.goals] == [0, 1]
    g = json.loads(first.goals[0][1])
    assert g["goal"] == list(fleet.world.goals[0]) and g["goal_index"] == 0 and g["step"] == 0
    planners = [make_planner("greedy", grid, i, {}, planner_rng(0, i)) for i in range(2)]
    changed = []
    while True:
        for robot, text in first.observations:
            obs = codecs.decode_observation(text, robot)
            coordinator.offer(robot, codecs.encode_move(robot, obs.step, planners[robot].act(obs)), 0.0)
        before = fleet.world.goals_reached.copy()
        coordinator.finish_step(0.0)
        reached = np.flatnonzero(fleet.world.goals_reached != before).tolist()
        if coordinator.done:
            break
        first = coordinator.begin_step(0.0)
        assert [r for r, _ in first.goals] == reached
        changed += reached
    assert changed, "some robot should reach a goal on a 2x4 map in 20 steps"


# ----------------------------------------------------------------------------- scenario, map, DDS environment

def test_scenario_validation_names_the_key(tmp_path):
    with pytest.raises(ValueError, match="robots"):
        Scenario(robots=0)
    with pytest.raises(ValueError, match="deadline_s"):
        Scenario(deadline_s=-0.5)
    with pytest.raises(ValueError, match="planner_config"):
        Scenario(planner_config="[1]")
    with pytest.raises(ValueError, match="unknown scenario parameter.*speed"):
        Scenario.from_params({"speed": 3})
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    robots: many\n")
    with pytest.raises(ValueError, match=r"bad\.yaml: robots"):
        Scenario.from_yaml(bad)


def test_scenario_yaml_round_trip_and_int_deadline(tmp_path):
    s = Scenario(map="maze-17-1-2", robots=5, seed=9, steps=33, deadline_s=0, planner_config={"a": 1})
    path = tmp_path / "s.yaml"
    path.write_text(s.to_yaml())
    assert Scenario.from_yaml(path) == s
    path.write_text("world_simulator:\n  ros__parameters:\n    deadline_s: 2\n")
    assert Scenario.from_yaml(path).deadline_s == 2.0


def test_occupancy_grid_layout_is_row_major_row_col():
    grid = parse_pogema_text("#..\n..#")
    cells = map_codec.grid_to_cells(grid)
    assert cells == [100, 0, 0, 0, 0, 100]
    back = map_codec.cells_to_grid(2, 3, cells)
    assert np.array_equal(back.obstacles, grid.obstacles)
    with pytest.raises(ValueError, match="data has 5 cells"):
        map_codec.cells_to_grid(2, 3, cells[:5])


def test_dds_profile_is_udp_only_on_loopback():
    root = ET.fromstring(fastdds_profile_xml(48))
    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    assert [e.text for e in root.findall(".//d:transport_descriptor/d:type", ns)] == ["UDPv4"]
    assert [e.text for e in root.findall(".//d:interfaceWhiteList/d:address", ns)] == ["127.0.0.1"]
    assert root.find(".//d:maxInitialPeersRange", ns).text == "48"
    assert root.find(".//d:useBuiltinTransports", ns).text == "false"
    assert root.find(f".//d:participant[@profile_name='{PROFILE_NAME}']", ns).get("is_default_profile") == "true"
    env = run_env(16, "/tmp/x", "/tmp/p.xml", base={"ROS_LOCALHOST_ONLY": "1"})
    assert env["ROS_DOMAIN_ID"] == "16" and "ROS_LOCALHOST_ONLY" not in env
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/tmp/p.xml"
    assert run_env(3, "/tmp/x", None, base={})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_robots_split_into_contiguous_blocks():
    assert split_robots(10, 3) == [(0, 3), (4, 6), (7, 9)]
    assert split_robots(1, 1) == [(0, 0)]
    with pytest.raises(ValueError, match="processes"):
        split_robots(2, 3)
    # one process per core, at most one per robot, one per 256 robots at least
    assert default_processes(1, cores=2) == 1 and default_processes(8, cores=2) == 2
    assert default_processes(128, cores=2) == 2 and default_processes(1024, cores=2) == 4
    assert default_processes(64, cores=8) == 8 and default_processes(64, cores=64) == 31


def test_plain_modules_import_without_rclpy():
    code = ("import sys; sys.modules['rclpy'] = None\n"
            "import mats_ros.ros.codecs, mats_ros.ros.step_collector, mats_ros.ros.coordinator, "
            "mats_ros.ros.metrics, mats_ros.ros.fleet_adapter, mats_ros.ros.scenario, mats_ros.ros.map_codec, "
            "mats_ros.ros.dds, mats_ros.ros.fleet_processes, mats_ros.ros.fleet_cli, mats_ros.ros.input_gate, "
            "mats_ros.ros.writer_watch")
    subprocess.run([sys.executable, "-c", code], check=True)


# ----------------------------------------------------------------------------- the fast observation check

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_json_scalar = st.one_of(st.none(), st.booleans(), st.integers(-3, 40), st.floats(-2, 40, allow_nan=False),
                         st.text(max_size=3))
_json_any = st.recursive(_json_scalar, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                               st.dictionaries(st.text(max_size=3), inner, max_size=3)),
                         max_leaves=6)
def _mostly(valid):
    return st.one_of(valid, valid, valid, _json_any)


_cell = _mostly(st.lists(st.integers(0, 40), min_size=2, max_size=2))
_required = {
    "robot": _mostly(st.integers(0, 9)), "step": _mostly(st.integers(0, 9)), "position": _cell, "goal": _cell,
    "goal_index": _mostly(st.integers(0, 9)), "obs_radius": _mostly(st.integers(1, 6)),
    "others": _mostly(st.lists(_mostly(st.fixed_dictionaries({"position": _cell, "goal": _cell})), max_size=3)),
}
_optional = {"deadline_s": _mostly(st.floats(0, 5)), "extra": _json_any}


@settings(max_examples=400, deadline=None)
@given(body=st.fixed_dictionaries(_required, optional=_optional))
def test_the_fast_observation_check_never_accepts_what_the_schema_rejects(body):
    payload = {"schema": "mats_ros/observation", "version": 1, **body}
    if codecs._observation_ok(payload):
        assert validator("observation").is_valid(payload)
    else:
        assert isinstance(codecs.decode("observation", json.dumps(payload)), (dict, codecs.Rejection))


def test_the_fast_observation_check_accepts_real_observations():
    from hypothesis import find

    # the property above is not vacuous: its strategy does produce payloads the fast check accepts
    find(st.fixed_dictionaries(_required, optional=_optional),
         lambda b: codecs._observation_ok({"schema": "mats_ros/observation", "version": 1, **b}))
    world = SimulatedFleet(load_map("warehouse"), 64, 1, 8).world
    assert all(codecs._observation_ok(json.loads(codecs.encode_observation(o, 0.5))) for o in world.observe())


def test_launch_file_groups_robots_into_planner_processes(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "launch" / "fleet.launch.py"
    spec = importlib.util.spec_from_file_location("fleet_launch", path)
    launch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch)  # launch/launch_ros are imported only inside its functions
    assert launch.planner_blocks(33, 16) == [(0, 15), (16, 31), (32, 32)]
    assert launch.scenario_overrides({"planner": "mats-lp", "seed": "3", "steps": "", "deadline": "0.5"}) == {
        "planner": "mats-lp", "seed": 3, "deadline_s": 0.5}
    with pytest.raises(ValueError, match="seed:='x' is not a int"):
        launch.scenario_overrides({"seed": "x"})
    assert launch.planner_blocks(3, 1) == [(0, 0), (1, 1), (2, 2)]
    params = tmp_path / "p.yaml"
    params.write_text(Scenario(robots=48).to_yaml())
    assert launch.robots_in(str(params)) == 48
    demo = path.parent.parent / "config" / "warehouse_demo.yaml"
    assert launch.robots_in(str(demo)) == Scenario.from_yaml(demo).robots == 32


def test_every_config_file_is_a_valid_scenario_that_fits_its_map():
    from pathlib import Path

    from mats_ros.core.instances import make_instance
    from mats_ros.planning.registry import planner_names

    files = sorted((Path(__file__).resolve().parent.parent / "config").glob("*.yaml"))
    assert len(files) >= 4
    for path in files:
        s = Scenario.from_yaml(path)
        make_instance(load_map(s.map), s.robots, s.seed, s.obs_radius)
        assert s.planner in planner_names(), path



class ScriptedFleet:
    """A stand-in warehouse bridge: two robots shuttling on a 1x4 corridor, positions from a script."""

    grid = parse_pogema_text("....")

    def __init__(self, robots=2, steps=3, **_):
        self.t, self.steps = 0, steps
        self.positions = np.array([[0, 0], [0, 3]])

    num_robots = property(lambda self: len(self.positions))
    done = property(lambda self: self.t >= self.steps)

    def state(self):
        from mats_ros.ros.fleet_adapter import FleetState

        return FleetState(self.t, self.positions.copy(), np.array([[0, 3], [0, 0]]), np.zeros(2, dtype=np.int64))

    def apply(self, actions):
        from mats_ros.ros.fleet_adapter import AppliedStep

        self.positions[:, 1] += np.where(actions == 4, 1, np.where(actions == 3, -1, 0))
        self.t += 1
        return AppliedStep(self.t - 1, np.asarray(actions), np.zeros(2, dtype=bool))


def make_scripted_fleet(**kw):
    return ScriptedFleet(**kw)


def test_the_world_drives_any_fleet_adapter_named_by_configuration():
    from mats_ros.ros.fleet_adapter import make_adapter

    assert isinstance(make_adapter("simulator", load_map("random-8-0-0"), 3, 0, 5, 5), SimulatedFleet)
    fleet = make_adapter(f"{__name__}:make_scripted_fleet", ScriptedFleet.grid, 2, 0, 3, 5)
    coordinator = FleetCoordinator(fleet, 3, deadline_s=0.5)
    out = coordinator.begin_step(0.0)
    assert [json.loads(t)["position"] for _, t in out.observations] == [[0, 0], [0, 3]]
    coordinator.offer(0, move(0, 0, 4), 0.1)
    assert coordinator.ready(0.6)  # robot 1 missed: it waits
    coordinator.finish_step(0.6)
    assert coordinator.trajectory[-1].tolist() == [[0, 1], [0, 3]]
    assert coordinator.metrics.missed_by_robot == {1: 1}
    with pytest.raises(ValueError, match="fleet_adapter"):
        make_adapter("no_such_module:x", ScriptedFleet.grid, 2, 0, 3, 5)
    with pytest.raises(ValueError, match="fleet_adapter must be"):
        make_adapter("bridge", ScriptedFleet.grid, 2, 0, 3, 5)
    with pytest.raises(ValueError, match="has 2 robots, the scenario says 5"):
        make_adapter(f"{__name__}:make_scripted_fleet", ScriptedFleet.grid, 5, 0, 3, 5)
