"""Property-based: arbitrary bytes, text and JSON fed to every decoder and gate never raise, and
every rejection prints as bounded ASCII (hypothesis; plain pytest, no running ROS)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mats_ros.core.maps import parse_pogema_text
from mats_ros.core.observation import Observation
from mats_ros.ros import codecs
from mats_ros.ros.codecs import REASONS, Rejection, safe_text
from mats_ros.ros.input_gate import GoalGate, MapGate, ObservationGate
from mats_ros.ros.map_codec import decode_map

GRID = parse_pogema_text("..#...\n......\n...#..\n......\n#.....")
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Text with everything: lone surrogates (category Cs), controls, non-BMP characters.
any_char = st.characters(codec=None, categories=None, exclude_categories=())
any_text = st.text(any_char, max_size=40)
numbers = st.one_of(
    st.integers(min_value=-(10 ** 30), max_value=10 ** 30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 2 ** 63, -(2 ** 63) - 1, 0.0, 1.0, -0.0, 1e308, 5e-324]),
    st.booleans(),
)
scalars = st.one_of(st.none(), numbers, any_text)
FIELDS = ["robot", "step", "action", "decision_ms", "expansions", "budget_ms", "position", "goal", "goal_index",
          "others", "obs_radius", "deadline_s", "throughput", "rejected", "decision_ms", "final", "steps", "robots"]
keys = st.one_of(st.sampled_from(FIELDS), any_text)
json_values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=6),
                                                            st.dictionaries(keys, inner, max_size=6)),
                           max_leaves=30)
cells = st.lists(st.one_of(st.integers(-3, 8), numbers), min_size=0, max_size=3)


def to_text(value) -> str:
    """JSON text; ``Infinity``/``NaN`` become ``1e999``/``NaN`` so both parse paths are hit."""
    return json.dumps(value, allow_nan=True).replace("-Infinity", "-1e999").replace("Infinity", "1e999")


@st.composite
def payloads(draw, kind):
    """Mostly near-valid payloads of ``kind`` (right header, schema field names, hostile values)."""
    body = draw(st.dictionaries(keys, json_values, max_size=10))
    if draw(st.booleans()):
        body["position"], body["goal"] = draw(cells), draw(cells)
    if draw(st.booleans()):
        body["others"] = draw(st.lists(st.fixed_dictionaries({"position": cells, "goal": cells}), max_size=4))
    header = {"schema": f"mats_ros/{kind}", "version": draw(st.sampled_from([1, 1, 1, 2, 1.0, True, "1"]))}
    text = to_text({**header, **body})
    if draw(st.integers(0, 9)) == 0:
        text = text[: draw(st.integers(0, len(text)))]  # cut anywhere
    return text


def assert_printable(result):
    if isinstance(result, Rejection):
        assert result.reason in REASONS
        text = str(result)
        text.encode("ascii")
        assert len(text) <= 340 and "\n" not in text


def decode_all(text):
    results = [codecs.decode_move(text), codecs.decode_goal(text, 0), codecs.decode_metrics(text),
               codecs.decode_observation(text, 0), codecs.decode_observation(text, 0, GRID),
               codecs.decode_observation_and_deadline(text, 0, GRID)]
    for r in results:
        assert_printable(r)
    return results


def check_decoded_types(text):
    move, goal, metrics, obs, obs_on_map, obs_deadline = decode_all(text)
    if isinstance(move, codecs.Move):
        assert all(type(v) is int for v in (move.robot, move.step, move.action))
        assert 0 <= move.action <= 4
        assert move.expansions is None or type(move.expansions) is int
    if isinstance(obs_on_map, Observation):
        gate = ObservationGate(0, 5)
        assert_printable(gate.check(obs_on_map, GRID))
        assert GRID.is_free(*obs_on_map.position)
    if isinstance(obs_deadline, tuple):
        deadline = obs_deadline[1]
        assert deadline is None or 0 <= deadline < float("inf")
    if isinstance(goal, dict):
        assert_printable(GoalGate(0).check(goal, GRID))
        assert_printable(GoalGate(0).check(goal, None))


@SETTINGS
@given(st.binary(max_size=200))
def test_arbitrary_bytes_never_raise(raw):
    decode_all(raw)  # not text: wrong_type
    check_decoded_types(raw.decode("utf-8", errors="surrogateescape"))  # as text, surrogates included


@SETTINGS
@given(st.one_of(st.binary(max_size=64), st.builds(lambda head, body: head + body,
                                                   st.sampled_from([b"\x00\x01\x00\x00", b"\x00\x00\x00\x00"]),
                                                   st.binary(max_size=64))))
def test_arbitrary_serialised_bytes_give_text_or_a_listed_rejection(raw):
    out = codecs.string_from_cdr(raw, "move")
    assert isinstance(out, str) or (isinstance(out, Rejection) and out.reason in REASONS)
    if isinstance(out, str):
        check_decoded_types(out)


@SETTINGS
@given(any_text.filter(lambda t: "\x00" not in t))
def test_string_from_cdr_reads_what_rclpy_serialises(text):
    from rclpy.serialization import serialize_message  # imports without a running ROS graph
    from std_msgs.msg import String

    raw = serialize_message(String(data=text.encode("utf-8", "replace").decode("utf-8")))
    assert codecs.string_from_cdr(raw, "move") == text.encode("utf-8", "replace").decode("utf-8")


def test_an_oversized_serialised_move_is_refused_by_its_length_alone():
    big = memoryview(bytes(16 * 1024 + 64))  # not even valid CDR: the length decides first
    out = codecs.string_from_cdr(big, "move")
    assert isinstance(out, Rejection) and out.reason == "oversize"
    assert codecs.string_from_cdr("text", "move").reason == "wrong_type"


@SETTINGS
@given(any_text)
def test_arbitrary_text_never_raises(text):
    check_decoded_types(text)


@SETTINGS
@given(json_values)
def test_arbitrary_json_never_raises(value):
    check_decoded_types(to_text(value))


@SETTINGS
@given(st.sampled_from(["move", "observation", "goal_assignment", "fleet_metrics"]).flatmap(payloads))
def test_near_valid_payloads_never_raise(text):
    check_decoded_types(text)


@SETTINGS
@given(st.one_of(scalars, json_values, st.binary(max_size=20), st.builds(object)), st.integers(-5, 500))
def test_safe_text_and_rejections_print_as_bounded_ascii(value, limit):
    text = safe_text(value, limit)
    text.encode("ascii")
    assert len(text) <= max(limit, 4)
    assert_printable(Rejection("wrong_type", value, value))


# ----------------------------------------------------------------------------- maps and writers

uint32 = st.integers(0, 2 ** 32 - 1)
int8s = st.lists(st.integers(-128, 127), max_size=64)


@SETTINGS
@given(uint32, uint32, int8s, st.integers(0, 3))
def test_arbitrary_occupancy_grids_never_raise(height, width, data, fill):
    nav_msgs = pytest.importorskip("nav_msgs.msg")
    msg = nav_msgs.OccupancyGrid()
    msg.info.height, msg.info.width = height, width
    if fill and height * width <= 4096:  # a full map of one value: free, blocked or unknown
        data = [(0, 100, -1)[fill - 1]] * (height * width)
    msg.data = data
    gate = MapGate(min_free_cells=2)
    for result in (decode_map(msg), gate.offer(msg), gate.offer(msg)):
        assert_printable(result)
        if not isinstance(result, Rejection):
            assert result.shape == (height, width) and result.num_free >= 1


@SETTINGS
@given(json_values, json_values, json_values)
def test_arbitrary_map_like_objects_never_raise(height, width, data):
    assert_printable(decode_map(SimpleNamespace(info=SimpleNamespace(height=height, width=width), data=data)))


def valid_examples():
    from mats_ros.ros.schemas import load_schema

    out = [(k, ex) for k in ("move", "observation", "goal_assignment") for ex in load_schema(k)["examples"]]
    assert len(out) == 3
    return out


@SETTINGS
@given(st.sampled_from(valid_examples()), st.data())
def test_one_field_of_a_valid_payload_replaced_by_anything_never_raises(example, data):
    kind, payload = example
    payload = dict(payload)
    field = data.draw(st.sampled_from(sorted(payload) + ["extra"]))
    payload[field] = data.draw(st.one_of(numbers, json_values, cells))
    check_decoded_types(to_text(payload))
