"""One way to build the components' frozen config dataclasses from plain dicts.

Every non-ROS config (``MatsLpConfig``, ``CostTracerConfig``, ``TrainConfig``' parts) comes
from CLI ``--planner-config`` strings, experiment specs (``cost-tracer:temperature=0.5``), JSON
files or ROS parameters through :func:`config_from_dict`: unknown keys are refused with the
known ones listed, strings are read as the field's declared type (``"250"``, ``"0.6"``,
``"true"``, ``"none"``), and the dataclass's own ``__post_init__`` does the range and
cross-field checks, naming the field. :func:`read_document` reads the JSON or YAML file such
a dict comes from (a recipe, a training config, a scenario), with errors naming the file.
:func:`parse_int_ranges` reads the ``"0-15,20"`` lists of robots, maps and seeds the CLIs take.
"""

from __future__ import annotations

import json
import typing
from dataclasses import fields
from pathlib import Path
from typing import Any, Iterable, TypeVar, Union

T = TypeVar("T")

_TRUE = ("true", "1", "yes", "on")
_FALSE = ("false", "0", "no", "off")
_NONE = ("none", "null", "")


def config_from_dict(cls: type[T], values: dict[str, Any], label: str, base: T | None = None,
                     extra: Iterable[str] = ()) -> T:
    """``cls`` built from ``values`` over ``base`` (default: the class defaults).

    Args:
        cls: a (frozen) config dataclass.
        values: overrides; a string value is parsed as the field's type (:func:`parse_value`),
            any other value is passed as it is (the dataclass checks it).
        label: whose config it is, for messages (e.g. ``"cost-tracer"``).
        base: an instance whose values the overrides replace.
        extra: keys the caller handles itself (listed as known in the unknown-key message;
            the caller removes them from ``values`` first).

    Raises:
        ValueError: an unknown key (naming it and the known ones) or a value that does not parse.
    """
    hints = typing.get_type_hints(cls)
    known = [f.name for f in fields(cls) if f.init]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"{label}: unknown config key(s) {', '.join(unknown)}; "
                         f"known: {', '.join(sorted(known + list(extra)))}")
    parsed = {k: parse_value(f"{label}.{k}", v, hints[k]) for k, v in values.items()}
    if base is not None:
        parsed = {**{k: getattr(base, k) for k in known}, **parsed}
    return cls(**parsed)


def parse_value(name: str, value: Any, annotation: Any) -> Any:
    """``value`` read as ``annotation`` when it is a string (``bool``, ``int``, ``float``, ``str``
    and ``Optional`` of them); other values unchanged. ``name`` is used in the error."""
    if not isinstance(value, str):
        return value
    optional, kinds = _unwrap(annotation)
    text = value.strip()
    if optional and text.lower() in _NONE:
        return None
    for kind in kinds:
        if kind is bool:
            if text.lower() in _TRUE:
                return True
            if text.lower() in _FALSE:
                return False
        elif kind in (int, float):
            try:
                return kind(text)
            except ValueError:
                pass
        elif kind is str:
            return value
    if not kinds:  # a type the parser does not know: left for the dataclass to check
        return value
    expected = " or ".join(k.__name__ for k in kinds) + (" or none" if optional else "")
    raise ValueError(f"{name}: cannot read {value!r} as {expected}")


def _unwrap(annotation: Any) -> tuple[bool, list[type]]:
    """``(accepts None, the scalar types among bool/int/float/str)`` of an annotation."""
    args = typing.get_args(annotation) if typing.get_origin(annotation) is Union else (annotation,)
    optional = type(None) in args
    kinds = [a for a in args if a in (bool, int, float, str)]
    return optional, kinds



def read_document(path: Union[str, Path], kind: str = "json", label: str | None = None,
                  cannot_read: str = "cannot read") -> Any:
    """The parsed JSON (``kind="json"``) or YAML (``"yaml"``) document in the file ``path``.

    Raises:
        ValueError: ``"<label>: <cannot_read>: <reason>"`` when the file cannot be read;
            ``"<label>: line N: <message>"`` (JSON) or ``"<label>: not valid YAML: <error>"``
            when it does not parse. ``label`` defaults to the path.
    """
    if kind not in ("json", "yaml"):
        raise ValueError(f"kind must be 'json' or 'yaml', got {kind!r}")
    label = str(path) if label is None else label
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ValueError(f"{label}: {cannot_read}: {exc.strerror or exc}") from None
    if kind == "json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{label}: line {exc.lineno}: {exc.msg}") from None
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{label}: not valid YAML: {exc}") from None


def parse_int_ranges(spec: str, option: str) -> list[int]:
    """``"0-3,7"`` -> ``[0, 1, 2, 3, 7]`` (non-negative integers, each at most once, in the order
    given); ValueError naming ``option`` (e.g. ``"--robots"``) and the bad part."""
    out: list[int] = []
    for part in spec.split(","):
        part = part.strip()
        lo, _, hi = part.partition("-")
        if not lo.isdigit() or (hi and not hi.isdigit()) or (hi and int(hi) < int(lo)):
            raise ValueError(f"{option}: bad range {part!r} (expected e.g. 0-15,20)")
        out.extend(range(int(lo), int(hi or lo) + 1))
    if len(set(out)) != len(out):
        raise ValueError(f"{option}: {spec!r} lists a number twice")
    return out
