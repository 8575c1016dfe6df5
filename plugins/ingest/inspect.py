"""What is in a bag, and the config lines to read it (``pipe inspect PATH``).

For every bag ``ingest.rosbag`` reads (a ROS 1 ``.bag``, a ROS 2 folder with
sqlite3 or MCAP storage, a ``.mcap`` file in ros1, cdr or json encoding, an
unindexed ROS 1 bag read from its start), per topic: the message type, the
count, the span of log times, the rate (the inverse of the median interval
between log times), the jitter (the intervals' median absolute deviation
times 1.4826: their standard deviation for normal jitter, unmoved by the
pauses between runs) and the longest interval; whether the messages carry a header stamp (decoded
from the first ``SAMPLE`` messages: present, zero, or no header); and for
``sensor_msgs/LaserScan`` topics the beam count, field of view, angle
increment and range limits of the first scan. Of the bag, what ``ros2 bag info`` and
``mcap info`` show: start, end, duration, size, and from its index or metadata the
serialization, compression and each topic's QoS where the format has them (``bag_info.py``).

From that it suggests the lines of a config, by stated rules:

* ``topics:`` of ``ingest.rosbag``: the LaserScan topic; the command topic
  (Twist or TwistStamped, one named ``cmd_vel`` first); the pose topic
  (Odometry, then PoseWithCovarianceStamped, PoseStamped, then ``/tf`` with
  ``pose_frame`` the child frame ``base_link``/``base_footprint`` if present);
* ``columns:`` of ``ingest.topics``: the command's and the odometry's linear.x
  and angular.z (``clock:`` the odometry topic), for identifying the response
  to commands;
* ``rate:`` of ``table.resample``: the command topic's nominal rate (the controller's): the
  measured rate rounded to the nearest common rate (1, 2, 2.5, 4, 5, 8, 10, 12.5, 15, 20, 25,
  30, 40, 50, 60, 100, ... Hz) when within 2% of it, else to three significant digits (a
  recorder's clock makes 20 Hz read 19.9); the measured rate is shown beside it;
* a line for each suggestion it could not make, with the reason (no odometry for the response
  model, and what could stand in: an IMU's yaw rate);
* ``episodes: gap`` when the scan topic falls silent for longer than ten of
  its periods, with ``gap`` the geometric mean of ten periods and the longest
  silence (three significant digits): far from both.

Library code: no engine, no pluggy; problems raise ``InputError``.
"""

from __future__ import annotations

import contextlib
import json
import math
import mmap
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from mcap.reader import NonSeekingReader, make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.msg import normalize_msgtype

from plugins.errors import InputError
from plugins.ingest import ros1_stream
from plugins.ingest.bag_info import bag_details
from plugins.ingest.cdr import canonical_type
from plugins.ingest.fields import header_stamp_ns
from plugins.ingest.inspect_suggest import SCAN_T, TF_T, nominal_rate, suggest, unsuggested
from plugins.ingest.mcap_reader import schema_deserializer
from plugins.ingest.rosbag_reader import resolve_bags

SAMPLE = 20  # messages per topic decoded for header stamps, laser geometry, tf frames


@dataclass
class TopicStats:
    """One topic of one bag: what the inspection found."""

    topic: str
    type: str
    times: list[int] = field(default_factory=list)  # log times, ns
    samples: list = field(default_factory=list)  # the first SAMPLE decoded messages
    undecodable: str | None = None

    def summary(self) -> dict:
        t = np.sort(np.array(self.times, dtype=np.int64))
        out: dict = {"topic": self.topic, "type": self.type, "count": len(t)}
        if len(t) > 1:
            dt = np.diff(t)  # ns, exact
            med = float(np.median(dt))
            mad = float(np.median(np.abs(dt - med)))
            out.update(duration_s=float((t[-1] - t[0]) / 1e9),
                       rate_hz=1e9 / med if med > 0 else None,
                       nominal_hz=nominal_rate(1e9 / med) if med > 0 else None,
                       jitter_ms=1.4826 * mad / 1e6, max_interval_s=float(dt.max() / 1e9))
        out["header_stamps"] = self._stamps()
        if self.type == SCAN_T and self.samples:
            out["laser"] = _laser(self.samples[0])
        if self.type == TF_T and self.samples:
            out["tf_frames"] = _tf_frames(self.samples)
        if self.undecodable:
            out["undecodable"] = self.undecodable
        return out

    def _stamps(self) -> str:
        if not self.samples:
            return "not decoded" if self.undecodable else "no messages"
        stamps = [header_stamp_ns(m) for m in self.samples]
        if all(s is None for s in stamps):
            return "no header"
        return "zero" if all(not s for s in stamps) else "present"


