"""Outputs written in parts: the streaming ``ctx.map_parts`` and the engine's partitioned stages.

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

from pipeline.cache import row_group_rows
from pipeline.errors import PipeError
from pipeline.stage import SimpleContext
from pipeline.table import Table, as_table

MAX_WARNINGS = 20  # distinct warnings kept from a partitioned stage's slices (in slice order)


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


# ---------------------------------------------------------------------------
# Partitioned stages
# ---------------------------------------------------------------------------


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


@dataclass(frozen=True)
class SliceJob:
    """One slice of a partitioned stage: everything a worker needs, all picklable."""

    stage_id: str
    func: Callable[..., Any]
    params: Any
    outputs: tuple[str, ...]
    name: str  # the sliced input
    scan: pl.LazyFrame  # the stored input, lazily (file columns already absolute)
    table_meta: dict[str, Any]
    table_files: tuple[str, ...]
    source: str
    offset: int
    length: int | None  # None: to the end
    others: dict[str, Any]  # the other inputs, whole
    files_dir: str
    part_dir: str  # this slice writes <part_dir>/<output>.parquet


@dataclass(frozen=True)
class SliceResult:
    meta: dict[str, dict[str, Any]]
    files: dict[str, tuple[str, ...]]
    metrics: dict[str, Any]
    warnings: list[str]


def run_slice(job: SliceJob) -> SliceResult:
    """Run the stage on rows ``offset .. offset + length`` of its sliced input; write its parts."""
    df = job.scan.slice(job.offset, job.length).collect()
    inputs = {**job.others, job.name: Table(df, job.table_meta, job.table_files, job.source)}
    part_dir = Path(job.part_dir)
    ctx = SimpleContext(job.stage_id, Path(job.files_dir), part_dir / "scratch")  # serial, in the worker
    ctx.scratch_dir.mkdir(parents=True, exist_ok=True)
    returned = job.func(inputs, job.params, ctx)
    if not isinstance(returned, dict):
        returned = {job.outputs[0]: returned}
    meta, files = {}, {}
    for name in job.outputs:
        table = as_table(returned[name])
        target = part_dir / f"{name}.parquet"
        if isinstance(table.df, pl.LazyFrame):
            table.df.sink_parquet(target, row_group_size=row_group_rows(table.df.collect_schema()))
        else:
            table.df.write_parquet(target, row_group_size=row_group_rows(table.df.schema))
        meta[name], files[name] = dict(table.meta), tuple(table.files)
    return SliceResult(meta, files, ctx.metrics, ctx.warnings)


def merge_slices(spec_name: str, partition: Partitioned, part_dirs: list[Path], results: list[SliceResult],
                 outputs: tuple[str, ...]) -> tuple[dict[str, Table], dict[str, Any], list[str]]:
    """The stage's outputs over its parts, its merged metrics and its warnings (in slice order)."""
    tables = {}
    for name in outputs:
        summed = {k: sum(r.meta[name].get(k, 0) for r in results) for k in partition.sum_meta
                  if any(k in r.meta[name] for r in results)}
        metas = [{**r.meta[name], **summed} for r in results]
        if any(m != metas[0] for m in metas[1:]):
            raise PipeError(f"{spec_name} is declared partitioned but its output {name!r} has different "
                            "metadata in different slices; it is not row-local")
        tables[name] = Table(pl.scan_parquet([d / f"{name}.parquet" for d in part_dirs]), metas[0],
                             results[0].files[name])
    per_slice = [r.metrics for r in results]
    merge = partition.merge_metrics or functools.partial(_merge_metrics, partition.sum_metrics)
    warnings = list(dict.fromkeys(w for r in results for w in r.warnings))
    if len(warnings) > MAX_WARNINGS:
        more = len(warnings) - MAX_WARNINGS
        warnings = [*warnings[:MAX_WARNINGS], f"... and {more} more warning(s) from other slices"]
    return tables, merge(per_slice), warnings


def _merge_metrics(summed: tuple[str, ...], per_slice: list[dict[str, Any]]) -> dict[str, Any]:
    merged: dict[str, Any] = {}
    for name in dict.fromkeys(k for m in per_slice for k in m):
        values = [m[name] for m in per_slice if name in m]
        if name in summed:
            merged[name] = sum(values)
        elif all(v == values[0] for v in values):
            merged[name] = values[0]
        else:
            merged[name] = values
    return merged


def run_partitioned(node: Any, inputs: dict[str, Any], ctx: Any) -> dict[str, Table]:
    """Run a ``Partitioned`` stage slice by slice on ``ctx``'s executor; its outputs over the parts.

    ``inputs[partition.input]`` is the stored input as a lazy ``Table``; the
    other inputs are whole. Metrics and warnings of the slices land in ``ctx``.
    """
    spec, partition = node.spec, node.spec.partition
    table = inputs[partition.input]
    if not isinstance(table, Table) or not isinstance(table.df, pl.LazyFrame):
        raise TypeError(f"{spec.name}: the partitioned input {partition.input!r} must be one stored table")
    by = partition.by(node.params) if callable(partition.by) else partition.by
    if callable(partition.by) and by is None or by is not None and by not in table.df.collect_schema().names():
        bounds = [(0, None)]  # no column to cut at: the input is one run, one slice
    else:
        bounds = slice_bounds(table.df, partition.rows, by)
    others = {k: v for k, v in inputs.items() if k != partition.input}
    root = Path(ctx.scratch_dir) / "slices"
    dirs = [root / f"{i:06d}" for i in range(len(bounds))]
    jobs = []
    for (offset, length), d in zip(bounds, dirs, strict=True):
        d.mkdir(parents=True, exist_ok=True)
        jobs.append(SliceJob(node.id, spec.func, node.params, spec.outputs, partition.input, table.df,
                             dict(table.meta), tuple(table.files), table.source, offset, length, others,
                             str(ctx.files_dir), str(d)))
    results = ctx.map(run_slice, jobs, desc=f"{node.id} slices")
    tables, metrics, warnings = merge_slices(spec.name, partition, dirs, results, spec.outputs)
    for k, v in metrics.items():
        ctx.metric(k, v)
    for w in warnings:
        ctx.warn(w)
    return tables
