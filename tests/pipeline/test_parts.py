"""Outputs in parts: slice bounds, partitioned stages (the same rows as a whole run), ctx.map_parts."""

from __future__ import annotations

import json

import polars as pl
import pyarrow.parquet as pq
import pytest

from pipeline import Params, SimpleContext, StageSpec, Table, lazy_parts
from pipeline.config import load_pipeline
from pipeline.graph import StageNode
from pipeline.parts import Partitioned, run_lengths, slice_bounds
from pipeline.runner import Runner
from pipeline.slices import run_partitioned

GROUPED = """
name: grouped
stages:
  - {id: groups, uses: toy.groups, with: {n: 7}}
  - {id: means, uses: toy.run_means, inputs: [groups]}
  - {id: parts, uses: toy.parts, with: {n: 6}}
"""


def stored(pm, path, stage, output="out", **kw):
    summary = Runner(load_pipeline(path, pm), pm, **kw).run()
    runner = Runner(load_pipeline(path, pm), pm)
    key = {p.stage_id: p.key for p in runner.plan()}[stage]
    return summary, runner.cache.load(key, output), runner.cache.entry_dir(key)


def test_slice_bounds_cover_the_table_and_never_split_a_run():
    g = [k for k in range(7) for _ in range(k + 1)]  # runs of 1..7 rows, 28 rows
    lf = pl.LazyFrame({"g": g})
    bounds = slice_bounds(lf, 5, "g")
    assert bounds == [(0, 3), (3, 3), (6, 4), (10, 5), (15, 6), (21, 7)]
    for offset, _length in bounds:
        assert g[offset] != g[offset - 1] or offset == 0  # a slice starts a run
    assert slice_bounds(lf, 10) == [(0, 10), (10, 10), (20, 8)]
    assert slice_bounds(lf.head(0), 10, "g") == [(0, 0)]
    assert slice_bounds(pl.LazyFrame({"g": [1, 1, 2, 1, 1, 1]}), 2, "g") == [(0, 2), (2, 1), (3, 3)]


def test_run_lengths_join_runs_across_read_chunks():
    lf = pl.LazyFrame({"e": ["a", "a", "a", "b", "b", "a", "c", "c", "c", "c"]})
    expected = [3, 2, 1, 4]
    assert all(run_lengths(lf, "e", chunk_rows=k) == expected for k in (1, 2, 3, 4, 100))
    assert run_lengths(lf.head(0), "e") == []


@pytest.mark.slow
@pytest.mark.parametrize("jobs", [1, 2])
def test_a_partitioned_stage_stores_the_rows_of_a_whole_run(pm, write_config, jobs):
    path = write_config(GROUPED)
    summary, table, entry = stored(pm, path, "means", jobs=jobs)
    _, groups, _ = stored(pm, path, "groups")
    whole = pm.stages["toy.run_means"].func({"data": groups}, None, SimpleContext())
    assert table.df.equals(whole.df)  # runs cut between slices would change their means
    assert table.meta == {"kind": "means"}
    means = next(s for s in summary["stages"] if s["id"] == "means")
    assert means["metrics"] == {"rows": 28, "kind": "means"}
    assert means["warnings"] == [f"slice of {n} rows" for n in (3, 4, 5, 6, 7)]  # distinct, in order
    # format 3: the slices' parts renamed into the entry, in slice order, each listed and hashed
    manifest = json.loads((entry / "manifest.json").read_text())
    assert manifest["format"] == "3" and not (entry / "out.parquet").exists()
    listed = manifest["parts"]["out"]["files"]
    assert listed == [f"part-{i:06d}.parquet" for i in range(6)] == sorted(p.name for p in (entry / "out.parts").iterdir())
    assert all(f"out.parts/{name}" in manifest["content"] for name in listed)
    assert sum(pq.read_metadata(entry / "out.parts" / name).num_rows for name in listed) == 28
    assert manifest["parts"]["out"]["meta"] == {"kind": "means"}


