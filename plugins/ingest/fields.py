"""Name a field of a topic's messages, and read it out of decoded messages.

A column spec is ``<topic>.<field>[.<field>...]``, e.g.
``/imu/data.linear_acceleration.x``: ROS topic names cannot contain a dot, so
the topic is everything before the first one. A field may be indexed,
``ranges[0]`` or ``transforms[0].transform.translation.x``. Decoded messages
are rosbags' dataclasses (CDR and ROS 1) or dicts (JSON); both are read here.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from plugins.errors import InputError

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[-?\d+\])*)$")


@dataclass(frozen=True)
class FieldSpec:
    """One output column: its name, the topic, and the path of (field, indexes) into a message."""

    column: str
    topic: str
    path: tuple[tuple[str, tuple[int, ...]], ...]

    @property
    def text(self) -> str:
        return self.topic + "." + ".".join(
            name + "".join(f"[{i}]" for i in idx) for name, idx in self.path
        )


def parse_field(column: str, spec: str) -> FieldSpec:
    """Parse ``/topic.field.sub[2]``; a malformed spec is an ``InputError`` naming the column."""
    topic, dot, rest = spec.partition(".")
    if not topic.startswith("/") or not dot or not rest:
        raise InputError(
            f"column {column!r}: {spec!r} is not `/topic.field` (e.g. /imu/data.linear_acceleration.x)",
            source="columns",
        )
    path = []
    for part in rest.split("."):
        m = _PART.match(part)
        if m is None:
            raise InputError(
                f"column {column!r}: {part!r} in {spec!r} is not a field name (optionally "
                "indexed, like ranges[0])",
                source="columns",
            )
        idx = tuple(int(i) for i in re.findall(r"-?\d+", m.group(2)))
        path.append((m.group(1), idx))
    return FieldSpec(column, topic, tuple(path))


def _fields_of(obj) -> list[str]:
    if isinstance(obj, dict):
        return list(obj)
    return [f for f in getattr(obj, "__dataclass_fields__", {}) if not f.startswith("__")]


def extract(msg, spec: FieldSpec):
    """The value of ``spec`` in a decoded message: a scalar, a string, or a list for an array.

    Raises ``KeyError`` (with a message naming the fields there are) for a
    missing field, ``IndexError`` for an index out of range, and ``TypeError``
    when the path ends on a message rather than a value.
    """
    obj = msg
    for name, idx in spec.path:
        if isinstance(obj, dict):
            if name not in obj:
                raise KeyError(f"no field {name!r} (fields: {', '.join(_fields_of(obj))})")
            obj = obj[name]
        else:
            if name not in _fields_of(obj):
                raise KeyError(f"no field {name!r} (fields: {', '.join(_fields_of(obj))})")
            obj = getattr(obj, name)
        for i in idx:
            obj = obj[i]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, list | tuple):
        if obj and _fields_of(obj[0]):
            raise TypeError("is an array of messages: index it and name a field, like a[0].x")
        return list(obj)
    if _fields_of(obj):
        raise TypeError(f"is a message, not a value (fields: {', '.join(_fields_of(obj))})")
    return obj


def header_stamp_ns(msg) -> int | None:
    """The header stamp of a message in integer nanoseconds, or None when it has no header."""
    header = msg.get("header") if isinstance(msg, dict) else getattr(msg, "header", None)
    if header is None:
        return None
    stamp = header.get("stamp") if isinstance(header, dict) else getattr(header, "stamp", None)
    if stamp is None:
        return None
    if isinstance(stamp, dict):
        return int(stamp.get("sec", 0)) * 10**9 + int(stamp.get("nanosec", stamp.get("nsec", 0)))
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)
