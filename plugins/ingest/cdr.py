"""Decode the few ROS 2 messages ingest needs straight from their CDR payloads.

A LaserScan's ranges are read with one ``np.frombuffer`` at the aligned offset
of the ``float32[]`` sequence: no per-beam Python objects (the generic
decoders build the list element by element, ~30x slower). The small messages
(Twist, PoseStamped, Odometry) are read with ``struct.unpack_from`` at fixed
offsets computed from the CDR alignment rules.

CDR layout reminders (OMG XCDR1, what ROS 2's Fast DDS / Cyclone DDS use):
a 4-byte encapsulation header (``00 01`` little endian, ``00 00`` big
endian), then the body; every primitive is aligned to its own size relative
to the body start; a string is a ``uint32`` length counting the trailing NUL,
then the bytes. Plain XCDR2 (``00 07`` / ``00 06``) caps alignment at 4.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

import numpy as np

# encapsulation id -> (little endian, max alignment)
_ENCAPSULATIONS: dict[bytes, tuple[bool, int]] = {
    b"\x00\x01": (True, 8),  # CDR_LE
    b"\x00\x00": (False, 8),  # CDR_BE
    b"\x00\x07": (True, 4),  # PLAIN_CDR2_LE
    b"\x00\x06": (False, 4),  # PLAIN_CDR2_BE
}

_LE = {
    "stamp": struct.Struct("<iiI"),  # sec, nanosec, frame_id length
    "scan": struct.Struct("<7fI"),  # angle_min .. range_max, ranges count
    "d1": struct.Struct("<d"),
    "d7": struct.Struct("<7d"),
    "u32": struct.Struct("<I"),
}
_BE = {k: struct.Struct(">" + s.format[1:]) for k, s in _LE.items()}
_F32 = {True: np.dtype("<f4"), False: np.dtype(">f4")}


class CdrError(ValueError):
    """A payload does not decode as the message type its channel declares."""


class Scan(NamedTuple):
    """The fields of a sensor_msgs/msg/LaserScan that ingest keeps."""

    stamp: float  # header stamp, seconds
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray  # (beams,) float32 view into the payload, file byte order


class Pose2D(NamedTuple):
    """A planar pose (yaw from the quaternion) with its header stamp."""

    stamp: float
    x: float
    y: float
    theta: float


def _layout(payload: bytes) -> tuple[dict[str, struct.Struct], bool, int]:
    try:
        little, max_align = _ENCAPSULATIONS[bytes(payload[:2])]
    except KeyError:
        raise CdrError(
            f"unsupported CDR encapsulation {bytes(payload[:4]).hex(' ')} "
            "(expected 00 01 / 00 00 for XCDR1 or 00 07 / 00 06 for plain XCDR2)"
        ) from None
    return (_LE if little else _BE), little, max_align


def _align(offset: int, size: int, max_align: int) -> int:
    """Align a payload offset (body starts at byte 4) to ``min(size, max_align)``."""
    a = min(size, max_align)
    body = offset - 4
    return 4 + ((body + a - 1) // a) * a


def _header(payload: bytes, s: dict[str, struct.Struct]) -> tuple[float, int]:
    """Read a std_msgs/Header at the body start; return (stamp, offset after it)."""
    sec, nsec, n = s["stamp"].unpack_from(payload, 4)
    return sec + nsec * 1e-9, 16 + n


def yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """Heading (rotation about z, radians in (-pi, pi]) of a unit quaternion."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def decode_scan(payload: bytes) -> Scan:
    """Decode a sensor_msgs/msg/LaserScan CDR payload; ranges without copying."""
    try:
        s, little, _ = _layout(payload)
        stamp, off = _header(payload, s)
        off = _align(off, 4, 4)
        amin, _amax, ainc, _tinc, _st, rmin, rmax, count = s["scan"].unpack_from(payload, off)
        off += 32
        ranges = np.frombuffer(payload, dtype=_F32[little], count=count, offset=off)
    except (struct.error, ValueError) as exc:
        if isinstance(exc, CdrError):
            raise
        raise CdrError(
            f"truncated or malformed LaserScan payload ({len(payload)} bytes): {exc}"
        ) from None
    return Scan(stamp, amin, ainc, rmin, rmax, ranges)


