"""ingest.rosbag on bags written by rosbags' own writers, read back to identical rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline import DataError, SimpleContext
from plugins.ingest.stages import IngestMcapParams, IngestRosbagParams, ingest_mcap, ingest_rosbag
from tests.plugins.ingest.conftest import DT, T0, cmd_of, ranges_of
from tests.plugins.ingest.rosbag_writers import THETA, write_bag, write_mcap

TOPICS = {"scan": "/scan", "cmd": "/cmd_vel", "pose": "/pose"}


def run(tmp_path: Path, **params) -> tuple[pl.DataFrame, SimpleContext]:
    ctx = SimpleContext(files_dir=tmp_path / "files", scratch_dir=tmp_path / "scratch")
    params.setdefault("topics", TOPICS)
    table = ingest_rosbag({}, IngestRosbagParams(**params), ctx)
    return table.df.collect(), ctx


def assert_known(df: pl.DataFrame, n: int, beams: int) -> None:
    """Rows are exactly what the writer logged: ranges bit for bit, commands, poses, stamps."""
    assert df.height == n
    assert df.schema["ranges"] == pl.Array(pl.Float32, beams)
    np.testing.assert_allclose(df["t"].to_numpy(), (T0 + np.arange(n) * DT) / 1e9)
    ranges = df["ranges"].to_numpy()
    for k in range(n):
        np.testing.assert_array_equal(ranges[k], ranges_of(k, beams))
    v, w = zip(*(cmd_of(k) for k in range(n)), strict=True)
    np.testing.assert_array_equal(df["v"].to_numpy(), v)
    np.testing.assert_array_equal(df["omega"].to_numpy(), w)
    np.testing.assert_allclose(df["x"].to_numpy(), 0.1 * np.arange(n), atol=1e-12)
    np.testing.assert_allclose(df["y"].to_numpy(), -2.0)
    np.testing.assert_allclose(df["theta"].to_numpy(), THETA, atol=1e-12)


BAGS = {"ros1": "run.bag", "sqlite3": "run_db3", "mcap": "run_mcap"}


@pytest.mark.parametrize("fmt", list(BAGS))
def test_each_format_reads_back_identical_rows(tmp_path, fmt):
    bag = write_bag(tmp_path / BAGS[fmt], fmt, n=12)
    df, ctx = run(tmp_path, path=str(bag))
    assert_known(df, 12, 682)
    assert set(df["episode"]) == {bag.stem} and df["source"][0] == str(bag)
    assert ctx.metrics["messages"] == 36 and ctx.warnings == []


@pytest.mark.parametrize(
    ("fmt", "cmd_type", "pose_type"),
    [
        ("ros1", "TwistStamped", "Odometry"),
        ("sqlite3", "TwistStamped", "PoseWithCovarianceStamped"),
        ("ros1", "Twist", "PoseWithCovarianceStamped"),
        ("mcap", "Twist", "Odometry"),
    ],
)
def test_command_and_pose_types(tmp_path, fmt, cmd_type, pose_type):
    bag = write_bag(tmp_path / BAGS[fmt], fmt, n=6, cmd_type=cmd_type, pose_type=pose_type)
    df, _ = run(tmp_path, path=str(bag))
    assert_known(df, 6, 682)


@pytest.mark.parametrize("fmt", ["ros1", "sqlite3"])
def test_pose_of_a_child_frame_from_tf(tmp_path, fmt):
    bag = write_bag(tmp_path / BAGS[fmt], fmt, n=8, pose_type="tf")
    topics = {**TOPICS, "pose": "/tf"}
    df, _ = run(tmp_path, path=str(bag), topics=topics, pose_frame="base_link", pose_parent="odom")
    assert_known(df, 8, 682)  # the map -> odom transform (x = 100) is not taken
    with pytest.raises(DataError, match="set pose_frame"):
        run(tmp_path, path=str(bag), topics=topics)
    with pytest.raises(ValueError, match="unknown typestore 'ros3'; one of"):
        IngestRosbagParams(path=str(bag), typestore="ros3")


@pytest.mark.parametrize(("beams", "fov"), [(1081, 270.0), (720, 360.0), (1, 0.0)])
def test_odd_beam_counts(tmp_path, beams, fov):
    bag = write_bag(tmp_path / "odd.bag", "ros1", n=4, beams=beams, fov=fov)
    df, _ = run(tmp_path, path=str(bag))
    assert_known(df, 4, beams)
    if beams > 1:
        span = df["angle_increment"][0] * (beams if fov >= 360 else beams - 1)
        assert span == pytest.approx(np.deg2rad(fov), rel=1e-6)


@pytest.mark.parametrize("encoding", ["ros1", "cdr"])
def test_single_mcap_files_ros1_and_cdr(tmp_path, encoding):
    path = write_mcap(tmp_path / f"{encoding}.mcap", encoding, n=10, beams=1081, fov=270.0)
    df, _ = run(tmp_path, path=str(path))
    assert_known(df, 10, 1081)


def test_single_mcap_with_tf_pose(tmp_path):
    path = write_mcap(tmp_path / "tf.mcap", "ros1", n=5, pose_type="tf")
    df, _ = run(tmp_path, path=str(path), topics={**TOPICS, "pose": "/tf"}, pose_frame="/base_link")
    assert_known(df, 5, 682)


def test_a_folder_of_mixed_bags_one_episode_each(tmp_path):
    root = tmp_path / "logs"
    root.mkdir()
    write_bag(root / "a.bag", "ros1", n=3)
    write_bag(root / "b", "sqlite3", n=4)
    write_bag(root / "c", "mcap", n=5)
    write_mcap(root / "d.mcap", "ros1", n=6)
    df, ctx = run(tmp_path, path=str(root))
    counts = dict(df.group_by("episode").len().iter_rows())
    assert counts == {"a": 3, "b": 4, "c": 5, "d": 6}
    assert ctx.metrics["files_read"] == 4 and ctx.metrics["episodes"] == 4
    df2, _ = run(tmp_path, path=str(root / "*"))  # a glob gives the same bags
    assert df2.sort("episode", "t").equals(df.sort("episode", "t"))
    df3, _ = run(tmp_path, path=str(root / "c" / "metadata.yaml"))  # a bag by its metadata
    assert set(df3["episode"]) == {"c"} and df3.height == 5


def test_compressed_bags_read_the_same(tmp_path):
    for fmt, how in (("ros1", "bz2"), ("ros1", "lz4"), ("mcap", "zstd")):
        bag = write_bag(tmp_path / f"{how}_{BAGS[fmt]}", fmt, n=5, compress=how)
        df, _ = run(tmp_path, path=str(bag))
        assert_known(df, 5, 682)


def test_ingest_mcap_names_the_stage_for_bags(tmp_path):
    ctx = SimpleContext(files_dir=tmp_path / "f", scratch_dir=tmp_path / "s")
    for fmt in ("ros1", "sqlite3"):
        bag = write_bag(tmp_path / BAGS[fmt], fmt, n=2)
        target = bag if fmt == "ros1" else next(bag.glob("*.db3"))
        with pytest.raises(DataError, match="read it with the ingest.rosbag stage"):
            ingest_mcap({}, IngestMcapParams(path=str(target)), ctx)
    with pytest.raises(DataError, match=r"1 \.db3 files: read ROS 1 and ROS 2 bags with ingest.rosbag"):
        ingest_mcap({}, IngestMcapParams(path=str(tmp_path / BAGS["sqlite3"])), ctx)


def test_episode_splitting_and_log_times_on_a_ros1_bag(tmp_path):
    from rosbags.rosbag1 import Writer

    from tests.plugins.ingest.rosbag_writers import ROS1, _msgs

    bag = tmp_path / "split.bag"
    with Writer(bag) as w:
        conns = {}
        for k in range(9):
            t, msgs = _msgs(ROS1, k, 5, 90.0, "Twist", "PoseStamped")
            if k % 3 == 0:
                msgs["/reset"] = ("std_msgs/msg/Empty", ROS1.types["std_msgs/msg/Empty"]())
            for topic, (typ, msg) in msgs.items():
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=ROS1)
                w.write(conns[topic], t + (k >= 6) * 5 * 10**9 + 1000, ROS1.serialize_ros1(msg, typ))
    df, ctx = run(tmp_path, path=str(bag), episodes="marker", marker_topic="/reset")
    assert df["episode"].to_list() == [f"split#{1 + k // 3}" for k in range(9)]
    gap, _ = run(tmp_path, path=str(bag), episodes="gap", gap=2.0, time_source="log")
    assert gap["episode"].to_list() == ["split#0"] * 6 + ["split#1"] * 3
    assert gap["t"][6] - gap["t"][5] == pytest.approx(5.1, abs=1e-6)  # log times, not stamps


def test_upstream_files_table(tmp_path):
    from pipeline import Table

    bags = [write_bag(tmp_path / "a.bag", "ros1", n=2), write_bag(tmp_path / "b", "sqlite3", n=3)]
    ctx = SimpleContext(files_dir=tmp_path / "files", scratch_dir=tmp_path / "scratch")
    files = Table(pl.DataFrame({"path": [str(b) for b in bags]}), source="recorder")
    table = ingest_rosbag({"files": files}, IngestRosbagParams(topics=TOPICS), ctx)
    df = table.df.collect()
    assert dict(df.group_by("source").len().iter_rows()) == {"recorder/a.bag": 2, "recorder/b": 3}


@pytest.mark.slow
def test_bags_are_read_in_worker_processes_and_fingerprinted_whole(tmp_path):
    import concurrent.futures
    import multiprocessing
    import time

    from plugins.ingest.stages import IngestTopicsParams, ingest_topics, rosbag_fingerprint

    class PoolContext(SimpleContext):  # forkserver workers, as the engine's process pool
        def map(self, fn, items, desc=""):
            mp = multiprocessing.get_context("forkserver")
            with concurrent.futures.ProcessPoolExecutor(2, mp_context=mp) as pool:
                return list(pool.map(fn, items))

    root = tmp_path / "logs"
    root.mkdir()
    write_bag(root / "a.bag", "ros1", n=3)
    bag_b = write_bag(root / "b", "sqlite3", n=4)
    ctx = PoolContext(files_dir=tmp_path, scratch_dir=tmp_path / "scratch")
    df = ingest_rosbag({}, IngestRosbagParams(path=str(root), topics=TOPICS), ctx).df.collect()
    assert dict(df.group_by("episode").len().iter_rows()) == {"a": 3, "b": 4}
    topics = IngestTopicsParams(path=str(root), columns={"v": "/cmd_vel.linear.x"}, clock="/scan")
    assert ingest_topics({}, topics, ctx).df.collect().height == 7
    params = IngestRosbagParams(path=str(root))
    before = rosbag_fingerprint(params)
    time.sleep(0.01)
    (bag_b / "metadata.yaml").write_text((bag_b / "metadata.yaml").read_text() + "\n")
    assert rosbag_fingerprint(params) != before  # a change inside a bag folder rereads it
