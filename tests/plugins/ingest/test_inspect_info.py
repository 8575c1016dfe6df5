"""pipe inspect, issue 31 item 8: the nominal rate, why a suggestion is missing, and the bag's info."""

from __future__ import annotations

import pytest

from plugins.ingest.bag_info import qos_summary
from plugins.ingest.inspect import inspect_path
from plugins.ingest.inspect_suggest import nominal_rate, render
from tests.docs.test_doc_snippets import BAGS, with_imu
from tests.plugins.ingest.rosbag_writers import write_bag, write_mcap


@pytest.mark.parametrize(("measured", "nominal"), [(19.9, 20.0), (20.2, 20.0), (4.0, 4.0), (7.96, 8.0),
                                                   (12.46, 12.5), (100.7, 100.0), (17.3, 17.3), (33.33, 33.3)])
def test_the_nominal_rate_is_the_nearest_common_rate_within_two_percent(measured, nominal):
    assert nominal_rate(measured) == nominal


def test_the_suggested_rate_is_nominal_with_the_measured_one_beside_it():
    topic = {"topic": "/cmd_vel", "type": "geometry_msgs/msg/Twist", "count": 200, "rate_hz": 19.9,
             "nominal_hz": 20.0, "jitter_ms": 1.0, "max_interval_s": 0.06, "header_stamps": "no header"}
    from plugins.ingest.inspect_suggest import suggest

    bag = {"path": "b.bag", "format": "ROS 1 bag", "messages": 200, "duration_s": 10.0, "topics": [topic]}
    report = {"bags": [bag], "suggest": suggest([bag], "b.bag"), "not_suggested": []}
    assert report["suggest"]["table.resample"]["rate"] == 20.0
    assert "20 Hz (19.9 measured)" in render(report)
    assert "rate: 20.0  # nominal; measured 19.9 Hz on /cmd_vel" in render(report)


def test_without_odometry_it_says_why_and_that_the_imu_could_stand_in(tmp_path):
    report = inspect_path(str(with_imu(BAGS / "train.bag", tmp_path / "imu.bag")))
    assert "ingest.topics" not in report["suggest"]
    (line,) = report["not_suggested"]
    assert "no nav_msgs/Odometry topic" in line and "the IMU /imu/data (sensor_msgs/msg/Imu) could stand in" in line
    assert "imu_w: /imu/data.angular_velocity.z" in line
    assert f"Not suggested: {line}" in render(report)


@pytest.mark.parametrize(("make", "serialization", "compression"), [
    (lambda p: write_bag(p / "run.bag", "ros1", n=12), "ros1", "none"),
    (lambda p: write_bag(p / "run_db3", "sqlite3", n=12), "cdr", "none"),
    (lambda p: write_bag(p / "run_mcap", "mcap", n=12), "cdr", "none"),
    (lambda p: write_mcap(p / "run.mcap", "cdr", n=12), "cdr", "zstd"),
])
def test_start_end_size_serialization_and_compression_of_each_format(tmp_path, make, serialization, compression):
    bag = make(tmp_path)
    (b,) = inspect_path(str(bag))["bags"]
    assert b["start"].endswith(" UTC") and b["end_ns"] - b["start_ns"] == pytest.approx(b["duration_s"] * 1e9)
    assert b["size_bytes"] > 1000 and b["compression"] == compression
    assert {t["serialization"] for t in b["topics"]} == {serialization}
    text = render(inspect_path(str(bag)))
    assert f"start {b['start']}, end {b['end']}, size " in text and f"compression {compression}" in text


def test_the_committed_ros1_bag_is_bz2():
    (b,) = inspect_path(str(BAGS / "train.bag"))["bags"]
    assert b["compression"] == "bz2" and b["start"] == "2024-07-03 09:46:40.000 UTC"


def test_qos_profiles_as_ros2_humble_and_jazzy_store_them():
    humble = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 0\n"
              "    nsec: 0\n  avoid_ros_namespace_conventions: false\n")
    assert qos_summary(humble) == "reliable, volatile, unknown"
    jazzy = [{"history": "keep_last", "depth": 10, "reliability": "best_effort", "durability": "volatile"}]
    assert qos_summary(jazzy) == "best_effort, volatile, keep_last 10"
    assert qos_summary([]) is None and qos_summary("not: [yaml") is None


def test_a_ros2_bags_stored_qos_is_read_from_its_metadata(tmp_path):
    from plugins.ingest.bag_info import bag_details

    bag = write_bag(tmp_path / "run_db3", "sqlite3", n=5)
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("offered_qos_profiles: []", (
        "offered_qos_profiles:\n      - history: 1\n        depth: 10\n        reliability: 1\n"
        "        durability: 1\n        liveliness: 1\n        avoid_ros_namespace_conventions: false"), 1))
    info, topics = bag_details(bag, "ROS 2 bag (sqlite3)")
    assert info["compression"] == "none" and info["size_bytes"] > 1000
    assert topics["/scan"] == {"serialization": "cdr", "qos": "reliable, transient_local, keep_last 10"}
    assert "qos" not in topics["/cmd_vel"]
