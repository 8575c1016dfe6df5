"""Decode JSON-encoded MCAP channels (ROS-shaped JSON, as foxglove bridges write it).

JSON has no NaN or infinity: ``json.dumps`` writes the non-standard tokens
``NaN``/``Infinity`` (which ``json.loads`` accepts) and other writers emit
``null``. A ``null`` range is read as NaN (an unknown measurement), so a
no-return beam logged through JSON cannot be told from an invalid one; the
reader counts them and says so.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from plugins.ingest.cdr import CdrError, Pose2D, Scan, yaw


def _load(payload: bytes) -> dict[str, Any]:
    try:
        obj = json.loads(payload)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CdrError(f"invalid JSON payload: {exc}") from None
    if not isinstance(obj, dict):
        raise CdrError(f"JSON payload is a {type(obj).__name__}, expected an object")
    return obj


def _stamp(obj: dict[str, Any]) -> float:
    stamp = (obj.get("header") or {}).get("stamp") or {}
    sec = stamp.get("sec", stamp.get("secs", 0))
    nsec = stamp.get("nanosec", stamp.get("nsec", stamp.get("nsecs", 0)))
    return float(sec) + float(nsec) * 1e-9


def decode_scan_json(payload: bytes) -> Scan:
    """A LaserScan from JSON; ``null`` ranges become NaN."""
    obj = _load(payload)
    try:
        raw = obj["ranges"]
        ranges = np.array([np.nan if r is None else r for r in raw], dtype=np.float32)
        return Scan(
            _stamp(obj),
            float(obj["angle_min"]),
            float(obj["angle_increment"]),
            float(obj.get("range_min", 0.0)),
            float(obj["range_max"]),
            ranges,
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise CdrError(f"JSON LaserScan lacks or mistypes a field: {exc!r}") from None


def _twist(obj: dict[str, Any]) -> dict[str, Any]:
    # Twist, TwistStamped ({"twist": Twist}) or Odometry ({"twist": {"twist": Twist}})
    while "linear" not in obj and isinstance(obj.get("twist"), dict):
        obj = obj["twist"]
    return obj


def decode_twist_json(payload: bytes) -> tuple[float, float]:
    """(linear.x, angular.z) from a JSON Twist, TwistStamped or Odometry."""
    obj = _twist(_load(payload))
    try:
        return float(obj["linear"]["x"]), float(obj["angular"]["z"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CdrError(f"JSON Twist lacks or mistypes a field: {exc!r}") from None


def decode_pose_json(payload: bytes) -> Pose2D:
    """Planar pose from a JSON PoseStamped, PoseWithCovarianceStamped or Odometry."""
    top = _load(payload)
    obj = top
    while "position" not in obj and isinstance(obj.get("pose"), dict):
        obj = obj["pose"]
    try:
        p, q = obj["position"], obj["orientation"]
        return Pose2D(
            _stamp(top),
            float(p["x"]),
            float(p["y"]),
            yaw(float(q["x"]), float(q["y"]), float(q["z"]), float(q["w"])),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise CdrError(f"JSON pose lacks or mistypes a field: {exc!r}") from None