def decode_twist(payload: bytes) -> tuple[float, float]:
    """(linear.x, angular.z) of a geometry_msgs/msg/Twist."""
    s, _, _ = _layout(payload)
    try:
        return _twist_at(payload, s, 4)
    except struct.error as exc:
        raise CdrError(f"truncated Twist payload ({len(payload)} bytes): {exc}") from None


def _twist_at(payload: bytes, s: dict[str, struct.Struct], off: int) -> tuple[float, float]:
    vx = s["d1"].unpack_from(payload, off)[0]
    wz = s["d1"].unpack_from(payload, off + 40)[0]
    return vx, wz


def decode_twist_stamped(payload: bytes) -> tuple[float, float]:
    """(linear.x, angular.z) of a geometry_msgs/msg/TwistStamped."""
    s, _, max_align = _layout(payload)
    try:
        _, off = _header(payload, s)
        return _twist_at(payload, s, _align(off, 8, max_align))
    except struct.error as exc:
        raise CdrError(f"truncated TwistStamped payload ({len(payload)} bytes): {exc}") from None


def _pose_at(payload: bytes, s: dict[str, struct.Struct], off: int, stamp: float) -> Pose2D:
    x, y, _z, qx, qy, qz, qw = s["d7"].unpack_from(payload, off)
    return Pose2D(stamp, x, y, yaw(qx, qy, qz, qw))


def decode_pose_stamped(payload: bytes) -> Pose2D:
    """Planar pose of a geometry_msgs/msg/PoseStamped (also PoseWithCovarianceStamped)."""
    s, _, max_align = _layout(payload)
    try:
        stamp, off = _header(payload, s)
        return _pose_at(payload, s, _align(off, 8, max_align), stamp)
    except struct.error as exc:
        raise CdrError(f"truncated PoseStamped payload ({len(payload)} bytes): {exc}") from None


def _odometry_offsets(payload: bytes) -> tuple[dict[str, struct.Struct], float, int, int]:
    s, _, max_align = _layout(payload)
    stamp, off = _header(payload, s)
    (n,) = s["u32"].unpack_from(payload, _align(off, 4, 4))  # child_frame_id
    pose_off = _align(_align(off, 4, 4) + 4 + n, 8, max_align)
    twist_off = pose_off + 7 * 8 + 36 * 8  # pose, then its 6x6 covariance
    return s, stamp, pose_off, twist_off


def decode_odometry_pose(payload: bytes) -> Pose2D:
    """Planar pose of a nav_msgs/msg/Odometry."""
    try:
        s, stamp, pose_off, _ = _odometry_offsets(payload)
        return _pose_at(payload, s, pose_off, stamp)
    except struct.error as exc:
        raise CdrError(f"truncated Odometry payload ({len(payload)} bytes): {exc}") from None


def decode_odometry_twist(payload: bytes) -> tuple[float, float]:
    """(linear.x, angular.z) of a nav_msgs/msg/Odometry (the measured velocity)."""
    try:
        s, _, _, twist_off = _odometry_offsets(payload)
        return _twist_at(payload, s, twist_off)
    except struct.error as exc:
        raise CdrError(f"truncated Odometry payload ({len(payload)} bytes): {exc}") from None


SCAN_TYPES = {"sensor_msgs/msg/LaserScan": decode_scan}
CMD_TYPES = {
    "geometry_msgs/msg/Twist": decode_twist,
    "geometry_msgs/msg/TwistStamped": decode_twist_stamped,
    "nav_msgs/msg/Odometry": decode_odometry_twist,
}
POSE_TYPES = {
    "geometry_msgs/msg/PoseStamped": decode_pose_stamped,
    "geometry_msgs/msg/PoseWithCovarianceStamped": decode_pose_stamped,
    "nav_msgs/msg/Odometry": decode_odometry_pose,
}


def canonical_type(name: str) -> str:
    """ROS 1 style ``pkg/Type`` -> ROS 2 ``pkg/msg/Type``; ROS 2 names unchanged."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name
