"""Helpers shared by the components' frozen config dataclasses."""

from __future__ import annotations

from dataclasses import fields
from typing import Any, TypeVar

T = TypeVar("T")


def config_from_dict(cls: type[T], values: dict[str, Any], label: str) -> T:
    """``cls(**values)`` for a config dataclass; unknown keys raise a ValueError naming them
    (``label`` says whose config it is, e.g. ``"cost-tracer"``)."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{label}: unknown config key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    return cls(**values)
