"""The config lines ``pipe inspect`` suggests, and its text rendering (rules: ``inspect.py``)."""

from __future__ import annotations

import math

SCAN_T = "sensor_msgs/msg/LaserScan"
CMD_TYPES = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped")
POSE_ORDER = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseWithCovarianceStamped",
              "geometry_msgs/msg/PoseStamped")
TF_T = "tf2_msgs/msg/TFMessage"
BASE_FRAMES = ("base_link", "base_footprint")


IMU_T = "sensor_msgs/msg/Imu"
ODOM_T = "nav_msgs/msg/Odometry"
# the rates drivers and controllers are configured at; a measured rate within NOMINAL_TOLERANCE
# of one is that rate (a recorder's clock and transport make 20 Hz read 19.9)
COMMON_RATES = (1.0, 2.0, 2.5, 4.0, 5.0, 8.0, 10.0, 12.5, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0,
                100.0, 120.0, 125.0, 200.0, 250.0, 400.0, 500.0, 1000.0)
NOMINAL_TOLERANCE = 0.02


def _sig3(x: float) -> float:
    return float(f"{x:.3g}")


def nominal_rate(measured: float) -> float:
    """The common rate nearest ``measured`` (Hz) when within 2% of it, else ``measured`` to 3 digits."""
    nearest = min(COMMON_RATES, key=lambda r: abs(r - measured))
    return nearest if abs(nearest - measured) <= NOMINAL_TOLERANCE * nearest else _sig3(measured)


def _first(topics: list[dict], types: tuple[str, ...], prefer: str = "") -> dict | None:
    hits = [t for t in topics if t["type"] in types]
    hits.sort(key=lambda t: (prefer not in t["topic"] if prefer else False, types.index(t["type"])))
    return hits[0] if hits else None


def _twist_fields(topic: dict) -> tuple[str, str]:
    base = {"geometry_msgs/msg/Twist": "", "geometry_msgs/msg/TwistStamped": "twist.",
            "nav_msgs/msg/Odometry": "twist.twist."}[topic["type"]]
    return f"{topic['topic']}.{base}linear.x", f"{topic['topic']}.{base}angular.z"


def _gap(topics: list[dict], *ref: dict | None) -> float | None:
    """A gap (s) between ten reference periods and the longest silence of the reference topic."""
    r = next((t for t in ref if t and t.get("rate_hz")), None)
    if r is None:
        return None
    ten = 10 / r["rate_hz"]
    if r["max_interval_s"] <= ten:
        return None
    mid = math.sqrt(ten * r["max_interval_s"])  # geometric middle: far from both
    return _sig3(max(mid, ten))


def suggest(bags: list[dict], path: str) -> dict:
    """Config lines for ``ingest.rosbag``, ``ingest.topics`` and ``table.resample`` (rules in inspect.py)."""
    topics = {t["topic"]: t for b in bags for t in b["topics"]}.values()
    topics = list(topics)
    scan, cmd = _first(topics, (SCAN_T,)), _first(topics, CMD_TYPES, prefer="cmd_vel")
    pose, tf = _first(topics, POSE_ORDER), _first(topics, (TF_T,), prefer="/tf")
    out: dict = {}
    if scan:
        rosbag: dict = {"path": path, "topics": {"scan": scan["topic"], "cmd": cmd["topic"] if cmd else None,
                                                 "pose": None}}
        if pose:
            rosbag["topics"]["pose"] = pose["topic"]
        elif tf and tf["topic"] == "/tf":
            frames = [p.split(" -> ")[1] for p in tf.get("tf_frames", [])]
            frame = next((f for f in BASE_FRAMES if f in frames), None)
            if frame:
                rosbag["topics"]["pose"] = "/tf"
                rosbag["pose_frame"] = frame
        gap = _gap(topics, scan)
        if gap:
            rosbag.update(episodes="gap", gap=gap)
        out["ingest.rosbag"] = rosbag
    odom = _first(topics, ("nav_msgs/msg/Odometry",))
    if cmd and odom:
        cv, cw = _twist_fields(cmd)
        ov, ow = _twist_fields(odom)
        stamped = cmd["header_stamps"] == "present"
        out["ingest.topics"] = {"path": path, "clock": odom["topic"],
                                "columns": {"cmd_v": cv, "cmd_w": cw, "odom_v": ov, "odom_w": ow},
                                "time_source": "header" if stamped else "log"}
    if cmd and cmd.get("rate_hz"):
        out["table.resample"] = {"rate": nominal_rate(cmd["rate_hz"]), "rule": "latest"}
    return out


