"""Stages of the ingest plugin: ``ingest.mcap`` and ``ingest.csv``.

Per-file reading is a library function (``mcap_reader.read_mcap_file``,
``csv_reader.read_csv_file``) run through ``ctx.map`` (a process pool in real
runs); this module resolves the files, turns each file's report into errors,
warnings and metrics, and returns a lazy scan over the parts the workers wrote.
The parts are Arrow IPC files, not Parquet: they are written once and read
once (by the engine, streaming them into its Parquet cache), and IPC writes
the 682-float ranges column ~20x faster.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import polars as pl
from pydantic import Field, model_validator

from pipeline import DataError, Params, StageContext, Table, data_errors
from plugins.errors import InputError
from plugins.ingest.csv_reader import CsvJob, CsvOptions, read_csv_file
from plugins.ingest.files import fingerprint_paths, read_files, resolve_paths
from plugins.ingest.mcap_reader import FileReport, McapJob, McapOptions, read_mcap_file


@data_errors(InputError)
def files_fingerprint(params) -> str:
    """The outside data an ingest stage reads (paths, sizes, mtimes), for its cache key."""
    return fingerprint_paths(params.path, params.pattern)


class Topics(Params):
    """Which topics carry the scans, the commands and the pose."""

    scan: str = Field("/scan", description="sensor_msgs/msg/LaserScan topic (CDR or JSON).")
    cmd: str | None = Field(
        "/cmd_vel",
        description="Velocity command topic: Twist, TwistStamped or Odometry (its twist); "
        "null to read scans only (v, omega null).",
    )
    pose: str | None = Field(
        "/ground_truth/pose",
        description="Pose topic: PoseStamped, PoseWithCovarianceStamped or Odometry; "
        "files without it get null x, y, theta. Null to skip.",
    )


class IngestMcapParams(Params):
    """Parameters of ingest.mcap."""

    path: str | None = Field(
        None,
        description="An MCAP file, a folder (searched recursively for `pattern`) or a glob. "
        "Optional when an upstream table with a `path` column is bound to the `files` input.",
    )
    pattern: str = Field("*.mcap", description="File name pattern used when `path` is a folder.")
    topics: Topics = Field(default_factory=Topics, description="Topic names: scan, cmd, pose.")
    cmd_match: Literal["latest", "nearest"] = Field(
        "latest",
        description="Command in force for a scan: the latest logged at or before it, or the "
        "nearest within `cmd_tolerance` (poses are matched the same way).",
    )
    cmd_tolerance: float = Field(
        0.05, gt=0, description="Largest |t_cmd - t_scan| in seconds for cmd_match: nearest."
    )
    episodes: Literal["file", "marker", "gap"] = Field(
        "file",
        description="One episode per file (named by the file stem), or split (stem#n) at each "
        "message on `marker_topic`, or after a silence between scans longer than `gap`.",
    )
    marker_topic: str | None = Field(
        None, description="Topic whose messages start a new episode (episodes: marker)."
    )
    gap: float = Field(
        1.0, gt=0, description="Seconds between scans that start a new episode (episodes: gap)."
    )
    no_return: Literal["keep", "range_max", "drop", "error"] = Field(
        "keep",
        description="NaN/inf ranges (REP 117: +inf no return, -inf too close, NaN invalid): keep "
        "them as logged (what the robot's own controller saw), replace them by range_max (-inf by "
        "range_min), drop the scan, or fail. Always counted in beams_no_return.",
    )
    beams: int | None = Field(
        None, gt=0, description="Expected beams per scan; by default the first file's count."
    )
    time_source: Literal["header", "log"] = Field(
        "header",
        description="Column t from the scan's header stamp (log time where it is zero) or its "
        "MCAP log time. Matching always uses log times.",
    )
    on_error: Literal["fail", "skip"] = Field(
        "fail",
        description="On a bad file: fail the stage, or skip the file (warned, counted) and "
        "read the rest.",
    )
    recover_truncated: bool = Field(
        True,
        description="With on_error: skip, keep the readable part of a truncated file (read "
        "with the streaming reader, warned) instead of skipping it.",
    )
    chunk_rows: int = Field(
        4096, gt=0, description="Scans buffered before a write; bounds each worker's memory."
    )

    @model_validator(mode="after")
    def _marker_needs_topic(self) -> IngestMcapParams:
        if self.episodes == "marker" and not self.marker_topic:
            raise ValueError(
                "episodes: marker needs marker_topic (the topic that starts an episode)"
            )
        return self

    def options(self) -> McapOptions:
        """The per-file reader's options."""
        return McapOptions(
            scan_topic=self.topics.scan,
            cmd_topic=self.topics.cmd,
            pose_topic=self.topics.pose,
            cmd_match=self.cmd_match,
            cmd_tolerance=self.cmd_tolerance,
            episodes=self.episodes,
            marker_topic=self.marker_topic,
            gap=self.gap,
            no_return=self.no_return,
            beams=self.beams,
            time_source=self.time_source,
            recover=self.on_error == "skip" and self.recover_truncated,
            chunk_rows=self.chunk_rows,
        )


