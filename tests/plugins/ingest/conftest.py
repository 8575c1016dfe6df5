"""Bag writers for the ingest tests: two independent ROS 2 MCAP writers and a raw JSON one.

Each writes the same synthetic log: scan k at t0 + k*dt with ranges
``ranges_of(k)``, the command computed from it (v = 0.01 k, omega = -0.002 k)
logged ``cmd_delay`` after it, and the ground-truth pose x = 0.1 k.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer as RawWriter
from mcap_ros2.writer import Writer as Ros2Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Rosbag2Writer
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
T0 = 1_700_000_000_000_000_000  # ns
DT = 100_000_000  # 10 Hz
INC = 2 * np.pi / 1024
SCAN_T = "sensor_msgs/msg/LaserScan"
TWIST_T = "geometry_msgs/msg/Twist"
POSE_T = "geometry_msgs/msg/PoseStamped"


def ranges_of(k: int, beams: int = 682) -> np.ndarray:
    """Distinct, exactly representable float32 ranges for scan k."""
    return (0.5 + (np.arange(beams) % 64) / 32 + k / 1024).astype(np.float32)


def cmd_of(k: int) -> tuple[float, float]:
    return 0.01 * k, -0.002 * k


def _ros_msgs(k: int, beams: int, ranges=None):
    t = T0 + k * DT
    header = T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9), frame_id="laser"
    )
    r = ranges_of(k, beams) if ranges is None else ranges
    scan = T[SCAN_T](
        header=header,
        angle_min=-(beams - 1) / 2 * INC,
        angle_max=(beams - 1) / 2 * INC,
        angle_increment=INC,
        time_increment=0.0,
        scan_time=0.1,
        range_min=0.02,
        range_max=4.0,
        ranges=r,
        intensities=np.zeros(0, np.float32),
    )
    v, w = cmd_of(k)
    V3 = T["geometry_msgs/msg/Vector3"]
    twist = T[TWIST_T](linear=V3(x=v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=w))
    pose = T[POSE_T](
        header=header,
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=0.1 * k, y=-2.0, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=np.sin(0.3), w=np.cos(0.3)
            ),
        ),
    )
    return t, scan, twist, pose


def write_with_mcap_ros2(
    path: Path, n: int = 30, beams: int = 682, cmd_delay: int = 0, **kw
) -> Path:
    """A bag written by mcap-ros2-support's writer (messages as dicts)."""
    with open(path, "wb") as f:
        w = Ros2Writer(f)
        schemas = {
            name: w.register_msgdef(name, TS.generate_msgdef(name, ros_version=2)[0])
            for name in (SCAN_T, TWIST_T, POSE_T)
        }
        for k in range(n):
            t, scan, twist, pose = _ros_msgs(k, beams, kw.get("ranges", {}).get(k))
            hdr = {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "laser"}
            scan_d = {
                f: getattr(scan, f)
                for f in scan.__dataclass_fields__
                if f not in ("header", "__msgtype__")
            }
            scan_d["header"] = hdr
            scan_d["ranges"] = scan.ranges.tolist()
            scan_d["intensities"] = []
            w.write_message("/scan", schemas[SCAN_T], scan_d, log_time=t, publish_time=t)
            v, om = cmd_of(k)
            twist_d = {
                "linear": {"x": v, "y": 0.0, "z": 0.0},
                "angular": {"x": 0.0, "y": 0.0, "z": om},
            }
            w.write_message(
                "/cmd_vel", schemas[TWIST_T], twist_d, log_time=t + cmd_delay, publish_time=t
            )
            pose_d = {
                "header": hdr,
                "pose": {
                    "position": {"x": 0.1 * k, "y": -2.0, "z": 0.0},
                    "orientation": {
                        "x": 0.0,
                        "y": 0.0,
                        "z": float(np.sin(0.3)),
                        "w": float(np.cos(0.3)),
                    },
                },
            }
            w.write_message(
                "/ground_truth/pose", schemas[POSE_T], pose_d, log_time=t, publish_time=t
            )
        w.finish()
    return path


