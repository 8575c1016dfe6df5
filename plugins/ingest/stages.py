"""Stages of the ingest plugin: ``ingest.mcap``, ``ingest.rosbag``, ``ingest.topics`` and ``ingest.csv``.

Per-file reading is a library function (``mcap_reader.read_mcap_file``,
``rosbag_reader.read_rosbag``, ``topics_reader.read_topics_file``,
``csv_reader.read_csv_file``) run through ``ctx.map`` (a process pool in real
runs); this module resolves the files, turns each file's report into errors,
warnings and metrics, and returns a lazy scan over the parts the workers wrote.
Parameters that several stages take (``on_error``, ``time_source``,
``typestore``) are defined once, below, so their descriptions cannot drift.
The parts are Arrow IPC files, not Parquet: they are written once and read
once (by the engine, streaming them into its Parquet cache), and IPC writes
the 682-float ranges column ~20x faster.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Literal

import polars as pl
from pydantic import AfterValidator, Field, model_validator
from rosbags.typesys import Stores

from pipeline import DataError, Params, StageContext, Table, data_errors
from plugins.errors import InputError
from plugins.ingest.csv_reader import CsvJob, CsvOptions, read_csv_file
from plugins.ingest.fields import parse_field
from plugins.ingest.files import fingerprint_paths, read_files, resolve_paths, watch_root
from plugins.ingest.mcap_reader import FileReport, McapJob, McapOptions, read_mcap_file
from plugins.ingest.rosbag_reader import (
    RosbagJob,
    fingerprint_bags,
    read_rosbag_job,
    resolve_bags,
)
from plugins.ingest.topics_reader import TopicsJob, TopicsOptions, read_topics_file


def check_typestore(name: str | None) -> str | None:
    """Reject a typestore name rosbags does not have, listing the ones it has."""
    names = [s.value for s in Stores if s.value != "empty"]
    if name is not None and name not in names:
        raise ValueError(f"unknown typestore {name!r}; one of {', '.join(names)}")
    return name


# -- parameters shared by several ingest stages: one definition each ---------------------------

OnError = Annotated[
    Literal["fail", "skip"],
    Field(
        description="On a bad file or bag: fail the stage, or skip it (warned, counted) and read "
        "the rest. Skipping also keeps the readable part of a damaged log where the reader can "
        "recover one (a truncated MCAP file or bag; an unindexed or cut ROS 1 bag, read from its "
        "start), warned."
    ),
]
TimeSource = Annotated[
    Literal["header", "log"],
    Field(
        description="Which clock gives the times: header stamps (the log time for a message "
        "without a header or with a zero stamp, counted in a warning), or the recorder's log "
        "times. ingest.mcap and ingest.rosbag match commands and poses on log times either way "
        "and use this for column t; ingest.topics places samples and rows by it."
    ),
]
Typestore = Annotated[
    str | None,
    AfterValidator(check_typestore),
    Field(
        description="rosbags typestore for message types a bag stores no definition of (old ROS "
        "2 bags): ros2_humble, ros2_jazzy, ros1_noetic, ...; null: ros1_noetic for ROS 1 bags, "
        "ros2_humble otherwise. Definitions stored in a bag always win."
    ),
]


@data_errors(InputError)
def files_fingerprint(params) -> str:
    """The outside data an ingest stage reads (paths, sizes, mtimes), for its cache key."""
    return fingerprint_paths(params.path, params.pattern)


def input_roots(params) -> list[Path]:
    """The file or folder every ingest stage's fingerprint reads under (its ``path``), for warm reruns."""
    return [] if params.path is None else [watch_root(params.path)]


@data_errors(InputError)
def files_read(params) -> list[Path]:
    """The files ``files_fingerprint`` describes (the engine hashes their content on request)."""
    return [] if params.path is None else resolve_paths(params.path, params.pattern)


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