def _get(msg, name):
    return msg.get(name) if isinstance(msg, dict) else getattr(msg, name)


def _laser(msg) -> dict:
    n = len(_get(msg, "ranges"))
    inc = float(_get(msg, "angle_increment"))
    span = abs(inc) * (n - 1)
    full = abs(abs(inc) * n - 2 * math.pi) < abs(inc) / 2  # n beams over a full circle, none repeated
    return {"beams": n, "fov_deg": math.degrees(abs(inc) * n if full else span),
            "angle_increment_deg": math.degrees(inc), "range_min": float(_get(msg, "range_min")),
            "range_max": float(_get(msg, "range_max"))}


def _tf_frames(samples: list) -> list[str]:
    pairs = []
    for m in samples:
        for tr in _get(m, "transforms"):
            pair = f"{_get(_get(tr, 'header'), 'frame_id')} -> {_get(tr, 'child_frame_id')}"
            if pair not in pairs:
                pairs.append(pair)
    return pairs


def _note(stats: dict[str, TopicStats], topic: str, type_: str, t: int, decode, raw) -> None:
    s = stats.get(topic)
    if s is None:
        s = stats[topic] = TopicStats(topic, canonical_type(type_))
    s.times.append(int(t))
    if len(s.samples) < SAMPLE and s.undecodable is None:
        try:
            s.samples.append(decode(raw))
        except Exception as exc:  # noqa: BLE001 - a topic we cannot decode is reported, not fatal
            s.undecodable = f"{type(exc).__name__}: {exc}"


def _mcap_topics(path: Path) -> tuple[dict[str, TopicStats], str | None]:
    """Topics of an MCAP file; one without a readable summary is streamed as far as it goes."""
    try:
        return _mcap_pass(path, seeking=True), None
    except Exception as exc:  # noqa: BLE001 - mcap's record errors
        first = f"{type(exc).__name__}: {exc}"
    stats: dict[str, TopicStats] = {}
    try:
        _mcap_pass(path, seeking=False, stats=stats)
    except Exception as exc:  # noqa: BLE001
        n = sum(len(s.times) for s in stats.values())
        return stats, (f"not readable whole ({first}); streamed from its start: unreadable after "
                       f"{n} messages ({type(exc).__name__}); ingest.rosbag with on_error: skip "
                       "keeps that part")
    return stats, f"its index is unreadable ({first}); streamed from its start"


def _mcap_pass(path: Path, seeking: bool, stats: dict | None = None) -> dict[str, TopicStats]:
    stats = {} if stats is None else stats
    decoders: dict[int, object] = {}
    with open(path, "rb") as f:
        reader = make_reader(f) if seeking else NonSeekingReader(f, validate_crcs=True)
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            fn = decoders.get(channel.id)
            if fn is None:
                if channel.message_encoding == "json":
                    fn = json.loads
                else:
                    try:
                        fn = schema_deserializer(schema)
                    except ValueError as exc:
                        fn = _fails(str(exc))
                decoders[channel.id] = fn
            _note(stats, channel.topic, schema.name if schema else "", msg.log_time, fn, msg.data)
    return stats


def _fails(why: str):
    def decode(_raw):
        raise ValueError(why)
    return decode


