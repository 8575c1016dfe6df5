"""A large lazy output written as Parquet parts on the run's executor, so the driver copies no rows.

A stage that returns a ``polars.LazyFrame`` (ingest's scan of the Arrow parts its
readers wrote) used to be streamed into one Parquet file by the process that ran
the stage: at scale the driver re-encoded every scan of the archive, alone. Here
the rows are cut into parts of ``PART_GROUPS`` row groups (by row count only, so
the stored bytes never depend on the executor), each part is written by a worker
from the pickled lazy plan sliced to its rows (``LazyFrame.slice``: a worker reads
what its rows need), and the cache renames the parts into the entry like a
partitioned stage's (``pipeline/cache.py``). A plan that does not pickle (a
Python function inside it) is written part by part in this process, to the same
bytes. Outputs of at most one part, and outputs with file columns (their paths
are rewritten as they are stored), are stored as one file, as before.
"""

from __future__ import annotations

import dataclasses
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import polars as pl

from pipeline import parquet
from pipeline.cache import row_group_rows
from pipeline.table import Table

PART_GROUPS = 16  # row groups per part: 64 MB of rows or so (pipeline.cache.ROW_GROUP_BYTES each)


@dataclass(frozen=True)
class LazyPart:
    """Rows ``offset .. offset + length`` of a lazy plan, to be written at ``path``."""

    plan: pl.LazyFrame
    offset: int
    length: int
    path: str
    group_rows: int


def write_part(part: LazyPart) -> int:
    """Write one part (page checksums, bounded row groups, as the cache writes); its rows."""
    return parquet.write(part.plan.slice(part.offset, part.length), Path(part.path), {},
                         row_group_size=part.group_rows)


def as_parts(table: Table, folder: Path, ctx: Any, desc: str) -> Table:
    """``table`` with its lazy rows written as parts in ``folder`` on ``ctx``'s executor (see the module doc)."""
    lf = table.df
    if not isinstance(lf, pl.LazyFrame) or table.parts or table.files:
        return table
    group = row_group_rows(lf.collect_schema())
    per_part = group * PART_GROUPS
    rows = lf.select(pl.len()).collect().item()
    if rows <= per_part:
        return table
    folder.mkdir(parents=True, exist_ok=True)
    parts = [LazyPart(lf, offset, min(per_part, rows - offset), str(folder / f"part-{i:06d}.parquet"), group)
             for i, offset in enumerate(range(0, rows, per_part))]
    try:
        pickle.dumps(lf)
    except Exception:  # noqa: BLE001 - any failure to pickle: write the parts here instead
        written = [write_part(p) for p in parts]
    else:
        written = ctx.map(write_part, parts, desc=desc)
    if sum(written) != rows:
        raise RuntimeError(f"{desc}: the parts hold {sum(written)} rows, the output has {rows}")
    paths = [p.path for p in parts]
    return dataclasses.replace(table, df=pl.scan_parquet(paths), parts=tuple(paths))