class _ScanLogParams(Params):
    """Parameters shared by ingest.mcap and ingest.rosbag (one row per scan)."""

    path: str | None = Field(
        None,
        description="A log file, a folder or a glob. Optional when an upstream table with a "
        "`path` column is bound to the `files` input.",
    )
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
    time_source: TimeSource = "header"
    on_error: OnError = "fail"
    recover_truncated: bool = Field(
        True,
        description="With on_error: skip, keep the readable part of a truncated file (read "
        "with the streaming reader, warned) instead of skipping it.",
    )
    chunk_rows: int = Field(
        4096, gt=0, description="Scans buffered before a write; bounds each worker's memory."
    )

    @model_validator(mode="after")
    def _marker_needs_topic(self) -> _ScanLogParams:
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


class IngestMcapParams(_ScanLogParams):
    """Parameters of ingest.mcap."""

    path: str | None = Field(
        None,
        description="An MCAP file, a folder (searched recursively for `pattern`) or a glob. "
        "Optional when an upstream table with a `path` column is bound to the `files` input.",
    )
    pattern: str = Field("*.mcap", description="File name pattern used when `path` is a folder.")


def input_files(
    files: Table | None, path: str | None, pattern: str, resolve=resolve_paths
) -> dict[Path, str]:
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
        for p in resolve(path, pattern):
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
    try:
        labels = input_files(inputs.get("files"), params.path, params.pattern)
    except InputError as exc:
        bags = _bags_in(params.path)
        if not bags:
            raise
        raise InputError(
            f"{exc.detail}; it holds {bags}: read ROS 1 and ROS 2 bags with ingest.rosbag",
            source=exc.source,
        ) from None
    options = params.options()
    by_path = {str(f): label for f, label in labels.items()}
    return read_scan_logs(
        ctx, params, list(labels),
        lambda path, stem, part: McapJob(path, stem, part, options, by_path[path]),
        read_mcap_file, "mcap",
    )


def _bags_in(path: str | None) -> str:
    """What ROS bags other than MCAP a folder holds (``3 .db3 files``), for ingest.mcap's error."""
    p = Path(path).expanduser() if path else None
    if p is None or not p.is_dir():
        return ""
    found = [q.suffix for q in p.rglob("*") if q.suffix in (".bag", ".db3")]
    return ", ".join(f"{found.count(x)} {x} files" for x in sorted(set(found)))


