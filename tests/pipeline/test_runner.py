from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.config import load_pipeline
from pipeline.errors import StageError
from pipeline.runner import Runner

CHAIN = """
name: chain
stages:
  - id: nums
    uses: toy.numbers
    with: {n: 4}
  - id: doubled
    uses: toy.scale
    inputs: [nums]
  - id: tripled
    uses: toy.scale
    inputs: {data: nums}
    with: {factor: 3}
  - id: sum
    uses: toy.total
    inputs: [doubled, tripled]
"""


def run(pm, path, **kw):
    return Runner(load_pipeline(path, pm), pm, **kw).run()


def statuses(summary):
    return {s["id"]: s["status"] for s in summary["stages"]}


def test_dag_runs_in_order_and_computes(pm, write_config):
    path = write_config(CHAIN)
    summary = run(pm, path)
    assert summary["ok"]
    assert [s["id"] for s in summary["stages"]] == ["nums", "doubled", "tripled", "sum"]
    pipeline = load_pipeline(path, pm)
    runner = Runner(pipeline, pm)
    key = {p.stage_id: p.key for p in runner.plan()}["sum"]
    total = runner.cache.load(key, "out").df
    assert total["total"][0] == pytest.approx((0 + 1 + 2 + 3) * 5)
    assert total["n"][0] == 2


def test_rerun_hits_cache_and_param_change_reruns_only_dependents(pm, write_config):
    path = write_config(CHAIN)
    assert set(statuses(run(pm, path)).values()) == {"run"}
    assert set(statuses(run(pm, path)).values()) == {"hit"}
    path.write_text(CHAIN.replace("factor: 3", "factor: 4"))
    assert statuses(run(pm, path)) == {"nums": "hit", "doubled": "hit", "tripled": "run", "sum": "run"}


def test_force_and_until(pm, write_config):
    path = write_config(CHAIN)
    run(pm, path)
    forced = statuses(run(pm, path, force=["doubled"]))
    assert forced == {"nums": "hit", "doubled": "run", "tripled": "hit", "sum": "run"}
    assert set(statuses(run(pm, path, force=["*"])).values()) == {"run"}
    until = run(pm, path, until="doubled")
    assert [s["id"] for s in until["stages"]] == ["nums", "doubled"]


def test_dry_run_plan_reports_hits(pm, write_config):
    path = write_config(CHAIN)
    pipeline = load_pipeline(path, pm)
    assert [p.action for p in Runner(pipeline, pm).plan()] == ["run"] * 4
    run(pm, path, until="tripled")
    actions = {p.stage_id: p.action for p in Runner(pipeline, pm).plan()}
    assert actions == {"nums": "hit", "doubled": "run", "tripled": "hit", "sum": "run"}


@pytest.mark.slow
def test_jobs_gives_identical_results(pm, write_config, tmp_path):
    path = write_config(CHAIN)
    serial = run(pm, path)
    parallel = run(pm, path, jobs=2, force=["*"])
    for a, b in zip(serial["stages"], parallel["stages"], strict=True):
        assert a["key"] == b["key"]
        assert a["outputs"]["out"]["rows"] == b["outputs"]["out"]["rows"]
    pipeline = load_pipeline(path, pm)
    runner = Runner(pipeline, pm)
    key = {p.stage_id: p.key for p in runner.plan()}["sum"]
    assert runner.cache.load(key, "out").df["total"][0] == pytest.approx(30.0)


def test_files_are_stored_and_handed_downstream(pm, write_config, tmp_path):
    path = write_config("""
name: files
stages:
  - {id: make, uses: toy.files, with: {count: 3}}
  - {id: read, uses: toy.read_files, inputs: [make]}
""")
    summary = run(pm, path)
    pipeline = load_pipeline(path, pm)
    runner = Runner(pipeline, pm)
    keys = {p.stage_id: p.key for p in runner.plan()}
    made = runner.cache.load(keys["make"], "out")
    assert all(Path(p).is_file() for p in made.df["path"])
    assert runner.cache.load(keys["read"], "out").df["text"].to_list() == [f"file {i}\n" for i in range(3)]
    # the run's output folder holds links to the files and the summary
    out = Path(summary["output"])
    assert sorted(p.name for p in (out / "make").iterdir()) == [".narmax-pipe-output", "part0.txt", "part1.txt",
                                                                 "part2.txt"]  # the marker: a folder of ours
    assert json.loads((out / "summary.json").read_text())["ok"] is True


