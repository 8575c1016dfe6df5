"""Stages side by side: where each runs (driver or worker), failures beside others, order of results."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pipeline import hookimpl
from pipeline.config import load_pipeline
from pipeline.errors import StageError
from pipeline.runner import Runner

TWO = """
name: two
stages:
  - {id: a, uses: toy.where, with: {items: 3}}
  - {id: b, uses: toy.where, with: {items: 4}}
  - {id: sum, uses: toy.total, inputs: {parts: [a, b]}}
  - {id: both, uses: toy.where, inputs: {data: sum}}
"""


def run(pm, path, **kw):
    return Runner(load_pipeline(path, pm), pm, **kw).run()


def metrics(summary, sid):
    return next(s for s in summary["stages"] if s["id"] == sid)["metrics"]


@pytest.mark.slow  # worker processes
def test_independent_stages_run_side_by_side_in_worker_processes(pm, write_config):
    path = write_config(TWO)
    summary = run(pm, path, jobs=2)
    driver = os.getpid()
    first, second = metrics(summary, "a"), metrics(summary, "b")  # ready together
    assert first["stage_pid"] == driver and driver not in first["item_pids"]  # the driver's: items on the pool
    assert second["stage_pid"] != driver and second["item_pids"] == [second["stage_pid"]]  # a worker's: serial
    alone = metrics(summary, "both")  # nothing beside it: in the driver, its items on the pool
    assert alone["stage_pid"] == driver
    assert driver not in alone["item_pids"]


def test_one_job_runs_everything_in_the_driver(pm, write_config):
    summary = run(pm, write_config(TWO), jobs=1)
    assert {metrics(summary, s)["stage_pid"] for s in ("a", "b")} == {os.getpid()}
    assert [s["id"] for s in summary["stages"]] == ["a", "b", "sum", "both"]


@pytest.mark.slow  # worker processes
def test_a_parallel_run_stores_what_a_serial_run_stores(pm, write_config, tmp_path):
    path = write_config(TWO)
    serial = run(pm, path, jobs=1)
    stored = {s["id"]: Path(s["outputs"]["out"]["path"]).read_bytes() for s in serial["stages"]}
    parallel = run(pm, path, jobs=2, force=["*"])  # the entries rebuilt side by side, replaced
    assert [s["id"] for s in parallel["stages"]] == ["a", "b", "sum", "both"]
    for a, b in zip(serial["stages"], parallel["stages"], strict=True):
        assert a["key"] == b["key"] and b["status"] == "run"
        assert Path(b["outputs"]["out"]["path"]).read_bytes() == stored[b["id"]]


@pytest.mark.slow  # worker processes
def test_a_failure_beside_a_running_stage_lets_it_finish_and_leaves_no_partial_entry(pm, write_config):
    calls = []

    class Recorder:
        @hookimpl
        def pipe_on_stage_error(self, stage_id, stage_type, error):
            calls.append((stage_id, type(error).__name__, os.getpid()))

    pm.register(Recorder())
    path = write_config("""
name: failing
stages:
  - {id: slow, uses: toy.where, with: {items: 1, sleep: 0.5}}
  - {id: broken, uses: toy.fail, with: {kind: bug}}
  - {id: after, uses: toy.where, inputs: [broken]}
""")
    with pytest.raises(StageError, match=r"stage 'broken' \(toy.fail\) failed: .*division by zero") as info:
        run(pm, path, jobs=2)
    assert calls == [("broken", "ZeroDivisionError", os.getpid())]  # hooks run in the driver
    assert "ZeroDivisionError" in info.value.traceback  # the worker's traceback, for --verbose
    statuses = {s["id"]: s["status"] for s in info.value.summary["stages"]}
    assert statuses == {"slow": "run", "broken": "failed", "after": "skipped"}
    runner = Runner(load_pipeline(path, pm), pm)
    plan = {p.stage_id: p for p in runner.plan()}
    assert plan["slow"].cached and not plan["broken"].cached
    assert not list((runner.cache.root / "tmp").iterdir())  # no staging folder, no scratch left