def unsuggested(bags: list[dict]) -> list[str]:
    """One line per suggestion ``suggest`` could not make: which, and why (and what could stand in)."""
    topics = list({t["topic"]: t for b in bags for t in b["topics"]}.values())
    scan, cmd = _first(topics, (SCAN_T,)), _first(topics, CMD_TYPES, prefer="cmd_vel")
    odom, imu = _first(topics, (ODOM_T,)), _first(topics, (IMU_T,))
    lines = []
    if not scan:
        lines.append("no ingest.rosbag lines (the door features, path A): no sensor_msgs/LaserScan topic")
    if not cmd:
        lines.append("no ingest.topics lines for the response to commands (path B) and no table.resample "
                     "rate: no geometry_msgs/Twist or TwistStamped command topic")
    elif not odom:
        why = ("no ingest.topics lines for the response to commands (path B): no nav_msgs/Odometry topic "
               "for the response")
        if imu:
            cw = _twist_fields(cmd)[1]
            why += (f"; the IMU {imu['topic']} ({IMU_T}) could stand in for the yaw rate: clock: "
                    f"{imu['topic']}, columns: {{cmd_w: {cw}, imu_w: {imu['topic']}.angular_velocity.z}}")
        lines.append(why)
    if cmd and not cmd.get("rate_hz"):
        lines.append(f"no table.resample rate: the command topic {cmd['topic']} has fewer than two messages")
    return lines


def _num(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def _rate(t: dict) -> str:
    """``20 Hz (19.9 measured)``: the nominal rate, and the measured one when they differ."""
    measured, nominal = t.get("rate_hz"), t.get("nominal_hz")
    if measured is None or nominal is None or f"{nominal:.4g}" == f"{measured:.4g}":
        return f"{_num(measured):>7} Hz"
    return f"{_num(nominal):>7} Hz ({measured:.4g} measured)"


def _topic_line(t: dict) -> str:
    line = (f"  {t['topic']:<28} {t['type']:<40} {t['count']:>7}  {_rate(t)}"
            f"  jitter {_num(t.get('jitter_ms'))} ms  max gap {_num(t.get('max_interval_s'))} s"
            f"  header: {t['header_stamps']}")
    if t.get("qos"):
        line += f"\n      qos: {t['qos']}"
    if "laser" in t:
        las = t["laser"]
        line += (f"\n      laser: {las['beams']} beams over {las['fov_deg']:.4g} deg "
                 f"({las['angle_increment_deg']:.4g} deg), range {las['range_min']:g}-{las['range_max']:g} m")
    if "tf_frames" in t:
        line += "\n      frames: " + ", ".join(t["tf_frames"][:8])
    if "undecodable" in t:
        line += f"\n      not decoded: {t['undecodable']}"
    return line


def _yaml(value, indent: int) -> list[str]:
    pad = " " * indent
    lines = []
    for k, v in value.items():
        if isinstance(v, dict):
            if all(not isinstance(x, dict) for x in v.values()) and k == "topics":
                inner = ", ".join(f"{a}: {'null' if b is None else b}" for a, b in v.items())
                lines.append(f"{pad}{k}: {{{inner}}}")
            else:
                lines.append(f"{pad}{k}:")
                lines.extend(_yaml(v, indent + 2))
        else:
            lines.append(f"{pad}{k}: {'null' if v is None else v}")
    return lines


def render(report: dict) -> str:
    """The report as text: one block per bag, then the suggested stages."""
    out = []
    for bag in report["bags"]:
        out.append(f"{bag['path']}: {bag['format']}, {bag['messages']} messages over "
                   f"{bag['duration_s']:.4g} s")
        out.append("  " + _bag_line(bag))
        if bag.get("note"):
            out.append(f"  note: {bag['note']}")
        out.append(f"  {'topic':<28} {'type':<40} {'count':>7}  {'rate':>10}")
        out.extend(_topic_line(t) for t in bag["topics"])
        out.append("")
    if report["suggest"]:
        out.append("Suggested config lines (check them against what you know of the robot):")
        for uses, params in report["suggest"].items():
            out.append(f"  - uses: {uses}")
            out.append("    with:")
            lines = _yaml(params, 6)
            if uses == "table.resample":
                lines = [line + _measured(report) if line.strip().startswith("rate:") else line for line in lines]
            out.extend(lines)
    else:
        out.append("No LaserScan, command or odometry topics found to suggest config lines for.")
    out.extend(f"Not suggested: {line}" for line in report.get("not_suggested", []))
    return "\n".join(out)


def _measured(report: dict) -> str:
    """``  # measured 19.9 Hz`` beside a suggested rate that is a rounded one, else nothing."""
    topics = [t for b in report["bags"] for t in b["topics"]]
    cmd = _first(topics, CMD_TYPES, prefer="cmd_vel")
    if not cmd or cmd.get("rate_hz") is None or f"{cmd['rate_hz']:.4g}" == f"{cmd.get('nominal_hz'):.4g}":
        return ""
    return f"  # nominal; measured {cmd['rate_hz']:.4g} Hz on {cmd['topic']}"


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.4g} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return f"{n} B"


def _bag_line(bag: dict) -> str:
    """``start ..., end ..., size ..., serialization ..., compression ...``: what ros2 bag info shows."""
    formats = sorted({t["serialization"] for t in bag["topics"] if t.get("serialization")})
    parts = [f"start {bag['start']}" if bag.get("start") else None,
             f"end {bag['end']}" if bag.get("end") else None,
             f"size {_size(bag['size_bytes'])}" if "size_bytes" in bag else None,
             f"serialization {', '.join(formats)}" if formats else None,
             f"compression {bag['compression']}" if bag.get("compression") else None]
    return ", ".join(p for p in parts if p)
