"""The numpy/struct CDR decoders against rosbags' serialiser (an independent CDR implementation)."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from plugins.ingest import cdr

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
THETA = 0.7


def ser(msg, typename: str, little: bool) -> bytes:
    return bytes(TS.serialize_cdr(msg, typename, little_endian=little))


def header(frame: str):
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=12, nanosec=500_000_000), frame_id=frame
    )


def pose():
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=1.0, y=-2.0, z=0.5),
        orientation=T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=np.sin(THETA / 2), w=np.cos(THETA / 2)
        ),
    )


def twist():
    v3 = T["geometry_msgs/msg/Vector3"]
    return T["geometry_msgs/msg/Twist"](
        linear=v3(x=0.3, y=9.0, z=9.0), angular=v3(x=9.0, y=9.0, z=-0.2)
    )


# frame ids of every length modulo 8 move the fields after the header through every alignment
FRAMES = ["", "a", "ab", "abc", "laser", "base_link", "map_1234", "odom_frame_x"]


@pytest.mark.parametrize("little", [True, False])
@pytest.mark.parametrize("frame", FRAMES)
def test_laser_scan(little, frame):
    ranges = np.linspace(0.1, 4.0, 682, dtype=np.float32)
    ranges[5] = np.inf
    msg = T["sensor_msgs/msg/LaserScan"](
        header=header(frame), angle_min=-1.0, angle_max=1.0, angle_increment=0.01, time_increment=0.0,
        scan_time=0.1, range_min=0.02, range_max=4.0, ranges=ranges, intensities=np.ones(682, np.float32),
    )  # fmt: skip
    payload = ser(msg, "sensor_msgs/msg/LaserScan", little)
    scan = cdr.decode_scan(payload)
    np.testing.assert_array_equal(scan.ranges, ranges)
    assert scan.stamp == 12.5 and scan.range_max == 4.0
    assert scan.angle_increment == pytest.approx(0.01) and scan.angle_min == -1.0
    assert not scan.ranges.flags.owndata  # a view of the payload, no copy
    np.testing.assert_array_equal(cdr.stack_ranges([scan, scan]), np.stack([ranges, ranges]))


@pytest.mark.parametrize("little", [True, False])
@pytest.mark.parametrize("frame", FRAMES)
def test_small_messages(little, frame):
    assert cdr.decode_twist(ser(twist(), "geometry_msgs/msg/Twist", little)) == (0.3, -0.2)
    stamped = T["geometry_msgs/msg/TwistStamped"](header=header(frame), twist=twist())
    assert cdr.decode_twist_stamped(ser(stamped, "geometry_msgs/msg/TwistStamped", little)) == (
        0.3,
        -0.2,
    )
    for typename, msg in (
        (
            "geometry_msgs/msg/PoseStamped",
            T["geometry_msgs/msg/PoseStamped"](header=header(frame), pose=pose()),
        ),
        (
            "geometry_msgs/msg/PoseWithCovarianceStamped",
            T["geometry_msgs/msg/PoseWithCovarianceStamped"](
                header=header(frame),
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=pose(), covariance=np.arange(36.0)
                ),
            ),
        ),
    ):
        p = cdr.decode_pose_stamped(ser(msg, typename, little))
        assert (p.stamp, p.x, p.y) == (12.5, 1.0, -2.0) and p.theta == pytest.approx(
            THETA, abs=1e-12
        )
    odom = T["nav_msgs/msg/Odometry"](
        header=header(frame),
        child_frame_id=frame[::-1] + "x",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(), covariance=np.arange(36.0)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist(), covariance=np.arange(36.0)),
    )
    payload = ser(odom, "nav_msgs/msg/Odometry", little)
    assert cdr.decode_odometry_twist(payload) == (0.3, -0.2)
    assert cdr.decode_odometry_pose(payload).theta == pytest.approx(THETA, abs=1e-12)


def test_bad_payloads_are_cdr_errors():
    payload = ser(
        T["geometry_msgs/msg/PoseStamped"](header=header("map"), pose=pose()),
        "geometry_msgs/msg/PoseStamped",
        True,
    )
    with pytest.raises(cdr.CdrError, match="truncated PoseStamped"):
        cdr.decode_pose_stamped(payload[:30])
    with pytest.raises(cdr.CdrError, match="unsupported CDR encapsulation 00 03"):
        cdr.decode_scan(b"\x00\x03\x00\x00" + payload[4:])
    with pytest.raises(cdr.CdrError, match="LaserScan"):
        cdr.decode_scan(payload[:12])
    assert cdr.canonical_type("sensor_msgs/LaserScan") == "sensor_msgs/msg/LaserScan"