def input_files(files: Table | None, path: str | None, pattern: str) -> dict[Path, str]:
    """Files from the `files` input's `path` column and/or the `path` parameter, with their labels.

    A file from the `path` parameter is labelled by its path; one handed over by an upstream
    stage by that stage's output and the file's name (``train_runs.logs/episode_000.mcap``),
    not by where the cache keeps it.
    """
    out: dict[Path, str] = {}
    if files is not None:
        if "path" not in files.df.columns:
            raise DataError(
                f"the files input has no `path` column (columns: {', '.join(files.df.columns)})",
                source="input files",
            )
        prefix = files.source or "files"
        for p in files.df["path"].drop_nulls().to_list():
            out.setdefault(Path(p), f"{prefix}/{Path(p).name}")
    if path is not None:
        for p in resolve_paths(path, pattern):
            out.setdefault(p, str(p))
    if not out:
        raise DataError(
            "no input: set `path` or bind an upstream table with a `path` column to `files`"
        )
    return out  # insertion order: upstream files first, duplicates dropped


_COUNTS = (
    "messages",
    "scans",
    "scans_dropped",
    "beams_no_return",
    "scans_without_cmd",
    "scans_without_pose",
    "episodes",
)


@data_errors(InputError)
def ingest_mcap(inputs: dict[str, Table], params: IngestMcapParams, ctx: StageContext) -> Table:
    """Read ROS 2 MCAP logs into one row per scan (episode, t, ranges, v, omega, pose)."""
    labels = input_files(inputs.get("files"), params.path, params.pattern)
    files = list(labels)
    options = params.options()
    by_path = {str(f): label for f, label in labels.items()}
    read, skipped = read_files(
        ctx, files, lambda path, stem, part: McapJob(path, stem, part, options, by_path[path]),
        read_mcap_file, "mcap",
        params.on_error, check=lambda reports: _check_beams(reports, params.beams),
    )
    for rep in read:
        for note in rep.notes:
            ctx.warn(note)
    totals = {k: sum(getattr(r, k) for r in read) for k in _COUNTS}
    ctx.metric("files_read", len(read))
    ctx.metric("files_skipped", len(skipped))
    ctx.metric("files_partial", sum(r.partial for r in read))
    for k, v in totals.items():
        ctx.metric(k, v)
    _warn_counts(ctx, params, totals, read)
    if not read:
        raise DataError(
            f"none of the {len(files)} files could be read", source=params.path or "input files"
        )
    parts = [r.part for r in read if r.part]
    beams = read[0].beams
    meta = {"kind": "ingest.scans", "beams": beams, "topics": params.topics.model_dump()}
    return Table(pl.scan_ipc(parts), meta=meta)


def _check_beams(reports: list[FileReport], expected: int | None) -> None:
    """All parts must share one beam count: turn disagreeing files into errors."""
    ok = [r for r in reports if r.error is None]
    if not ok:
        return
    ref = expected or ok[0].beams
    for r in ok:
        if r.beams != ref:
            r.error = f"scans have {r.beams} beams, expected {ref} (as in {ok[0].source})"
            r.where = "first scan"
            if r.part:
                Path(r.part).unlink(missing_ok=True)
            r.part = None


