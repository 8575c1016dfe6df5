"""Built-in plugin: the ingest.mcap, ingest.rosbag, ingest.topics and ingest.csv stages."""

from pipeline import Input, StageSpec, hookimpl
from plugins.ingest.stages import (
    IngestCsvParams,
    IngestMcapParams,
    IngestRosbagParams,
    IngestTopicsParams,
    bags_read,
    files_fingerprint,
    files_read,
    ingest_csv,
    ingest_mcap,
    ingest_rosbag,
    ingest_topics,
    input_roots,
    inspect_report,
    rosbag_fingerprint,
    topics_fingerprint,
)


@hookimpl
def pipe_register_stages(register):
    register(
        StageSpec(
            name="ingest.mcap",
            func=ingest_mcap,
            params=IngestMcapParams,
            inputs=(
                Input("files", optional=True, doc="a table with a `path` column of MCAP files"),
            ),
            outputs=("scans",),
            version="1",
            doc="Read ROS 2 MCAP logs into one row per scan: episode, t, ranges, v, omega, x, y, theta.",
            fingerprint=files_fingerprint,
            watch=input_roots,
            input_files=files_read,
        )
    )
    register(
        StageSpec(
            name="ingest.rosbag",
            func=ingest_rosbag,
            params=IngestRosbagParams,
            inputs=(
                Input("files", optional=True, doc="a table with a `path` column of bags"),
            ),
            outputs=("scans",),
            version="1",
            doc="Read ROS 1 bags, ROS 2 bags (sqlite3 or MCAP) and MCAP files into one row per "
            "scan: episode, t, ranges, v, omega, x, y, theta.",
            fingerprint=rosbag_fingerprint,
            watch=input_roots,
            input_files=bags_read,
        )
    )
    register(
        StageSpec(
            name="ingest.topics",
            func=ingest_topics,
            params=IngestTopicsParams,
            outputs=("table",),
            version="1",
            doc="Read any fields of any topics of bags into columns, on the messages of a clock "
            "topic or a fixed-rate grid (latest, nearest or linear; nulls counted).",
            fingerprint=topics_fingerprint,
            watch=input_roots,
            input_files=bags_read,
        )
    )
    register(
        StageSpec(
            name="ingest.csv",
            func=ingest_csv,
            params=IngestCsvParams,
            outputs=("scans",),
            version="1",
            doc="Read CSV logs into a table; ranges as a list column or wide per-beam columns.",
            fingerprint=files_fingerprint,
            watch=input_roots,
            input_files=files_read,
        )
    )


@hookimpl
def pipe_inspect(path, as_json):
    return inspect_report(path, as_json)
