"""A throwaway plugin for engine tests: small, deterministic stages with no robot knowledge."""

from __future__ import annotations

import os
import time
from pathlib import Path

import polars as pl
from pydantic import Field

from pipeline import DataError, Input, Params, Partitioned, StageSpec, Table, hookimpl


class NumbersParams(Params):
    n: int = Field(5, ge=1, description="How many rows.")
    start: float = Field(0.0, description="First value.")
    sleep: float = Field(0.0, ge=0, description="Seconds to sleep per row (for kill tests).")


def _row(args: tuple[int, float, float]) -> dict:
    i, start, sleep = args
    if sleep:
        time.sleep(sleep)
    return {"i": i, "x": start + i, "pid": os.getpid()}


def numbers(inputs, params: NumbersParams, ctx):
    rows = ctx.map(_row, [(i, params.start, params.sleep) for i in range(params.n)], desc="rows")
    ctx.metric("rows", len(rows))
    return pl.DataFrame(rows).drop("pid")


class ScaleParams(Params):
    factor: float = Field(2.0, description="Multiplier.")


def scale(inputs, params: ScaleParams, ctx):
    df = inputs["data"].df
    return Table(df.with_columns(pl.col("x") * params.factor), meta={"factor": params.factor})


def total(inputs, params, ctx):
    parts = inputs["parts"]
    return pl.DataFrame({"total": [float(sum(t.df["x"].sum() for t in parts))], "n": [len(parts)]})


class FilesParams(Params):
    count: int = Field(2, ge=0, description="How many files.")


def files(inputs, params: FilesParams, ctx):
    paths = []
    for i in range(params.count):
        p = Path(ctx.files_dir) / f"part{i}.txt"
        p.write_text(f"file {i}\n")
        paths.append(str(p))
    return Table(pl.DataFrame({"path": paths}), files=("path",))


def read_files(inputs, params, ctx):
    df = inputs["files"].df
    return pl.DataFrame({"text": [Path(p).read_text() for p in df["path"]]})


class FailParams(Params):
    kind: str = Field("data", description="data | bug")


def fail(inputs, params: FailParams, ctx):
    if params.kind == "data":
        raise DataError("bad bytes", source="some.mcap", where="message 7")
    raise ZeroDivisionError("division by zero")


def lazy(inputs, params: NumbersParams, ctx):
    parts = []
    for j in range(2):
        p = Path(ctx.scratch_dir) / f"part{j}.parquet"
        pl.DataFrame({"i": list(range(j * params.n, (j + 1) * params.n))}).write_parquet(p)
        parts.append(str(p))
    return pl.scan_parquet(parts)


def _write_block(item: tuple[int, int], part_path: str) -> dict:
    """A map_parts item: rows ``start .. start + n`` written as one part (none when n is 0)."""
    start, n = item
    if n:
        pl.DataFrame({"i": list(range(start, start + n))}).write_parquet(part_path)
    return {"rows": n, "pid": os.getpid()}


def parts(inputs, params: NumbersParams, ctx):
    """Blocks of 0, 1, 2, ... rows through ctx.map_parts: nothing concatenated in memory."""
    sizes = list(range(params.n))
    starts = [sum(sizes[:k]) for k in sizes]
    written = ctx.map_parts(_write_block, list(zip(starts, sizes, strict=True)), desc="blocks")
    ctx.metric("rows", sum(r["rows"] for r in written.results))
    return Table(written.scan({"i": pl.Int64}), meta={"parts": len(written.paths)})


def groups(inputs, params: NumbersParams, ctx):
    """Runs of equal ``g`` of lengths 1, 2, ..., n; ``x`` counts rows."""
    g = [k for k in range(params.n) for _ in range(k + 1)]
    return pl.DataFrame({"g": g, "x": [float(i * i % 7) for i in range(len(g))]})


def run_means(inputs, params, ctx):
    """Per run of equal ``g``: its mean of ``x`` on every row (row-local in runs of ``g``)."""
    df = inputs["data"].df
    ctx.metric("rows", df.height)
    ctx.metric("kind", "means")
    if df.height:
        ctx.warn(f"slice of {df.height} rows")
    return Table(df.with_columns(pl.col("x").mean().over("g").alias("mean")), meta={"kind": "means"})


class WhereParams(Params):
    items: int = Field(2, ge=0, description="Items mapped through ctx.map.")
    sleep: float = Field(0.0, ge=0, description="Seconds to sleep in the stage itself.")


def _pid(i: int) -> int:
    return os.getpid()


def where(inputs, params: WhereParams, ctx):
    """Where the stage and its ``ctx.map`` items ran (process ids, as metrics); its table is fixed."""
    time.sleep(params.sleep)
    ctx.metric("stage_pid", os.getpid())
    ctx.metric("item_pids", sorted(set(ctx.map(_pid, range(params.items)))))
    return pl.DataFrame({"x": [float(i) for i in range(params.items)]})


@hookimpl
def pipe_register_stages(register):
    register(StageSpec("toy.numbers", numbers, NumbersParams, outputs=("out",), doc="Rows 0..n-1."))
    register(StageSpec("toy.scale", scale, ScaleParams, inputs=("data",), doc="Scale x."))
    register(StageSpec("toy.total", total, inputs=(Input("parts", many=True),), doc="Sum x over inputs."))
    register(StageSpec("toy.files", files, FilesParams, doc="Write files."))
    register(StageSpec("toy.read_files", read_files, inputs=("files",), doc="Read files."))
    register(StageSpec("toy.fail", fail, FailParams, inputs=(Input("data", optional=True),), doc="Fails."))
    register(StageSpec("toy.lazy", lazy, NumbersParams, doc="Lazy output over scratch parts."))
    register(StageSpec("toy.parts", parts, NumbersParams, doc="Blocks written through ctx.map_parts."))
    register(StageSpec("toy.where", where, WhereParams, inputs=(Input("data", optional=True),),
                       doc="Reports the process ids it ran in."))
    register(StageSpec("toy.groups", groups, NumbersParams, doc="Runs of g of lengths 1..n."))
    register(StageSpec("toy.run_means", run_means, inputs=("data",), doc="Means per run of g, in slices.",
                       partition=Partitioned("data", rows=5, by="g", sum_metrics=("rows",))))
