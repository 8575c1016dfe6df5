"""Write an episode as a ROS 2 MCAP file (topics of docs/conventions.md).

Per scan: ``/scan`` (LaserScan, frame ``laser``), ``/cmd_vel`` (the command
in force from that scan on), ``/ground_truth/pose`` (PoseStamped in
``map``) and ``/tf`` (``map -> base_link``); once at the start ``/tf_static``
(``base_link -> laser``). Time stamps are simulated time from a fixed
epoch, and the writer is chunked and indexed with a summary section, so the
same episode always gives the same bytes and the file opens in Foxglove.
"""

from __future__ import annotations

import math
from pathlib import Path

from mcap_ros2.writer import Writer

from plugins.scitos.episode import EpisodeLog
from plugins.scitos.laser import LaserSpec
from plugins.scitos.ros_msgs import MSGDEFS

EPOCH_NS = 1_700_000_000 * 1_000_000_000  # fixed start of simulated time (2023-11-14)
LASER_HEIGHT = 0.25  # m above base_link; no horizontal offset: the laser sits at the robot centre


def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _yaw_quaternion(theta: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}


def write_episode_mcap(
    path: Path, log: EpisodeLog, laser: LaserSpec, dt: float, episode: int
) -> Path:
    """Write ``log`` to ``path`` and return it."""
    path = Path(path)
    with path.open("wb") as fh:
        writer = Writer(fh)
        schemas = {name: writer.register_msgdef(name, text) for name, text in MSGDEFS.items()}
        t0 = EPOCH_NS
        writer.write_message(
            "/tf_static",
            schemas["tf2_msgs/msg/TFMessage"],
            {
                "transforms": [
                    {
                        "header": {"stamp": _stamp(t0), "frame_id": "base_link"},
                        "child_frame_id": "laser",
                        "transform": {
                            "translation": {"x": 0.0, "y": 0.0, "z": LASER_HEIGHT},
                            "rotation": _yaw_quaternion(0.0),
                        },
                    }
                ]
            },
            log_time=t0,
            publish_time=t0,
        )
        for k in range(len(log.t)):
            ns = t0 + round(float(log.t[k]) * 1e9)
            x, y, theta = (float(v) for v in log.pose[k])
            stamp = _stamp(ns)
            writer.write_message(
                "/tf",
                schemas["tf2_msgs/msg/TFMessage"],
                {
                    "transforms": [
                        {
                            "header": {"stamp": stamp, "frame_id": "map"},
                            "child_frame_id": "base_link",
                            "transform": {
                                "translation": {"x": x, "y": y, "z": 0.0},
                                "rotation": _yaw_quaternion(theta),
                            },
                        }
                    ]
                },
                log_time=ns,
                publish_time=ns,
                sequence=k,
            )
            writer.write_message(
                "/ground_truth/pose",
                schemas["geometry_msgs/msg/PoseStamped"],
                {
                    "header": {"stamp": stamp, "frame_id": "map"},
                    "pose": {
                        "position": {"x": x, "y": y, "z": 0.0},
                        "orientation": _yaw_quaternion(theta),
                    },
                },
                log_time=ns,
                publish_time=ns,
                sequence=k,
            )
            writer.write_message(
                "/scan",
                schemas["sensor_msgs/msg/LaserScan"],
                {
                    "header": {"stamp": stamp, "frame_id": "laser"},
                    "angle_min": laser.angle_min,
                    "angle_max": laser.angle_max,
                    "angle_increment": laser.angle_increment,
                    "time_increment": 0.0,
                    "scan_time": dt,
                    "range_min": laser.range_min,
                    "range_max": laser.range_max,
                    "ranges": log.ranges[k].astype("float32").tolist(),
                    "intensities": [],
                },
                log_time=ns,
                publish_time=ns,
                sequence=k,
            )
            v, w = (float(c) for c in log.cmd[k])
            writer.write_message(
                "/cmd_vel",
                schemas["geometry_msgs/msg/Twist"],
                {
                    "linear": {"x": v, "y": 0.0, "z": 0.0},
                    "angular": {"x": 0.0, "y": 0.0, "z": w},
                },
                log_time=ns,
                publish_time=ns,
                sequence=k,
            )
        writer.add_metadata(
            "episode",
            {"episode": str(episode), "outcome": log.outcome, "simulator": "narmax-pipe scitos"},
        )
        writer.finish()
    return path