def test_lazy_output_is_streamed_into_the_cache(pm, write_config):
    path = write_config("name: lazy\nstages:\n  - {id: l, uses: toy.lazy, with: {n: 3}}\n")
    summary = run(pm, path)
    assert summary["stages"][0]["outputs"]["out"]["rows"] == 6


def test_stage_failure_names_the_stage_and_leaves_no_entry(pm, write_config):
    path = write_config("""
name: failing
stages:
  - {id: nums, uses: toy.numbers}
  - {id: broken, uses: toy.fail, inputs: [nums], with: {kind: data}}
""")
    with pytest.raises(StageError, match=r"stage 'broken' \(toy.fail\) failed: some.mcap, message 7: bad bytes"):
        run(pm, path)
    pipeline = load_pipeline(path, pm)
    runner = Runner(pipeline, pm)
    plan = {p.stage_id: p for p in runner.plan()}
    assert plan["nums"].cached and not plan["broken"].cached
    assert not list((pipeline.cache_dir / "tmp").glob(f"{plan['broken'].key}*"))


def test_lifecycle_hooks_are_called(pm, write_config):
    from pipeline import hookimpl

    calls = []

    class Recorder:
        @hookimpl
        def pipe_before_run(self, pipeline, plan):
            calls.append(("before_run", len(plan)))

        @hookimpl
        def pipe_before_stage(self, stage_id, stage_type, params, cached):
            calls.append(("before", stage_id, cached))

        @hookimpl
        def pipe_after_stage(self, stage_id, stage_type, result):
            calls.append(("after", stage_id, result["status"]))

        @hookimpl
        def pipe_on_stage_error(self, stage_id, stage_type, error):
            calls.append(("error", stage_id, type(error).__name__))

        @hookimpl
        def pipe_after_run(self, pipeline, summary):
            calls.append(("after_run", summary["ok"]))

    name = pm.register(Recorder(), name="recorder")
    try:
        path = write_config("name: h\nstages:\n  - {id: a, uses: toy.numbers}\n  - {id: b, uses: toy.fail, with: {kind: bug}}\n")
        with pytest.raises(StageError, match="ZeroDivisionError|division by zero"):
            run(pm, path)
    finally:
        pm.unregister(name)
    assert calls == [("before_run", 2), ("before", "a", False), ("after", "a", "run"), ("before", "b", False),
                     ("error", "b", "ZeroDivisionError"), ("after_run", False)]


def test_fingerprint_of_outside_data_is_part_of_the_key(pm, write_config, tmp_path):
    from pipeline import StageSpec

    data = tmp_path / "data.txt"
    data.write_text("1")
    spec = pm.stages["toy.numbers"]

    class Fingerprinted:
        from pipeline import hookimpl

        @hookimpl
        def pipe_register_stages(self, register):
            register(StageSpec("toy.external", spec.func, spec.params, doc="Reads a file.",
                               fingerprint=lambda params: data.read_text()))

    name = pm.register(Fingerprinted(), name="fingerprinted")
    try:
        path = write_config("name: f\nstages:\n  - {id: a, uses: toy.external}\n")
        assert statuses(run(pm, path)) == {"a": "run"}
        assert statuses(run(pm, path)) == {"a": "hit"}
        data.write_text("2")
        assert statuses(run(pm, path)) == {"a": "run"}
    finally:
        pm.unregister(name)


@pytest.mark.slow
def test_jobs_beyond_the_cpus_are_capped_with_a_note(pm, write_config):
    """`--jobs 1000` started one worker process per item (issue 29 weak 18)."""
    from pipeline.executors import ProcessExecutor, usable_cpus
    from tests.pipeline.toy_plugin import _row

    path = write_config(CHAIN)
    summary = run(pm, path, jobs=1000)
    cpus = usable_cpus()
    most = max(cpus, 2)
    assert summary["jobs"] == most
    assert f"--jobs 1000 is more than the {cpus} CPU(s) this process may use: running at most {most}" in \
        summary["warnings"][0]
    assert "warnings" not in run(pm, path, jobs=most, force=["*"])  # no note when nothing is cut
    pool = ProcessExecutor(1000)  # as a plugin might build it: workers start per item, never beyond
    try:
        pids = {r["pid"] for r in pool.map(_row, [(i, 0.0, 0.05) for i in range(3)])}
    finally:
        pool.close()
    assert 1 <= len(pids) <= 3
