"""Outputs written in parts, the plugin-facing side: ``Parts``/``map_parts``, ``Partitioned``, ``slice_bounds``.

Two ways for a stage's output never to exist whole in the driver's memory:

- ``ctx.map_parts(fn, items)``: ``fn(item, part_path)`` runs on the executor,
  writes its rows as one Parquet file at ``part_path`` (or nothing, for no
  rows) and returns small metadata. The stage gets a :class:`Parts` (the
  metadata in item order and the files written) and returns
  ``Table(parts.scan(), meta)``; the engine streams the parts into the cache
  entry (``sink_parquet``), so no process ever concatenates them in memory.
- ``StageSpec(partition=Partitioned("scans", by="episode"))``: for a stage
  whose output rows for a slice of one input are the stage applied to that
  slice (per scan, per episode), the engine itself cuts that input into
  slices of about ``rows`` rows (never splitting a run of equal ``by``
  values), runs the unchanged stage function on each slice on the executor
  (each worker reads only its slice of the stored Parquet file), and stores
  the parts. The driver holds slice bounds, metadata, metrics and warnings.
  The engine's side of that (running and merging the slices) is
  ``pipeline.slices``.

Part files go into the stage's ``ctx.scratch_dir``, which is inside the
cache folder, so workers of a cluster write them on the storage the driver
reads (the cache must be on a filesystem every worker sees), and the entry
is still committed with one rename after the parts are copied in.
"""

from __future__ import annotations

import functools
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.table import Table


@dataclass(frozen=True)
class Parts:
    """What ``ctx.map_parts`` returns: each item's metadata and the part files that exist."""

    results: list[Any]
    paths: list[Path]

    def scan(self, schema: Mapping[str, pl.DataType] | None = None) -> pl.LazyFrame:
        """The parts as one lazy table, in item order (``schema`` when no item wrote rows)."""
        if not self.paths:
            return pl.LazyFrame(schema=schema or {})
        return pl.scan_parquet(self.paths)

    def table(self, meta: Mapping[str, Any] | None = None,
              schema: Mapping[str, pl.DataType] | None = None) -> Table:
        """``Table(self.scan(schema), meta)`` that the cache stores by moving the part files into the entry."""
        return Table(self.scan(schema), dict(meta or {}), parts=tuple(str(p) for p in self.paths))


def _write_part(fn: Callable[[Any, str], Any], job: tuple[Any, str]) -> tuple[Any, bool]:
    item, path = job
    result = fn(item, path)
    return result, Path(path).is_file()


def map_parts(ctx: Any, fn: Callable[[Any, str], Any], items: Sequence, desc: str = "") -> Parts:
    """``ctx.map`` for items that each write one Parquet part (see the module docstring)."""
    folder = Path(ctx.scratch_dir) / "parts" / f"{ctx.stage_id}-{uuid.uuid4().hex[:12]}"
    folder.mkdir(parents=True, exist_ok=True)
    paths = [str(folder / f"part-{i:06d}.parquet") for i in range(len(items))]
    out = ctx.map(functools.partial(_write_part, fn), list(zip(items, paths, strict=True)), desc=desc)
    return Parts([r for r, _ in out], [Path(p) for p, (_, wrote) in zip(paths, out, strict=True) if wrote])


@dataclass(frozen=True)
class Partitioned:
    """Declares a stage row-local in one input, so the engine may run it slice by slice.

    ``input``: the input to slice (its other inputs are handed whole to every
    slice). ``rows``: target rows per slice. ``by``: a column whose runs of
    equal values a slice never splits (``episode`` for lagged terms), or a
    function of the stage's params giving that column; when the column is
    None (from the function) or absent from the input, the input is one run
    and the stage runs on it whole.
    ``sum_metrics``: metrics that are summed over slices; every other metric
    is kept when all slices agree, else reported as the list of per-slice
    values. ``merge_metrics(per_slice) -> dict`` replaces that rule.
    ``sum_meta``: keys of the outputs' metadata summed over slices (counts);
    all other metadata must be the same in every slice. Files a slice writes
    into ``ctx.files_dir`` need names unique across slices.
    """

    input: str
    rows: int = 20_000
    by: str | Callable[[Any], str | None] | None = None
    sum_metrics: tuple[str, ...] = ()
    sum_meta: tuple[str, ...] = ()
    merge_metrics: Callable[[list[dict[str, Any]]], dict[str, Any]] | None = None


def slice_bounds(lf: pl.LazyFrame, rows: int, by: str | None = None) -> list[tuple[int, int]]:
    """``(offset, length)`` slices of about ``rows`` rows covering ``lf``, cut only where ``by`` changes.

    Reads only the row count, or the ``by`` column (as run lengths), never the rest.
    A run longer than ``rows`` becomes one slice of its own. An empty table is one empty slice.
    """
    if by is None:
        n = lf.select(pl.len()).collect().item()
        return [(o, min(rows, n - o)) for o in range(0, n, rows)] or [(0, 0)]
    runs = run_lengths(lf, by)
    bounds, start, size = [], 0, 0
    for run in runs:
        if size and size + run > rows:
            bounds.append((start, size))
            start, size = start + size, 0
        size += run
    if size or not bounds:
        bounds.append((start, size))
    return bounds


def run_lengths(lf: pl.LazyFrame, column: str, chunk_rows: int = 1_000_000) -> list[int]:
    """Lengths of the runs of equal values of ``column``, read ``chunk_rows`` rows at a time.

    Only that column is read, a chunk at a time, and one number per run is kept, so the
    driver's memory grows with the number of episodes, not of rows. A run that straddles a
    chunk boundary is one run.
    """
    n = lf.select(pl.len()).collect().item()
    lengths: list[int] = []
    last: Any = None
    for offset in range(0, n, chunk_rows):
        rle = lf.slice(offset, chunk_rows).select(pl.col(column).rle()).collect().to_series().struct.unnest()
        values, counts = rle.get_column("value").to_list(), rle.get_column("len").to_list()
        if lengths and values and values[0] == last:
            lengths[-1] += counts[0]
            values, counts = values[1:], counts[1:]
        lengths.extend(counts)
        if values:
            last = values[-1]
    return lengths
