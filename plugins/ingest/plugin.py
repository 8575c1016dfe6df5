"""Built-in plugin: the ingest.mcap and ingest.csv stages."""

from pipeline import Input, StageSpec, hookimpl
from plugins.ingest.stages import (
    IngestCsvParams,
    IngestMcapParams,
    files_fingerprint,
    ingest_csv,
    ingest_mcap,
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
        )
    )
