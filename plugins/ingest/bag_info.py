"""What ``ros2 bag info`` and ``mcap info`` show of a bag besides its topics: size, serialization,
compression and each topic's QoS, read from the bag's own index and metadata (no message pass).

The fields a format does not have are left out, never guessed: a ROS 1 bag has no QoS (its
connections may be latched, which is shown instead); an MCAP file or a ROS 2 bag with no stored
QoS profile shows none. Library code: no engine, no pluggy; it never raises (a field it cannot
read is left out), because the message pass of ``inspect.py`` reports what is wrong with a bag.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import yaml
from mcap.reader import make_reader

# rclcpp's enums as ROS 2 Foxy-Humble store them in metadata.yaml (newer bags store the names)
RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown"}
DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown"}
HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}


def size_bytes(path: Path) -> int:
    """The bag's bytes on disk: the file, or every file of a bag folder."""
    if path.is_dir():
        return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return path.stat().st_size


def qos_summary(profiles) -> str | None:
    """``reliable, transient_local, keep_last 10`` of a topic's offered QoS profiles (a YAML string or list)."""
    if isinstance(profiles, str):
        try:
            profiles = yaml.safe_load(profiles)
        except yaml.YAMLError:
            return None
    if not isinstance(profiles, list) or not profiles or not isinstance(profiles[0], dict):
        return None
    seen = []
    for p in profiles:
        history = _name(p.get("history"), HISTORY)
        depth = p.get("depth")
        parts = [_name(p.get("reliability"), RELIABILITY), _name(p.get("durability"), DURABILITY),
                 f"{history} {depth}" if history == "keep_last" and depth else history]
        text = ", ".join(x for x in parts if x)
        if text and text not in seen:
            seen.append(text)
    return "; ".join(seen) or None


def _name(value, names: dict[int, str]) -> str | None:
    if value is None:
        return None
    return names.get(value, str(value)) if isinstance(value, int) else str(value).lower()


def _ros2_metadata(folder: Path) -> tuple[dict, dict[str, dict]]:
    """(bag fields, per-topic fields) of a ROS 2 bag folder's metadata.yaml."""
    info = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    mode = (info.get("compression_mode") or "").lower()
    fmt = info.get("compression_format") or ""
    bag = {"compression": f"{fmt} ({mode})" if fmt and mode not in ("", "none") else "none"}
    topics: dict[str, dict] = {}
    for entry in info.get("topics_with_message_count") or []:
        meta = entry.get("topic_metadata") or {}
        topic = {"serialization": meta.get("serialization_format")}
        qos = qos_summary(meta.get("offered_qos_profiles"))
        if qos:
            topic["qos"] = qos
        topics[meta.get("name")] = topic
    return bag, topics


def _mcap(path: Path) -> tuple[dict, dict[str, dict]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        return {}, {}
    kinds = sorted({c.compression or "none" for c in summary.chunk_indexes}) or ["none"]
    topics: dict[str, dict] = {}
    for channel in summary.channels.values():
        topic = {"serialization": channel.message_encoding}
        qos = qos_summary((channel.metadata or {}).get("offered_qos_profiles"))
        if qos:
            topic["qos"] = qos
        topics[channel.topic] = topic
    return {"compression": ", ".join(kinds)}, topics


def _ros1(path: Path) -> tuple[dict, dict[str, dict]]:
    from rosbags.rosbag1 import Reader

    with Reader(path) as reader:
        kinds = sorted({_compression(c.decompressor) for c in reader.chunks.values()}) or ["none"]
        topics = {c.topic: {"serialization": "ros1", **({"qos": "latched"} if c.ext.latching else {})}
                  for c in reader.connections}
    return {"compression": ", ".join(kinds)}, topics


def _compression(decompressor) -> str:
    module = getattr(decompressor, "__module__", "") or ""
    return "bz2" if "bz2" in module else "lz4" if "lz4" in module else "none"


def bag_details(path: Path, fmt: str) -> tuple[dict, dict[str, dict]]:
    """(bag fields: size_bytes, compression; per-topic fields: serialization, qos) of the bag at ``path``."""
    bag: dict = {"size_bytes": size_bytes(path)}
    topics: dict[str, dict] = {}
    with contextlib.suppress(Exception):  # a damaged index: the message pass says what is wrong
        if path.is_dir():
            extra, topics = _ros2_metadata(path)
        elif fmt.startswith("mcap"):
            extra, topics = _mcap(path)
        elif path.suffix == ".bag":
            extra, topics = _ros1(path)
        elif (path.parent / "metadata.yaml").is_file():  # a .db3 or .mcap file of a ROS 2 bag folder
            extra, topics = _ros2_metadata(path.parent)
        else:
            extra = {}
        bag.update(extra)
    return bag, topics
