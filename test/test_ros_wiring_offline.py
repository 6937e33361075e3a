"""Issue 14 wiring, plain Python (no rclpy): the world's run-time invariant check and the run
key on the world's side of the step protocol (FleetCoordinator / StepCollector)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mats_ros.core.maps import load_map
from mats_ros.core.rules import InvariantViolation
from mats_ros.ros import auth
from mats_ros.ros.codecs import decode_goal, decode_observation_payload, encode_move
from mats_ros.ros.coordinator import FleetCoordinator
from mats_ros.ros.fleet_adapter import SimulatedFleet
from mats_ros.ros.step_collector import StepCollector


class TeleportingFleet(SimulatedFleet):
    """A broken bridge: after step ``at`` it reports robot 1 on robot 0's cell (a jump, onto a taken cell)."""

    def __init__(self, *args, at: int, **kw):
        super().__init__(*args, **kw)
        self.at = at

    def state(self):
        s = super().state()
        if s.step > self.at:
            s.positions[1] = s.positions[0]
        return s


def all_wait(coord: FleetCoordinator, step: int, key=None) -> None:
    for robot in range(coord.adapter.num_robots):
        assert not isinstance(coord.offer(robot, encode_move(robot, step, 0, key=key), 0.0), Exception)


def test_a_step_that_breaks_an_invariant_raises_naming_the_step_and_lands_in_the_final_metrics():
    fleet = TeleportingFleet(load_map("random-12-10-0"), 4, 0, 20, at=3)
    coord = FleetCoordinator(fleet, 20, 0.0)
    for step in range(3):
        coord.begin_step(0.0)
        all_wait(coord, step)
        coord.finish_step(0.0)
    coord.begin_step(0.0)
    all_wait(coord, 3)
    with pytest.raises(InvariantViolation) as err:
        coord.finish_step(0.0)
    assert err.value.step == 3 and err.value.rule == "moved more than one cell" and err.value.robots == (1,)
    final = json.loads(coord.metrics_json(final=True))
    assert final["invariant_violation"].startswith("step 3: moved more than one cell: robots [1]")


def test_a_correct_run_has_no_violation_field():
    coord = FleetCoordinator(SimulatedFleet(load_map("random-12-10-0"), 4, 0, 5), 5, 0.0)
    for step in range(5):
        coord.begin_step(0.0)
        all_wait(coord, step)
        coord.finish_step(0.0)
    assert "invariant_violation" not in json.loads(coord.metrics_json(final=True))


def test_with_the_key_every_payload_out_is_authenticated_and_names_the_map():
    key = bytes.fromhex(auth.new_key())
    fleet = SimulatedFleet(load_map("random-12-10-0"), 4, 0, 5)
    coord = FleetCoordinator(fleet, 5, 0.0, key=key, map_fingerprint="0123456789abcdef")
    out = coord.begin_step(0.0)
    assert len(out.goals) == len(out.observations) == 4
    for robot, text in out.observations:
        obs, _, fp = decode_observation_payload(text, robot, None, key)
        assert fp == "0123456789abcdef" and obs.robot == robot
        assert decode_observation_payload(text, robot, None, bytes(32)).reason == "bad_auth"
    for robot, text in out.goals:
        assert decode_goal(text, robot, key)["robot"] == robot
        forged = json.loads(text)
        forged["goal"] = [0, 0]
        assert decode_goal(json.dumps(forged), robot, key).reason == "bad_auth"


def test_a_forged_move_that_comes_first_never_takes_the_robots_slot():
    key = bytes.fromhex(auth.new_key())
    c = StepCollector(4, 0.0, key=key)
    c.open(0, 0.0)
    assert c.offer(3, encode_move(3, 0, 4), 0.0).reason == "bad_auth"  # valid, but not from a key holder
    assert c.offer(3, encode_move(3, 0, 4, key=bytes(32)), 0.0).reason == "bad_auth"  # another key
    real = c.offer(3, encode_move(3, 0, 1, key=key), 0.0)
    assert real.action == 1 and c.moved == {3}
    assert c.offer(3, encode_move(3, 0, 2, key=key), 0.0).reason == "duplicate_move"
    assert c.offer(3, encode_move(3, 0, 1, key=key), 0.0) == real and c.resent == 1  # the same bytes again
    # bad_auth comes before every semantic check: a forged move for another robot or step too
    assert c.offer(3, encode_move(2, 0, 1), 0.0).reason == "bad_auth"
    assert c.offer(3, encode_move(3, 9, 1), 0.0).reason == "bad_auth"
    # without a key nothing is checked (hand-started nodes, bridges)
    plain = StepCollector(4, 0.0)
    plain.open(0, 0.0)
    assert plain.offer(3, encode_move(3, 0, 4), 0.0).action == 4


def test_auth_is_over_the_whole_payload():
    key = bytes.fromhex(auth.new_key())
    text = encode_move(1, 7, 2, decision_ms=0.5, key=key)
    data = json.loads(text)
    assert auth.verify(key, data)
    for field, value in (("action", 3), ("step", 8), ("robot", 2), ("decision_ms", 0.6)):
        assert not auth.verify(key, {**data, field: value}), field
    assert not auth.verify(key, {k: v for k, v in data.items() if k != "auth"})
    assert not auth.verify(key, {**data, "auth": 5})
    with pytest.raises(ValueError):
        auth.parse_key("abc")
    assert auth.parse_key("") is None