def _bag_topics(path: Path) -> tuple[dict[str, TopicStats], str | None]:
    """Topics of a bag rosbags opens; an unindexed ROS 1 bag is streamed from its start."""
    stats: dict[str, TopicStats] = {}
    store = get_typestore(Stores.ROS1_NOETIC if path.suffix == ".bag" else Stores.ROS2_HUMBLE)
    try:
        reader = AnyReader([path], default_typestore=store)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises many types; the message is kept
        if path.suffix != ".bag":
            raise InputError(f"cannot open the bag: {exc}", source=str(path)) from None
        return _ros1_stream_topics(path), f"not opened by rosbags ({exc}): read from its start"
    try:
        for conn, t, raw in reader.messages():
            _note(stats, conn.topic, conn.msgtype, t, lambda r, c=conn: reader.deserialize(r, c.msgtype), raw)
    finally:
        with contextlib.suppress(Exception):
            reader.close()
    return stats, None


def _ros1_stream_topics(path: Path) -> dict[str, TopicStats]:
    stats: dict[str, TopicStats] = {}
    store = get_typestore(Stores.ROS1_NOETIC)
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
        try:
            for conn, t, raw in ros1_stream.stream_messages(data):
                name = normalize_msgtype(conn.msgtype)
                if name not in store.fielddefs:
                    with contextlib.suppress(Exception):
                        store.register(get_types_from_msg(conn.msgdef, name))
                _note(stats, conn.topic, name, t, lambda r, n=name: store.deserialize_ros1(r, n), raw)
        except (ros1_stream.Cut, ValueError):
            pass  # read as far as it goes, as ingest.rosbag with on_error: skip does
    return stats


def inspect_bag(path: Path) -> dict:
    """The report of one bag: format, span, and every topic's summary (see the module docstring)."""
    fmt = _format(path)
    note = None
    try:
        if fmt.startswith("mcap"):
            stats, note = _mcap_topics(path)
        else:
            stats, note = _bag_topics(path)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - a reader's own error types
        raise InputError(f"cannot read it ({type(exc).__name__}: {exc}); ingest.rosbag with "
                         "on_error: skip keeps its readable part", source=str(path)) from None
    details, per_topic = bag_details(path, fmt)
    topics = [{**stats[t].summary(), **per_topic.get(t, {})} for t in sorted(stats)]
    times = [t for s in stats.values() for t in s.times]
    out = {"path": str(path), "format": fmt, "messages": len(times),
           "duration_s": (max(times) - min(times)) / 1e9 if times else 0.0, "topics": topics}
    if times:
        out.update(start_ns=min(times), end_ns=max(times), start=_utc(min(times)), end=_utc(max(times)))
    out.update(details)
    if note:
        out["note"] = note
    return out


def _utc(ns: int) -> str:
    """A log time as ``2024-07-03 09:46:40.125 UTC`` (the clock of the recording machine)."""
    stamp = datetime.fromtimestamp(ns / 1e9, tz=UTC)
    return stamp.strftime("%Y-%m-%d %H:%M:%S.") + f"{stamp.microsecond // 1000:03d} UTC"


def _format(path: Path) -> str:
    if path.is_dir():
        meta = (path / "metadata.yaml").read_text(errors="replace") if (path / "metadata.yaml").exists() else ""
        return "ROS 2 bag (mcap)" if "storage_identifier: mcap" in meta else "ROS 2 bag (sqlite3)"
    if path.suffix == ".bag":
        return "ROS 1 bag"
    if path.suffix == ".db3":
        return "ROS 2 bag (sqlite3)"
    with open(path, "rb") as f, contextlib.suppress(Exception):
        header = NonSeekingReader(f).get_header()
        return f"mcap ({header.profile or 'no profile'})"
    return "mcap"


def inspect_path(path: str) -> dict:
    """Every bag ``path`` names (as ingest.rosbag resolves it), and the suggested config lines."""
    bags = [inspect_bag(p) for p in resolve_bags(path)]
    return {"path": path, "bags": bags, "suggest": suggest(bags, path), "not_suggested": unsuggested(bags)}
