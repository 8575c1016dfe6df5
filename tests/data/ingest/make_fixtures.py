"""Regenerate the committed ingest fixtures (run from anywhere; writes next to this file).

rosbags_tiny.mcap: 8 scans of 110 beams (/scan), a Twist per scan (/cmd_vel) and a
PoseStamped (/ground_truth/pose), written by rosbags' rosbag2 writer with MCAP storage, an
independent implementation of the format and of CDR (one uncompressed chunk).
ros2_chunked_truncated.mcap: the same messages written by mcap-ros2-support's writer in
small zstd chunks (about one scan each), cut at 30% of its size: no footer, no summary, a
partial chunk at the end; the chunks before the cut are recoverable.
"""

import shutil
import tempfile
from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer as Ros2Writer
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

HERE = Path(__file__).parent
TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


def main() -> None:
    beams, inc = 110, 2 * np.pi / 1024
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "rosbags_tiny"
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            cs = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=TS)
            cc = w.add_connection("/cmd_vel", "geometry_msgs/msg/Twist", typestore=TS)
            cp = w.add_connection(
                "/ground_truth/pose", "geometry_msgs/msg/PoseStamped", typestore=TS
            )
            for k in range(8):
                t = 1_700_000_000_000_000_000 + k * 100_000_000
                header = T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
                    frame_id="laser",
                )
                ranges = (1.0 + np.arange(beams) / 64 + k / 8).astype(np.float32)
                ranges[k] = np.inf  # one no-return beam per scan
                scan = T["sensor_msgs/msg/LaserScan"](
                    header=header,
                    angle_min=-(beams - 1) / 2 * inc,
                    angle_max=(beams - 1) / 2 * inc,
                    angle_increment=inc,
                    time_increment=0.0,
                    scan_time=0.1,
                    range_min=0.02,
                    range_max=4.0,
                    ranges=ranges,
                    intensities=np.zeros(0, np.float32),
                )
                v3 = T["geometry_msgs/msg/Vector3"]
                twist = T["geometry_msgs/msg/Twist"](
                    linear=v3(x=0.1 + 0.01 * k, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.05 * k)
                )
                pose = T["geometry_msgs/msg/PoseStamped"](
                    header=header,
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=0.0, y=-3.0 + 0.1 * k, z=0.0),
                        orientation=T["geometry_msgs/msg/Quaternion"](
                            x=0.0, y=0.0, z=np.sqrt(0.5), w=np.sqrt(0.5)
                        ),
                    ),
                )
                w.write(cs, t, TS.serialize_cdr(scan, "sensor_msgs/msg/LaserScan"))
                w.write(cc, t, TS.serialize_cdr(twist, "geometry_msgs/msg/Twist"))
                w.write(cp, t, TS.serialize_cdr(pose, "geometry_msgs/msg/PoseStamped"))
        src = next(bag.glob("*.mcap"))
        shutil.copy(src, HERE / "rosbags_tiny.mcap")
        rewrite_chunked(src, Path(tmp) / "chunked.mcap")
        data = (Path(tmp) / "chunked.mcap").read_bytes()
        (HERE / "ros2_chunked_truncated.mcap").write_bytes(data[: int(len(data) * 0.3)])


def rewrite_chunked(src: Path, dst: Path) -> None:
    """Copy every message of ``src`` into ``dst`` with mcap-ros2-support, in small chunks."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(src, "rb") as f, open(dst, "wb") as out:
        w = Ros2Writer(out, chunk_size=600)
        schemas = {}
        for schema, channel, _msg, ros in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            if schema.name not in schemas:
                schemas[schema.name] = w.register_msgdef(schema.name, schema.data.decode())
            w.write_message(
                channel.topic,
                schemas[schema.name],
                _as_dict(ros),
                log_time=_msg.log_time,
                publish_time=_msg.log_time,
            )
        w.finish()


def _as_dict(obj):
    if hasattr(obj, "__slots__"):
        return {k: _as_dict(getattr(obj, k)) for k in obj.__slots__}
    if isinstance(obj, list):
        return [_as_dict(x) for x in obj]
    return obj


if __name__ == "__main__":
    main()
