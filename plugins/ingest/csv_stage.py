"""The ``ingest.csv`` stage: parameters and the function the engine calls."""

from __future__ import annotations

from typing import Literal

import polars as pl
from pydantic import Field

from pipeline import DataError, Params, StageContext, Table
from plugins.ingest.csv_reader import CsvJob, CsvOptions, read_csv_file
from plugins.ingest.files import read_files, resolve_paths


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
