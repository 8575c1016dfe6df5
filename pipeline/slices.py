"""The engine's partitioned execution: a ``Partitioned`` stage run slice by slice, its parts merged.

``pipeline.parts`` is what a plugin declares (``Partitioned``) and uses
(``map_parts``, ``slice_bounds``); this module is what the runner does with
that declaration. It cuts the stored input into slices at ``by`` boundaries
(``slice_bounds``), runs the unchanged stage function on each slice in a
worker with a serial ``SimpleContext`` (``run_slice``: every worker reads
only its slice of the stored Parquet file and writes its outputs as parts),
and merges the slices' outputs, metadata, metrics and warnings
(``merge_slices``) so that the stage looks to the rest of the run as if it
had run whole.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import polars as pl

from pipeline import parquet
from pipeline.cache import row_group_rows
from pipeline.context import SimpleContext
from pipeline.errors import PipeError
from pipeline.parts import Partitioned, slice_bounds
from pipeline.table import Table, as_table

MAX_WARNINGS = 20  # distinct warnings kept from a partitioned stage's slices (in slice order)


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
        schema = table.df.collect_schema() if isinstance(table.df, pl.LazyFrame) else table.df.schema
        # what the cache stores, byte for byte: the part is moved into the entry, never rewritten
        parquet.write(table.df, target, {}, row_group_size=row_group_rows(schema))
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
        paths = [d / f"{name}.parquet" for d in part_dirs]
        tables[name] = Table(pl.scan_parquet(paths), metas[0], results[0].files[name],
                             parts=tuple(map(str, paths)))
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
