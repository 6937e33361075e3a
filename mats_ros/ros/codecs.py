"""Encode and decode the fleet's JSON payloads (carried in ``std_msgs/String``).

Every payload is a JSON object with ``"schema": "mats_ros/<kind>"`` and ``"version"``. Decoding
is total: any input (any Python object, any text, lone surrogates, 1e999, deep nesting) gives
either the decoded payload or a :class:`Rejection` naming the reason and the field at fault; it
never raises. Integers are JSON integers (Python ``int``; not ``1.0``, not ``true``) inside the
signed 64-bit range; every number is finite (``json`` parses ``1e999`` as ``inf``: checked after
parsing). ``str(rejection)`` is ASCII and bounded (:func:`safe_text`), so logging it cannot raise.

Reasons (the keys of the ``rejected`` counts in ``/fleet/metrics``):

- ``oversize``         payload longer than the kind's byte limit (for a move, checked on the
  serialised bytes before anything is copied out of them: :func:`string_from_cdr`)
- ``bad_encoding``     serialised bytes that are not a well-formed ``std_msgs/String`` (CDR, UTF-8)
- ``malformed_json``   not JSON (NaN/Infinity count as not JSON), or nested too deeply
- ``not_an_object``    valid JSON, but not an object
- ``wrong_schema``     ``schema`` missing or not this topic's kind
- ``wrong_version``    ``version`` missing or not the version this code speaks
- ``missing_field`` / ``unexpected_field`` / ``wrong_type`` / ``out_of_range``  the schema's checks
  (``out_of_range`` also: an integer outside the signed 64-bit range)
- ``non_finite``       a number that parsed as ``inf`` (e.g. ``1e999``)
- ``illegal_action``   ``action`` not in 0..4
- ``bad_auth``         the receiver holds the run's key (:mod:`mats_ros.ros.auth`) and the payload's
  ``auth`` is missing or wrong (checked before every semantic check below)
- ``unknown_robot`` / ``wrong_robot`` / ``stale_step`` / ``late_move`` / ``future_step`` / ``duplicate_move``
  semantic checks by the receiver (see :mod:`mats_ros.ros.step_collector`)
- ``wrong_radius``     an observation whose ``obs_radius`` is not the planner's
  (:mod:`mats_ros.ros.input_gate`, like the three below)
- ``step_jump``        an observation more than the allowed number of steps ahead of the last one acted on
- ``off_map`` / ``blocked_cell`` a cell outside the map / on a blocked cell (observation, goal)
- ``bad_view``         an observation's ``others`` no field of view can hold: too many, one outside
  the window, or two on one cell
- ``stale_goal``       a goal assignment whose ``goal_index`` went back
- ``wrong_map_size``   a map with a bad or too large ``height``/``width``, or data of the wrong length
- ``bad_map``          a map no robot can use (too few free cells, occupancy values outside -1..100)
- ``map_changed``      a ``/map`` that differs from the first accepted one
- ``no_map``           an observation or goal before any map was accepted
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from itertools import islice
from typing import Any, Optional, Union

from ..core.grid import GridMap
from ..core.observation import Observation
from . import auth as _auth
from .schemas import SCHEMA_PREFIX, SCHEMA_VERSIONS, validator

#: The reasons a payload on ``robot_<i>/move`` can get from the codecs and the world's step collector.
MOVE_REASONS = (
    "oversize", "bad_encoding", "malformed_json", "not_an_object", "wrong_schema", "wrong_version", "missing_field",
    "unexpected_field", "wrong_type", "out_of_range", "non_finite", "illegal_action", "bad_auth", "unknown_robot",
    "wrong_robot", "stale_step", "late_move", "future_step", "duplicate_move",
)
REASONS = MOVE_REASONS + (
    "wrong_radius", "step_jump", "off_map", "blocked_cell", "bad_view", "stale_goal",
    "wrong_map_size", "bad_map", "map_changed", "no_map",
)

#: Byte limits per payload kind (an observation lists at most (2R+1)^2 - 1 robots).
MAX_BYTES = {"move": 4096, "goal_assignment": 4096, "observation": 1 << 20, "fleet_metrics": 1 << 20}

#: A serialised ``std_msgs/String``: 4-byte encapsulation header, uint32 length (with the NUL),
#: the UTF-8 bytes, NUL, up to 3 bytes of padding.
_CDR_OVERHEAD = 4 + 4 + 1 + 3
_CDR_LE, _CDR_BE = b"\x00\x01", b"\x00\x00"

#: Integers must lie in the signed 64-bit range (numpy and the C search use int64).
INT_MIN, INT_MAX = -(1 << 63), (1 << 63) - 1

_UNPRINTABLE = {c: f"\\x{c:02x}" for c in (*range(0x20), 0x7F)}


def safe_text(obj: Any, limit: int = 200) -> str:
    """``obj`` as printable ASCII of at most ``limit`` characters, for a log line; never raises.

    Non-ASCII characters and lone surrogates are backslash-escaped (``"\\ud800"``), control
    characters shown as ``\\xNN``; longer text is cut and ends in ``...``.
    """
    limit = max(int(limit), 4)
    try:
        text = str.__str__(obj) if isinstance(obj, str) else str(obj)
    except Exception:  # a hostile __str__, an int too long to print, ...
        try:
            text = object.__repr__(obj)
        except Exception:
            text = "<unprintable>"
    text = text[: limit + 1].encode("ascii", "backslashreplace").decode("ascii").translate(_UNPRINTABLE)
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class Rejection:
    """Why a payload was refused. ``reason`` is one of :data:`REASONS`; ``field`` is a
    ``/``-separated path ('' = the whole payload). ``field`` and ``detail`` are stored as
    :func:`safe_text`, so ``str(rejection)`` is always printable ASCII."""

    reason: str
    field: str
    detail: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "reason", safe_text(self.reason, 40))
        object.__setattr__(self, "field", safe_text(self.field, 80))
        object.__setattr__(self, "detail", safe_text(self.detail, 200))

    def __str__(self) -> str:
        where = f" at '{self.field}'" if self.field else ""
        return safe_text(f"{self.reason}{where}: {self.detail}", 340)


@dataclass(frozen=True)
class Move:
    """A decoded move. ``action`` in 0..4; ``decision_ms`` (ms), ``expansions`` (search expansions)
    and ``budget_ms`` (the search's time budget, ms) are None when the planner did not say."""

    robot: int
    step: int
    action: int
    decision_ms: Optional[float] = None
    expansions: Optional[int] = None
    budget_ms: Optional[float] = None


def _no_constants(name: str):
    raise ValueError(f"{name} is not JSON")


def encode(kind: str, body: dict[str, Any], key: Optional[bytes] = None) -> str:
    """``body`` plus the schema header, as compact JSON; with ``key`` also its ``auth``
    (:mod:`mats_ros.ros.auth`)."""
    payload = {"schema": SCHEMA_PREFIX + kind, "version": SCHEMA_VERSIONS[kind]}
    payload.update(body)
    if key is not None:
        payload["auth"] = _auth.mac(key, payload)
    return json.dumps(payload, separators=(",", ":"), allow_nan=False)


def check_auth(data: dict, key: Optional[bytes]) -> Optional[Rejection]:
    """``bad_auth`` when ``key`` is set and ``data`` (a decoded payload) is not authenticated with it."""
    if key is None or _auth.verify(key, data):
        return None
    return Rejection("bad_auth", "auth", "missing" if "auth" not in data else "does not match the payload")


def _decode_checked(kind: str, text: Any, key: Optional[bytes], robot: Optional[int] = None, what: str = ""
                    ) -> Union[dict[str, Any], Rejection]:
    """:func:`decode`, then :func:`check_auth` with ``key``, then (when ``robot`` is given) the
    payload's ``robot`` must be ``robot`` (``wrong_robot``, naming ``what`` the payload is)."""
    data = decode(kind, text)
    if isinstance(data, Rejection):
        return data
    bad = check_auth(data, key)
    if bad is not None:
        return bad
    if robot is not None and data["robot"] != robot:
        return Rejection("wrong_robot", "robot", f"{what} for robot {data['robot']} on robot {robot}'s topic")
    return data


def string_from_cdr(raw: Any, kind: str) -> Union[str, Rejection]:
    """The text of a serialised ``std_msgs/String`` (what a ``raw=True`` subscription gets), or
    a :class:`Rejection`. The size is checked against ``MAX_BYTES[kind]`` first, so an oversized
    sample costs no copy and no decoding (the bound is 4 UTF-8 bytes a character, so nothing
    :func:`decode` would accept is refused here); total like :func:`decode`."""
    if not isinstance(raw, (bytes, bytearray, memoryview)):
        return Rejection("wrong_type", "", f"serialised payload is {type(raw).__name__}, not bytes")
    if len(raw) > 4 * MAX_BYTES[kind] + _CDR_OVERHEAD:
        return Rejection("oversize", "", f"{len(raw)} serialised bytes, the limit for {kind} is "
                                         f"{MAX_BYTES[kind]} characters")
    raw = bytes(raw)
    if len(raw) < 9 or raw[:2] not in (_CDR_LE, _CDR_BE):
        return Rejection("bad_encoding", "", f"not a CDR std_msgs/String ({len(raw)} bytes)")
    n = int.from_bytes(raw[4:8], "little" if raw[:2] == _CDR_LE else "big")
    if n < 1 or 8 + n > len(raw) or raw[7 + n] != 0:
        return Rejection("bad_encoding", "", f"string length {n} does not fit {len(raw)} bytes")
    try:
        return raw[8:7 + n].decode("utf-8")
    except UnicodeDecodeError as exc:
        return Rejection("bad_encoding", "", f"not UTF-8 at byte {exc.start}")


def decode(kind: str, text: Any) -> Union[dict[str, Any], Rejection]:
    """Parse and validate a payload of ``kind``; the dict on success, else a :class:`Rejection`."""
    if not isinstance(text, str):
        return Rejection("wrong_type", "", f"payload is {type(text).__name__}, not text")
    if len(text) > MAX_BYTES[kind]:
        return Rejection("oversize", "", f"{len(text)} characters, the limit for {kind} is {MAX_BYTES[kind]}")
    try:
        data = json.loads(text, parse_constant=_no_constants)
    except (ValueError, RecursionError, MemoryError) as exc:
        return Rejection("malformed_json", "", str(exc)[:120])
    if not isinstance(data, dict):
        return Rejection("not_an_object", "", f"payload is a JSON {type(data).__name__}")
    if data.get("schema") != SCHEMA_PREFIX + kind:
        return Rejection("wrong_schema", "schema", f"expected {SCHEMA_PREFIX + kind!r}, got {_short(data.get('schema'))}")
    if type(data.get("version")) is not int or data["version"] != SCHEMA_VERSIONS[kind]:
        return Rejection("wrong_version", "version", f"expected {SCHEMA_VERSIONS[kind]}, got {_short(data.get('version'))}")
    fast = _FAST_CHECKS.get(kind)
    if fast is not None and fast(data):
        return data
    bad = _bad_number(data)
    if bad is not None:
        return bad
    try:
        errors = list(islice(validator(kind).iter_errors(data), 64))  # a bounded look at what is wrong
    except RecursionError:
        return Rejection("malformed_json", "", "nested too deeply")
    if not errors:
        return data
    return _classify(min(errors, key=lambda e: (len(e.absolute_path), list(map(str, e.absolute_path)))))


def _bad_number(data: Any) -> Optional[Rejection]:
    """A rejection for the first non-finite float or out-of-range integer in ``data``, else None.
    Iterative (no recursion limit); the path is rebuilt only when something is wrong."""
    stack = [data]
    while stack:
        v = stack.pop()
        t = type(v)
        if t is dict:
            stack.extend(v.values())
        elif t is list:
            stack.extend(v)
        elif (t is float and not math.isfinite(v)) or (t is int and not INT_MIN <= v <= INT_MAX):
            path = _path_of(data, v)
            if t is float:
                return Rejection("non_finite", path, f"number {v!r} is not finite")
            return Rejection("out_of_range", path, "integer outside the signed 64-bit range")
    return None


def _path_of(data: Any, target: Any) -> str:
    stack: list[tuple[Any, str]] = [(data, "")]
    while stack:
        v, path = stack.pop()
        if v is target:
            return path
        items = v.items() if type(v) is dict else enumerate(v) if type(v) is list else ()
        stack.extend((x, f"{path}/{k}" if path else str(k)) for k, x in items)
    return ""


# jsonschema needs ~1 ms for an observation listing 20 robots. These checks accept only payloads
# the schema accepts, all numbers finite and inside 64 bits (tests hold them to that); anything
# they do not accept goes to jsonschema, which decides and names the field.
_OBS_KEYS = frozenset(("schema", "version", "robot", "step", "position", "goal", "goal_index", "others",
                       "obs_radius", "deadline_s", "map_fingerprint", "auth"))
_OBS_REQUIRED = _OBS_KEYS - {"deadline_s", "map_fingerprint", "auth"}
_HEX = frozenset("0123456789abcdef")


def _hex_ok(d: dict, key: str, length: int) -> bool:
    v = d.get(key)
    return v is None and key not in d or (type(v) is str and len(v) == length and _HEX.issuperset(v))


def _nat(v, lo: int = 0) -> bool:
    return type(v) is int and lo <= v <= INT_MAX


def _cell_ok(v) -> bool:
    return type(v) is list and len(v) == 2 and _nat(v[0]) and _nat(v[1])


def _observation_ok(d: dict) -> bool:
    keys = d.keys()
    if not (keys <= _OBS_KEYS and _OBS_REQUIRED <= keys):
        return False
    if not (_nat(d["robot"]) and _nat(d["step"]) and _nat(d["goal_index"]) and _nat(d["obs_radius"], 1)):
        return False
    if "deadline_s" in d and not (_nat(d["deadline_s"]) or (type(d["deadline_s"]) is float
                                                             and 0 <= d["deadline_s"] < math.inf)):
        return False
    if not (_cell_ok(d["position"]) and _cell_ok(d["goal"]) and type(d["others"]) is list):
        return False
    if not (_hex_ok(d, "auth", 32) and _hex_ok(d, "map_fingerprint", 16)):
        return False
    return all(type(o) is dict and len(o) == 2 and _cell_ok(o.get("position")) and _cell_ok(o.get("goal"))
               for o in d["others"])


_MOVE_KEYS = frozenset(("schema", "version", "robot", "step", "action", "decision_ms", "expansions", "budget_ms",
                        "auth"))
_MOVE_REQUIRED = frozenset(("schema", "version", "robot", "step", "action"))


def _ms_ok(v) -> bool:
    return _nat(v) or (type(v) is float and 0 <= v < math.inf)


def _move_ok(d: dict) -> bool:
    keys = d.keys()
    if not (keys <= _MOVE_KEYS and _MOVE_REQUIRED <= keys):
        return False
    if not (_nat(d["robot"]) and _nat(d["step"]) and type(d["action"]) is int and 0 <= d["action"] <= 4):
        return False
    return (("decision_ms" not in d or _ms_ok(d["decision_ms"])) and ("budget_ms" not in d or _ms_ok(d["budget_ms"]))
            and ("expansions" not in d or _nat(d["expansions"])) and _hex_ok(d, "auth", 32))


_FAST_CHECKS = {"observation": _observation_ok, "move": _move_ok}


def _classify(error) -> Rejection:
    path = "/".join(str(p) for p in error.absolute_path)
    kind = error.validator
    if kind == "required":
        missing = [k for k in error.validator_value if k not in error.instance]
        field = "/".join(p for p in (path, missing[0] if missing else "") if p)
        return Rejection("missing_field", field, "required field is missing")
    if kind == "additionalProperties":
        allowed = set(error.schema.get("properties", {}))
        extra = sorted(safe_text(k, 60) for k in error.instance if k not in allowed)
        field = "/".join(p for p in (path, extra[0] if extra else "") if p)
        return Rejection("unexpected_field", field, "field is not in the schema")
    if kind == "type":
        return Rejection("wrong_type", path, f"expected {error.validator_value}, got {_short(error.instance)}")
    if path == "action" and kind in ("minimum", "maximum"):
        return Rejection("illegal_action", path, f"action must be 0..4, got {_short(error.instance)}")
    return Rejection("out_of_range", path, error.message[:120])


def _short(value: Any) -> str:
    try:
        return safe_text(repr(value), 40)
    except Exception:  # repr of a huge int raises ValueError
        return safe_text(value, 40)


# ----------------------------------------------------------------------------- moves

def encode_move(robot: int, step: int, action: int, decision_ms: Optional[float] = None,
                expansions: Optional[int] = None, budget_ms: Optional[float] = None,
                key: Optional[bytes] = None) -> str:
    """A move payload; the optional fields are left out when None; ``key`` adds ``auth``."""
    body: dict[str, Any] = {"robot": int(robot), "step": int(step), "action": int(action)}
    if decision_ms is not None:
        body["decision_ms"] = round(float(decision_ms), 4)
    if expansions is not None:
        body["expansions"] = int(expansions)
    if budget_ms is not None:
        body["budget_ms"] = round(float(budget_ms), 4)
    return encode("move", body, key)


def decode_move(text: Any, key: Optional[bytes] = None) -> Union[Move, Rejection]:
    """A move; with ``key``, one without the right ``auth`` is ``bad_auth``."""
    data = _decode_checked("move", text, key)
    if isinstance(data, Rejection):
        return data
    ms, expansions, budget = data.get("decision_ms"), data.get("expansions"), data.get("budget_ms")
    return Move(int(data["robot"]), int(data["step"]), int(data["action"]), None if ms is None else float(ms),
                None if expansions is None else int(expansions), None if budget is None else float(budget))


# ----------------------------------------------------------------------------- observations

def encode_observation(obs: Observation, deadline_s: Optional[float] = None, key: Optional[bytes] = None,
                       map_fingerprint: Optional[str] = None) -> str:
    """An observation payload; ``map_fingerprint`` (``GridMap.fingerprint()``) names the world's
    map, ``key`` adds ``auth``."""
    body = obs.to_dict()
    if deadline_s is not None:
        body["deadline_s"] = float(deadline_s)
    if map_fingerprint is not None:
        body["map_fingerprint"] = str(map_fingerprint)
    return encode("observation", body, key)


def decode_observation(text: Any, robot: int, grid: Optional[GridMap] = None) -> Union[Observation, Rejection]:
    """An observation addressed to ``robot``; with ``grid``, every cell must lie on the map."""
    decoded = decode_observation_and_deadline(text, robot, grid)
    return decoded if isinstance(decoded, Rejection) else decoded[0]


def decode_observation_and_deadline(text: Any, robot: int, grid: Optional[GridMap] = None
                                    ) -> Union[tuple[Observation, Optional[float]], Rejection]:
    """:func:`decode_observation` plus the payload's ``deadline_s`` (None when absent)."""
    decoded = decode_observation_payload(text, robot, grid)
    return decoded if isinstance(decoded, Rejection) else decoded[:2]


def decode_observation_payload(text: Any, robot: int, grid: Optional[GridMap] = None, key: Optional[bytes] = None
                               ) -> Union[tuple[Observation, Optional[float], Optional[str]], Rejection]:
    """``(observation, deadline_s, map_fingerprint)`` (None when absent); with ``key``, an
    observation without the right ``auth`` is ``bad_auth`` (checked before the robot)."""
    data = _decode_checked("observation", text, key, robot, "observation")
    if isinstance(data, Rejection):
        return data
    if grid is not None:
        cells = [("position", data["position"]), ("goal", data["goal"])]
        cells += [(f"others/{k}/{f}", o[f]) for k, o in enumerate(data["others"]) for f in ("position", "goal")]
        for field, (r, c) in cells:
            if not grid.is_free(r, c):
                return Rejection("out_of_range", field, f"cell {(r, c)} is not a free cell of the map")
    deadline = data.get("deadline_s")
    return Observation.from_dict(data), None if deadline is None else float(deadline), data.get("map_fingerprint")


# ----------------------------------------------------------------------------- goals and metrics

def encode_goal(robot: int, step: int, goal, goal_index: int, key: Optional[bytes] = None) -> str:
    return encode("goal_assignment", {"robot": int(robot), "step": int(step),
                                      "goal": [int(goal[0]), int(goal[1])], "goal_index": int(goal_index)}, key)


def decode_goal(text: Any, robot: int, key: Optional[bytes] = None) -> Union[dict[str, Any], Rejection]:
    return _decode_checked("goal_assignment", text, key, robot, "goal")


def encode_metrics(body: dict[str, Any]) -> str:
    return encode("fleet_metrics", body)


def decode_metrics(text: Any) -> Union[dict[str, Any], Rejection]:
    return decode("fleet_metrics", text)