def read_scan_logs(ctx: StageContext, params: _ScanLogParams, files: list[Path], make_job,
                   reader, prefix: str) -> Table:
    """Read every log with ``reader`` on the executor; metrics, warnings and the lazy scans table."""
    read, skipped = read_files(
        ctx, files, make_job, reader, prefix,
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
        raise DataError(none_read(len(files), "files", skipped), source=params.path or "input files")
    beams = read[0].beams
    meta = {"kind": "ingest.scans", "beams": beams, "topics": params.topics.model_dump()}
    return Table(pl.concat([_part(r, params.episodes) for r in read if r.part]), meta=meta)


def _part(report: FileReport, episodes: str) -> pl.LazyFrame:
    """A file's rows; a bag that gap or marker splitting leaves whole keeps its stem as its name.

    So one bag's one episode is named alike by every ingest stage (ingest.topics names it by
    its stem), and tables of it can be joined; ``stem#n`` only where a bag holds several.
    """
    frame = pl.scan_ipc(report.part)
    if episodes != "file" and report.episodes == 1:
        frame = frame.with_columns(pl.col("episode").str.replace(r"#\d+$", ""))
    return frame


class IngestRosbagParams(_ScanLogParams):
    """Parameters of ingest.rosbag."""

    path: str | None = Field(
        None,
        description="A ROS 1 `.bag`, a ROS 2 bag folder (`metadata.yaml` with `.db3` or `.mcap` "
        "storage) or its `metadata.yaml`, a single `.mcap` (ros1, cdr or json encoded) or "
        "`.db3` file, a folder searched recursively for any of these, or a glob. Optional when "
        "an upstream table with a `path` column is bound to the `files` input.",
    )
    pose_frame: str | None = Field(
        None,
        description="With a tf2_msgs/msg/TFMessage pose topic (`topics.pose: /tf`): the child "
        "frame whose pose to read (e.g. base_link). Only direct transforms, no chains.",
    )
    pose_parent: str | None = Field(
        None,
        description="The parent frame of `pose_frame` (e.g. odom); null: whichever parent "
        "the transform names.",
    )
    typestore: Typestore = None

    def options(self) -> McapOptions:
        return replace(super().options(), pose_frame=self.pose_frame, pose_parent=self.pose_parent)


@data_errors(InputError)
def rosbag_fingerprint(params: IngestRosbagParams) -> str:
    """The bags ingest.rosbag reads (every file inside them: path, size, mtime), for its cache key."""
    return "" if params.path is None else fingerprint_bags(resolve_bags(params.path))


@data_errors(InputError)
def ingest_rosbag(inputs: dict[str, Table], params: IngestRosbagParams, ctx: StageContext) -> Table:
    """Read ROS 1 and ROS 2 bags into one row per scan, the same table as ingest.mcap."""
    labels = input_files(
        inputs.get("files"), params.path, "", resolve=lambda path, _: resolve_bags(path)
    )
    options = params.options()
    by_path = {str(f): label for f, label in labels.items()}
    return read_scan_logs(
        ctx, params, list(labels),
        lambda path, stem, part: RosbagJob(
            McapJob(path, stem, part, options, by_path[path]), params.typestore
        ),
        read_rosbag_job, "rosbag",
    )


class IngestTopicsParams(Params):
    """Parameters of ingest.topics."""

    path: str = Field(
        description="Bags, as for ingest.rosbag: a .bag, a ROS 2 bag folder, a .mcap or .db3 "
        "file, a folder of any of these, or a glob. One episode per bag (its stem)."
    )
    columns: dict[str, str] = Field(
        min_length=1,
        description="Output column -> `/topic.field.path`, e.g. `ax: /imu/data.linear_acceleration.x`"
        " or `r0: /scan.ranges[0]`; the topic is everything before the first dot. An array "
        "field becomes a list column.",
    )
    clock: str | None = Field(
        None, description="A topic whose every message gives a row (its time); or set `rate`."
    )
    rate: float | None = Field(
        None, gt=0,
        description="Rows on a fixed grid of `rate` Hz: t0 + round(k * 1e9 / rate) ns, t0 the "
        "earliest sample of any column, up to the latest one.",
    )
    match: Literal["latest", "nearest", "linear"] = Field(
        "latest",
        description="Value of a column at a row: the latest sample at or before the row's time "
        "(one stamped exactly on it counts), the nearest within `tolerance`, or linear "
        "interpolation between the samples either side (numbers only, no extrapolation). "
        "A row with no value gets a null, counted in missing_<column>.",
    )
    tolerance: float = Field(0.05, gt=0, description="Largest |t_sample - t_row| in s (nearest).")
    max_age: float | None = Field(
        None, gt=0, description="latest: a sample older than this (s) is not in force (null)."
    )
    time_source: TimeSource = "header"
    typestore: Typestore = None
    on_error: OnError = "fail"
    episodes: Literal["file", "gap"] = Field(
        "file",
        description="One episode per bag (its stem), or split (stem#n) after a silence of the "
        "`clock` topic longer than `gap` (in the rows' times, per time_source): with `clock` the "
        "scan topic and `time_source: log` (ingest.rosbag measures gaps on log times), the "
        "episodes and names of ingest.rosbag's `episodes: gap`; a bag left whole keeps its stem.",
    )
    gap: float = Field(
        1.0, gt=0, description="Seconds between clock messages that start a new episode (episodes: gap)."
    )

    @model_validator(mode="after")
    def _check(self) -> IngestTopicsParams:
        if (self.clock is None) == (self.rate is None):
            raise ValueError("set exactly one of `clock` (a topic) and `rate` (Hz) for the rows")
        if self.episodes == "gap" and self.clock is None:
            raise ValueError("episodes: gap splits at silences of the `clock` topic: set `clock`")
        for name, spec in self.columns.items():
            parse_field(name, spec)  # InputError is a ValueError: reported as a config error
        return self

    def options(self) -> TopicsOptions:
        return TopicsOptions(
            specs=tuple(parse_field(k, v) for k, v in self.columns.items()),
            clock=self.clock, rate=self.rate, match=self.match, tolerance=self.tolerance,
            max_age=self.max_age, time_source=self.time_source, typestore=self.typestore,
            recover=self.on_error == "skip", gap=self.gap if self.episodes == "gap" else None,
        )


@data_errors(InputError)
def topics_fingerprint(params: IngestTopicsParams) -> str:
    """The bags ingest.topics reads, for its cache key."""
    return fingerprint_bags(resolve_bags(params.path))


@data_errors(InputError)
def bags_read(params) -> list[Path]:
    """Every file of the bags ingest.rosbag or ingest.topics reads (the engine hashes them on request)."""
    bags = [] if params.path is None else resolve_bags(params.path)
    return [f for bag in bags for f in (sorted(bag.rglob("*")) if bag.is_dir() else [bag]) if f.is_file()]


@data_errors(InputError)
def ingest_topics(inputs: dict[str, Table], params: IngestTopicsParams, ctx: StageContext) -> Table:
    """Read any topic fields of bags into rows on a clock topic or a fixed grid, nulls counted."""
    files = resolve_bags(params.path)
    options = params.options()
    read, skipped = read_files(
        ctx, files, lambda path, stem, part: TopicsJob(path, stem, part, options),
        read_topics_file, "topics", params.on_error,
    )
    for rep in read:
        for note in rep.notes:
            ctx.warn(note)
    ctx.metric("files_read", len(read))
    ctx.metric("files_skipped", len(skipped))
    ctx.metric("messages", sum(r.messages for r in read))
    rows = sum(r.rows for r in read)
    ctx.metric("rows", rows)
    rule = {"latest": "latest at or before", "nearest": f"nearest within {params.tolerance} s",
            "linear": "linear between samples"}[params.match]
    for name, spec in params.columns.items():
        n = sum(r.missing.get(name, 0) for r in read)
        ctx.metric(f"missing_{name}", n)
        if n:
            ctx.warn(f"column {name} ({spec}): {n} of {rows} rows have no value ({rule}): null")
    if not read:
        raise DataError(none_read(len(files), "bags", skipped), source=params.path)
    frames = [pl.scan_ipc(r.part) for r in read]
    meta = {"kind": "ingest.topics", "match": params.match, "columns": dict(params.columns)}
    return Table(pl.concat(frames, how="diagonal_relaxed"), meta=meta)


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


def _warn_counts(ctx: StageContext, params: _ScanLogParams, totals: dict, read: list) -> None:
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
    on_error: OnError = "fail"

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
    read, skipped = read_files(ctx, files, lambda path, stem, part: CsvJob(path, stem, part, options),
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
                rep.error = msg
                skipped.append(rep)
    ctx.metric("files_read", len(read))
    ctx.metric("files_skipped", len(files) - len(read))
    for k in ("rows", "rows_dropped", "beams_no_return", "episodes"):
        ctx.metric(k, sum(getattr(r, k) for r in read))
    dropped = sum(r.rows_dropped for r in read)
    if dropped:
        ctx.warn(f"{dropped} rows with NaN/inf ranges dropped (no_return: drop)")
    if not read:
        raise DataError(none_read(len(files), "files", skipped), source=params.path)
    frames = [pl.scan_ipc(r.part) for r in read]
    return Table(
        pl.concat(frames, how="diagonal_relaxed"),
        meta={"kind": "ingest.scans", "beams": read[0].beams},
    )


@data_errors(InputError)
def inspect_report(path: str, as_json: bool) -> str | None:
    """``pipe inspect``'s report of the bags ``path`` names; None for paths that hold no bag."""
    # only `pipe inspect` needs these: loading the plugin stays cheap
    from plugins.ingest.inspect import inspect_path
    from plugins.ingest.inspect_suggest import render

    if not _names_bags(path):
        return None
    report = inspect_path(path)
    return json.dumps(report, indent=1) if as_json else render(report)


def _names_bags(path: str) -> bool:
    try:
        resolve_bags(path)
    except InputError:
        return False
    return True


def none_read(n: int, what: str, skipped: list) -> str:
    """The error when every file was skipped: each one's reason, so none is lost."""
    reasons = [f"{r.source}: {r.where + ': ' if r.where else ''}{r.error}" for r in skipped[:5]]
    more = f"; and {len(skipped) - 5} more (see the warnings)" if len(skipped) > 5 else ""
    return f"none of the {n} {what} could be read: " + "; ".join(reasons) + more
