"""Write a command sequence as files to replay: CSV, and a bag of ``geometry_msgs/Twist`` (rosbags).

The bag has one topic (``/cmd_vel`` by default) with one message per tick, logged at
``start + k / rate`` seconds: ``rosbag play`` (ROS 1) or ``ros2 bag play`` (ROS 2, sqlite3 or
MCAP storage) publishes it at the designed rate. Twist has no header, so the log time is the
only clock. Library code: numpy and rosbags only.
"""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

TWIST = "geometry_msgs/msg/Twist"
FORMATS = ("ros1", "ros2", "mcap")  # a ROS 1 .bag, a ROS 2 bag folder with sqlite3 or MCAP storage


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> Path:
    """One row per tick, a header line of the column names; floats as repr (round-trip exact)."""
    names = list(columns)
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(names)
        for row in zip(*(columns[c].tolist() for c in names), strict=True):
            out.writerow([repr(x) for x in row])
    return path


def write_twist_bag(path: Path, t: np.ndarray, v: np.ndarray, omega: np.ndarray, *, topic: str = "/cmd_vel",
                    fmt: str = "ros1", start: float = 0.0) -> Path:
    """The commands as Twist messages (linear.x = v, angular.z = omega) at log times ``start + t``."""
    if path.exists():
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    if fmt == "ros1":
        store = get_typestore(Stores.ROS1_NOETIC)
        writer, serialize = Ros1Writer(path), store.serialize_ros1
    else:
        store = get_typestore(Stores.ROS2_HUMBLE)
        plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
        writer, serialize = Ros2Writer(path, version=9, storage_plugin=plugin), store.serialize_cdr
    vec, twist = store.types["geometry_msgs/msg/Vector3"], store.types[TWIST]
    stamps = np.round((start + np.asarray(t)) * 1e9).astype(np.int64)
    with writer as w:
        conn = w.add_connection(topic, TWIST, typestore=store)
        for ns, vx, wz in zip(stamps.tolist(), np.asarray(v).tolist(), np.asarray(omega).tolist(), strict=True):
            msg = twist(linear=vec(x=vx, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=wz))
            w.write(conn, ns, serialize(msg, TWIST))
    return path