@pytest.mark.slow
def test_map_parts_streams_parts_into_the_entry(pm, write_config):
    path = write_config(GROUPED)
    summary, table, entry = stored(pm, path, "parts", jobs=2)
    assert (entry / "out.parquet").is_file()  # a scan with no part list is streamed into one file
    assert table.df["i"].to_list() == list(range(15))  # parts in item order, the empty one absent
    assert table.meta == {"parts": 5}
    assert next(s for s in summary["stages"] if s["id"] == "parts")["metrics"] == {"rows": 15}


def test_map_parts_outside_a_run_and_with_no_rows(tmp_path):
    from tests.pipeline.toy_plugin import parts  # noqa: PLC0415

    ctx = SimpleContext(scratch_dir=tmp_path)
    empty = parts({}, type("P", (), {"n": 1})(), ctx)  # one block of 0 rows: no part written
    assert empty.df.collect().schema == pl.Schema({"i": pl.Int64}) and empty.meta == {"parts": 0}


class SliceParams(Params):
    by: str | None = None


def rows_per_slice(inputs, params, ctx):
    """Reports the episodes of the slice it got, and keeps its rows."""
    df = inputs["data"].df
    ctx.warn("slice " + "".join(df["episode"].to_list()))
    return Table(df)


SLICED = StageSpec("test.sliced", rows_per_slice, SliceParams, inputs=("data",),
                   partition=Partitioned("data", rows=2, by=lambda params: params.by))


@pytest.mark.parametrize(("by", "slices"), [
    ("episode", ["slice aaa", "slice bb", "slice c"]),  # runs of equal episodes are never split
    (None, ["slice aaabbc"]),  # ``by`` says: no column to cut at, so the stage runs on its input whole
    ("missing", ["slice aaabbc"]),  # a column the input lacks: one run, one slice
])
def test_partitioned_by_decides_where_the_engine_cuts(tmp_path, by, slices):
    """``Partitioned.by`` (a column, or a function of the params giving one) is what the engine cuts at."""
    stored_input = tmp_path / "data.parquet"
    pl.DataFrame({"episode": list("aaabbc"), "x": list(range(6))}).write_parquet(stored_input)
    node = StageNode("sliced", SLICED.name, SLICED, SliceParams(by=by), {})
    ctx = SimpleContext("sliced", tmp_path / "files", tmp_path / "scratch")
    out = run_partitioned(node, {"data": Table(pl.scan_parquet(stored_input))}, ctx)
    assert ctx.warnings == slices
    assert out["out"].df.collect()["x"].to_list() == list(range(6))  # every row once, in order


@pytest.mark.slow
@pytest.mark.parametrize("jobs", [1, 2])
def test_a_large_lazy_output_is_written_as_parts_by_workers_and_moved_in(pm, write_config, jobs, monkeypatch):
    """80,000 rows of one Int64 column in groups of 65,536: parts of one group, the same bytes at any --jobs."""
    monkeypatch.setattr(lazy_parts, "PART_GROUPS", 1)  # the driver cuts the parts: workers need not know
    path = write_config("name: lazy\nstages:\n  - {id: l, uses: toy.lazy, with: {n: 40000}}\n")
    summary, table, entry = stored(pm, path, "l", jobs=jobs)
    assert table.df["i"].to_list() == list(range(80_000))
    listed = json.loads((entry / "manifest.json").read_text())["parts"]["out"]["files"]
    assert [pq.read_metadata(entry / "out.parts" / f).num_rows for f in listed] == [65_536, 14_464]
    assert summary["stages"][0]["outputs"]["out"]["rows"] == 80_000
    digests = {f: (entry / "out.parts" / f).read_bytes() for f in listed}
    forced = stored(pm, path, "l", jobs=3 - jobs, force=["*"])[2]
    assert {f: (forced / "out.parts" / f).read_bytes() for f in listed} == digests


def test_a_small_lazy_output_stays_one_file(pm, write_config):
    path = write_config("name: lazy\nstages:\n  - {id: l, uses: toy.lazy, with: {n: 3}}\n")
    assert (stored(pm, path, "l")[2] / "out.parquet").is_file()
