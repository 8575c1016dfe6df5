"""Write a ROS 1 bag of a robot whose response to its velocity commands is known exactly.

The second worked path of docs/own-logs.md identifies how a base responds to
``cmd_vel``. This script records such a base with a known truth:

- ``/cmd_vel`` (``geometry_msgs/Twist``, no header) at the controller's 20 Hz:
  piecewise-constant commands, each level held for 0.5-2 s (uniform), linear
  speed uniform in [0, 0.5] m/s and turn rate uniform in [-1, 1] rad/s, as a
  teleoperated robot driving around a room;
- the base follows each command through a first-order lag (time constants
  ``TAU_V`` and ``TAU_W``), with a small white disturbance at every 25 ms step
  (wheel slip); the lag is integrated exactly with the command held between
  ticks (zero-order hold), so at 20 Hz the truth is the ARX model
  ``y(k) = a y(k-1) + s (1 - a) u(k-1)``, ``a = exp(-0.05 / tau)``;
- ``/odom`` (``nav_msgs/Odometry``) at 40 Hz reports the twist scaled by the
  odometry's calibration error (``SCALE_V``, ``SCALE_W``: wheel radius and
  wheel base off by a few percent), and the pose integrated from it.

Log times equal the header stamps. ``python tests/data/own_robot/make_response_bag.py``
rewrites the committed ``response.bag`` (the same messages; the bytes, and the last bit of a
float, can vary with the versions of numpy and of the bz2 library).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

HERE = Path(__file__).resolve().parent
TAU_V, TAU_W = 0.30, 0.15  # s: time constants of the linear and angular response
SCALE_V, SCALE_W = 1.05, 0.90  # odometry / true twist
NOISE_V, NOISE_W = 0.002, 0.004  # std of the per-step disturbance (m/s, rad/s)
CMD_HZ, ODOM_HZ = 20, 40
EPOCH_NS = 1_720_000_000 * 10**9
STORE = get_typestore(Stores.ROS1_NOETIC)


def true_arx(dt: float = 1 / CMD_HZ) -> dict[str, dict[str, float]]:
    """The coefficients a model at step ``dt`` must find: {output: {term: coefficient}}."""
    av, aw = math.exp(-dt / TAU_V), math.exp(-dt / TAU_W)
    return {
        "odom_v": {"odom_v(k-1)": av, "cmd_v(k-1)": SCALE_V * (1 - av)},
        "odom_w": {"odom_w(k-1)": aw, "cmd_w(k-1)": SCALE_W * (1 - aw)},
    }


def commands(seconds: float, rng: np.random.Generator) -> np.ndarray:
    """(ticks, 2) commands at CMD_HZ: levels held for 0.5-2 s."""
    n = int(round(seconds * CMD_HZ))
    out = np.zeros((n, 2))
    k = 0
    while k < n:
        hold = int(round(rng.uniform(0.5, 2.0) * CMD_HZ))
        out[k:k + hold] = (rng.uniform(0.0, 0.5), rng.uniform(-1.0, 1.0))
        k += hold
    return out


def respond(cmd: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(steps, 2) true twist at ODOM_HZ: first-order lags of the held commands, plus slip."""
    sub = ODOM_HZ // CMD_HZ
    a = np.exp(-1 / ODOM_HZ / np.array([TAU_V, TAU_W]))
    u = np.repeat(cmd, sub, axis=0)  # zero-order hold between command ticks
    noise = rng.normal(size=u.shape) * np.array([NOISE_V, NOISE_W])
    twist = np.zeros_like(u)
    for j in range(1, len(u)):  # state at step j: the command of step j-1 acted over one step
        twist[j] = a * twist[j - 1] + (1 - a) * u[j - 1] + noise[j]
    return twist


def _odometry(t_ns: int, seq: int, x: float, y: float, th: float, v: float, w: float):
    T = STORE.types
    stamp = T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    V3 = T["geometry_msgs/msg/Vector3"]
    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2))
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=q)
    twist = T["geometry_msgs/msg/Twist"](linear=V3(x=v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=w))
    cov = np.zeros(36)
    return T["nav_msgs/msg/Odometry"](
        header=T["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id="odom"), child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
    )


def write_response_bag(path: Path, seconds: float = 120.0, seed: int = 7) -> Path:
    """Write the bag (see the module docstring) to ``path``; returns it."""
    rng = np.random.default_rng(seed)
    cmd = commands(seconds, rng)
    odom = respond(cmd, rng) * np.array([SCALE_V, SCALE_W])
    T = STORE.types
    V3 = T["geometry_msgs/msg/Vector3"]
    path.unlink(missing_ok=True)
    writer = Writer(path)
    writer.set_compression(Writer.CompressionFormat.BZ2)
    x = y = th = 0.0
    with writer as w:
        c_cmd = w.add_connection("/cmd_vel", "geometry_msgs/msg/Twist", typestore=STORE)
        c_odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=STORE)
        sub = ODOM_HZ // CMD_HZ
        for j, (v, om) in enumerate(odom):
            t = EPOCH_NS + j * (10**9 // ODOM_HZ)
            if j % sub == 0:
                cv, cw = cmd[j // sub]
                msg = T["geometry_msgs/msg/Twist"](linear=V3(x=cv, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=cw))
                w.write(c_cmd, t, STORE.serialize_ros1(msg, "geometry_msgs/msg/Twist"))
            odo = _odometry(t, j, x, y, th, float(v), float(om))
            w.write(c_odom, t, STORE.serialize_ros1(odo, "nav_msgs/msg/Odometry"))
            x += v * math.cos(th) / ODOM_HZ
            y += v * math.sin(th) / ODOM_HZ
            th = math.atan2(math.sin(th + om / ODOM_HZ), math.cos(th + om / ODOM_HZ))
    return path


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "response.bag")
    args = parser.parse_args()
    print(write_response_bag(args.out), args.out.stat().st_size, "bytes")