def write_with_rosbags(
    folder: Path,
    n: int = 30,
    beams: int = 682,
    marker_every: int | None = None,
    skip_cmd: bool = False,
) -> Path:
    """A rosbag2 folder (metadata.yaml + .mcap) written by rosbags, an independent writer."""
    with Rosbag2Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cs = w.add_connection("/scan", SCAN_T, typestore=TS)
        cc = None if skip_cmd else w.add_connection("/cmd_vel", TWIST_T, typestore=TS)
        cp = w.add_connection("/ground_truth/pose", POSE_T, typestore=TS)
        cm = (
            w.add_connection("/episode_start", "std_msgs/msg/Empty", typestore=TS)
            if marker_every
            else None
        )
        for k in range(n):
            t, scan, twist, pose = _ros_msgs(k, beams)
            if cm is not None and k % marker_every == 0:
                w.write(
                    cm, t - 1, TS.serialize_cdr(T["std_msgs/msg/Empty"](), "std_msgs/msg/Empty")
                )
            w.write(cs, t, TS.serialize_cdr(scan, SCAN_T))
            if cc is not None:
                w.write(cc, t, TS.serialize_cdr(twist, TWIST_T))
            w.write(cp, t, TS.serialize_cdr(pose, POSE_T))
    return folder


def write_raw(
    path: Path,
    n: int = 10,
    beams: int = 682,
    little_endian: bool = True,
    json_scans: bool = False,
    gaps: dict[int, int] | None = None,
    chunked: bool = True,
) -> Path:
    """A bag written with mcap's plain writer: rosbags-serialised CDR (either byte order) or JSON scans.

    Chunked (several chunks, so reading crosses chunk boundaries) or not (every message a
    top-level record, as some recorders write).
    """
    gaps = gaps or {}
    with open(path, "wb") as f:
        w = RawWriter(f, chunk_size=16_384, use_chunking=chunked)
        w.start(profile="ros2", library="tests")
        ids = {}
        for topic, typ in (("/scan", SCAN_T), ("/cmd_vel", TWIST_T)):
            if json_scans:
                sid = w.register_schema(name=typ, encoding="jsonschema", data=b"{}")
                ids[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            else:
                sid = w.register_schema(
                    name=typ,
                    encoding="ros2msg",
                    data=TS.generate_msgdef(typ, ros_version=2)[0].encode(),
                )
                ids[topic] = w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
        shift = 0
        for k in range(n):
            shift += gaps.get(k, 0)
            t, scan, twist, _ = _ros_msgs(k, beams)
            t += shift
            if json_scans:
                r = [None if not np.isfinite(x) else float(x) for x in scan.ranges]
                scan_b = json.dumps(
                    {
                        "header": {
                            "stamp": {"sec": t // 10**9, "nanosec": t % 10**9},
                            "frame_id": "laser",
                        },
                        "angle_min": scan.angle_min,
                        "angle_increment": scan.angle_increment,
                        "range_min": 0.02,
                        "range_max": 4.0,
                        "ranges": r,
                    }
                ).encode()
                v, om = cmd_of(k)
                cmd_b = json.dumps(
                    {"linear": {"x": v, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": om}}
                ).encode()
            else:
                scan_b = bytes(TS.serialize_cdr(scan, SCAN_T, little_endian=little_endian))
                cmd_b = bytes(TS.serialize_cdr(twist, TWIST_T, little_endian=little_endian))
            w.add_message(ids["/scan"], log_time=t, data=scan_b, publish_time=t)
            w.add_message(ids["/cmd_vel"], log_time=t, data=cmd_b, publish_time=t)
        w.finish()
    return path


@pytest.fixture
def bags():
    """The writers, as a namespace for tests."""

    class Bags:
        mcap_ros2 = staticmethod(write_with_mcap_ros2)
        rosbags = staticmethod(write_with_rosbags)
        raw = staticmethod(write_raw)
        ranges_of = staticmethod(ranges_of)
        cmd_of = staticmethod(cmd_of)
        t0 = T0
        dt = DT

    return Bags
