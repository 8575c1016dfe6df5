"""Regenerate the example bags of docs/own-logs.md: a robot that is not the Scitos.

A small base (0.22 m radius, 0.5 m/s, 1.2 rad/s) with a 1,081-beam, 270-degree
laser publishing at 12 Hz, driven through the built-in ``door`` scenario by the
simulator's hard-wired controller at its own 4 Hz, recorded as a robot would
record it: ``/front_laser/scan`` (LaserScan, frame ``front_laser``), ``/tf``
(``odom -> base_link`` at every scan), ``/tf_static`` (``base_link ->
front_laser``) and ``/mobile_base/cmd_vel`` (Twist, one per control tick).

- ``train.bag``: three runs from region A in one ROS 1 bag (bz2-compressed
  chunks), a pause of a few seconds between runs (ingest with ``episodes: gap``);
- ``check.bag``: two further runs (another seed), for validation.

The laser reports whole millimetres (``resolution``), as real drivers do; that
is also what keeps the bags small (about 40 KiB per run).

Run from the repository root: ``python tests/data/own_robot/make_bag.py``
(seconds; the same bytes every time for the same library versions).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from plugins.scitos.controllers import ModelController
from plugins.scitos.episode import EpisodeLog, EpisodeSettings, run_episode
from plugins.scitos.laser import LaserSpec
from plugins.scitos.robot import RobotSpec
from plugins.scitos.world import load_world

HERE = Path(__file__).resolve().parent
LASER = LaserSpec.from_fov(
    1081, 270.0, range_min=0.05, range_max=8.0, noise=0.01, rate_hz=8.0, resolution=0.001
)
ROBOT = RobotSpec(radius=0.22, v_max=0.5, omega_max=1.2, accel_max=0.8, alpha_max=2.0)
SETTINGS = EpisodeSettings(dt=0.25, max_time=40.0)
EPOCH_NS = 1_720_000_000 * 10**9  # the recording's first stamp
PAUSE_NS = 5 * 10**9  # between two runs in one bag
LASER_X = 0.0  # the laser sits at the base's centre (door features are measured from it)
TOPICS = {
    "/front_laser/scan": "sensor_msgs/msg/LaserScan",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/mobile_base/cmd_vel": "geometry_msgs/msg/Twist",
}


def simulate(seed: int, runs: int) -> list[EpisodeLog]:
    """``runs`` closed-loop runs from seeded region-A starts."""
    world = load_world("door")
    starts_seq, *noise_seqs = np.random.SeedSequence(seed).spawn(runs + 1)
    starts = world.regions["A"].sample(np.random.default_rng(starts_seq), runs)
    logs = []
    for start, seq in zip(starts, noise_seqs, strict=True):
        controller = ModelController(LASER)
        log = run_episode(world, start, controller, np.random.default_rng(seq), LASER, ROBOT, SETTINGS)
        if log.outcome != "success":
            raise RuntimeError(f"a run from {start} ended in {log.outcome}")
        logs.append(log)
    return logs


def _typestore(ros1: bool):
    if not ros1:
        return get_typestore(Stores.ROS2_HUMBLE)
    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    return ts


def _messages(ts, ros1: bool, logs: list[EpisodeLog]):
    """``(stamp_ns, topic, message)`` of every run, in time order, runs one after the other."""
    T = ts.types

    def header(ns: int, frame: str):
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        extra = {"seq": 0} if ros1 else {}
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    def transform(ns: int, parent: str, child: str, x: float, y: float, theta: float):
        V3 = T["geometry_msgs/msg/Vector3"]
        q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(theta / 2), w=np.cos(theta / 2))
        tr = T["geometry_msgs/msg/Transform"](translation=V3(x=x, y=y, z=0.0), rotation=q)
        return T["tf2_msgs/msg/TFMessage"](transforms=[
            T["geometry_msgs/msg/TransformStamped"](header=header(ns, parent), child_frame_id=child, transform=tr)
        ])

    out = [(EPOCH_NS, "/tf_static", transform(EPOCH_NS, "base_link", "front_laser", LASER_X, 0.0, 0.0))]
    V3 = T["geometry_msgs/msg/Vector3"]
    start = EPOCH_NS
    for log in logs:
        stream = log.scans
        for ns, (x, y, theta), ranges in zip(stream.t_ns, stream.pose, stream.ranges, strict=True):
            t = start + ns
            scan = T["sensor_msgs/msg/LaserScan"](
                header=header(t, "front_laser"), angle_min=LASER.angle_min, angle_max=LASER.angle_max,
                angle_increment=LASER.angle_increment, time_increment=0.0, scan_time=1.0 / LASER.rate_hz,
                range_min=LASER.range_min, range_max=LASER.range_max,
                ranges=ranges.astype(np.float32), intensities=np.zeros(0, np.float32),
            )
            out.append((t, "/tf", transform(t, "odom", "base_link", x, y, theta)))
            out.append((t, "/front_laser/scan", scan))
        for k, (v, w) in enumerate(log.cmd.tolist()):
            twist = T["geometry_msgs/msg/Twist"](linear=V3(x=v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=w))
            out.append((start + round(log.t[k] * 1e9), "/mobile_base/cmd_vel", twist))
        start += stream.t_ns[-1] + PAUSE_NS
    order = {"/tf_static": 0, "/tf": 1, "/front_laser/scan": 2, "/mobile_base/cmd_vel": 3}
    return sorted(out, key=lambda m: (m[0], order[m[1]]))


def write_bag(path: Path, logs: list[EpisodeLog], ros1: bool) -> Path:
    """Write ``logs`` as a ROS 1 bag (bz2 chunks) or a ROS 2 sqlite3 bag folder."""
    if path.exists():
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    ts = _typestore(ros1)
    if ros1:
        writer = Ros1Writer(path)
        writer.set_compression(Ros1Writer.CompressionFormat.BZ2)
        serialize = ts.serialize_ros1
    else:
        writer = Ros2Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3)
        serialize = ts.serialize_cdr
    with writer as w:
        conns = {topic: w.add_connection(topic, typ, typestore=ts) for topic, typ in TOPICS.items()}
        for ns, topic, msg in _messages(ts, ros1, logs):
            w.write(conns[topic], ns, serialize(msg, TOPICS[topic]))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="folder to write into")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name, seed, runs, ros1 in (("train.bag", 21, 3, True), ("check.bag", 22, 2, True)):
        path = write_bag(args.out / name, simulate(seed, runs), ros1)
        size = sum(f.stat().st_size for f in path.rglob("*")) if path.is_dir() else path.stat().st_size
        print(f"{path}: {size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