def _warn_counts(ctx: StageContext, params: IngestMcapParams, totals: dict, read: list) -> None:
    """Say what was dropped or left null, so that nothing goes unnoticed."""
    if totals["beams_no_return"] and params.no_return != "keep":  # kept ones are only counted
        what = {
            "range_max": "replaced by range_max (-inf by range_min)",
            "drop": f"their {totals['scans_dropped']} scans dropped",
        }[params.no_return]
        ctx.warn(f"{totals['beams_no_return']} NaN/inf ranges (no-return beams): {what}")
    if params.topics.cmd and totals["scans_without_cmd"]:
        ctx.warn(
            f"{totals['scans_without_cmd']} scans have no command in force "
            f"({params.cmd_match} on {params.topics.cmd}): v and omega are null there"
        )
    if params.topics.pose and totals["scans_without_pose"]:
        files = sum(1 for r in read if r.scans_without_pose)
        ctx.warn(
            f"{totals['scans_without_pose']} scans in {files} files have no pose on "
            f"{params.topics.pose}: x, y, theta are null there"
        )


class IngestCsvParams(Params):
    """Parameters of ingest.csv."""

    path: str = Field(
        description="A CSV file, a folder (searched recursively for `pattern`) or a glob."
    )
    pattern: str = Field("*.csv", description="File name pattern used when `path` is a folder.")
    columns: dict[str, str] = Field(
        default_factory=dict, description="Renames applied first: {csv name: new name}."
    )
    episode: str | None = Field(
        None,
        description="Episode column (after renames); absent: one episode per file, named by its stem.",
    )
    ranges: str | None = Field(
        None,
        description="A list-valued column (JSON or space/comma separated numbers), or the prefix "
        "of wide per-beam columns (e.g. `r_` for r_0..r_681). Output: list column `ranges`.",
    )
    time: str | None = Field(None, description="Time column in seconds, output as `t`.")
    beams: int | None = Field(
        None, gt=0, description="Expected beams per scan; by default the first row's."
    )
    no_return: Literal["range_max", "drop", "keep", "error"] = Field(
        "keep",
        description="NaN/inf ranges: replace by range_max (column or parameter), drop the row, "
        "keep, or fail. Always counted in beams_no_return.",
    )
    range_max: float | None = Field(
        None,
        gt=0,
        description="Range used by no_return: range_max when there is no range_max column.",
    )
    separator: str = Field(",", min_length=1, max_length=1, description="Field separator.")
    on_error: Literal["fail", "skip"] = Field(
        "fail",
        description="On a bad file: fail the stage, or skip it (warned, counted) and read the rest.",
    )

    def options(self) -> CsvOptions:
        return CsvOptions(
            columns=tuple(self.columns.items()),
            episode=self.episode,
            ranges=self.ranges,
            time=self.time,
            beams=self.beams,
            no_return=self.no_return,
            range_max=self.range_max,
            separator=self.separator,
        )


@data_errors(InputError)
def ingest_csv(inputs: dict[str, Table], params: IngestCsvParams, ctx: StageContext) -> Table:
    """Read CSV logs (one or many files) into a table; ranges as a fixed-size list column."""
    files = resolve_paths(params.path, params.pattern)
    options = params.options()
    read, _ = read_files(ctx, files, lambda path, stem, part: CsvJob(path, stem, part, options),
                         read_csv_file, "csv", params.on_error)
    if params.ranges is not None and read:
        ref = params.beams or read[0].beams
        for rep in list(read):
            if rep.beams != ref:
                msg = f"scans have {rep.beams} beams, expected {ref} (as in {read[0].source})"
                if params.on_error == "fail":
                    raise DataError(msg, source=rep.source)
                ctx.warn(f"skipped {rep.source}: {msg}")
                read.remove(rep)
    ctx.metric("files_read", len(read))
    ctx.metric("files_skipped", len(files) - len(read))
    for k in ("rows", "rows_dropped", "beams_no_return", "episodes"):
        ctx.metric(k, sum(getattr(r, k) for r in read))
    dropped = sum(r.rows_dropped for r in read)
    if dropped:
        ctx.warn(f"{dropped} rows with NaN/inf ranges dropped (no_return: drop)")
    if not read:
        raise DataError(f"none of the {len(files)} files could be read", source=params.path)
    frames = [pl.scan_ipc(r.part) for r in read]
    return Table(
        pl.concat(frames, how="diagonal_relaxed"),
        meta={"kind": "ingest.scans", "beams": read[0].beams},
    )
