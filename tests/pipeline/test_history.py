"""Run history: every run recorded from start to end, concurrent appends, interrupted runs, pipe runs."""

from __future__ import annotations

import json
import multiprocessing as mp
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from pipeline import cli
from pipeline.config import load_pipeline
from pipeline.errors import StageError
from pipeline.history import History, diff_runs
from pipeline.runner import Runner

CONFIG = """name: hist
stages:
  - {id: nums, uses: toy.numbers, with: {n: N}}
  - {id: scaled, uses: toy.scale, inputs: [nums]}
"""


def run(pm, path):
    return Runner(load_pipeline(path, pm), pm).run()


def test_a_run_is_recorded_with_its_stages(pm, write_config, tmp_path):
    path = write_config(CONFIG.replace("N", "3"))
    summary = run(pm, path)
    history = History(tmp_path / "datasets" / "cache")
    (rec,) = history.runs("hist")
    assert rec.id == summary["run_id"] and rec.status == "ok" and rec.pipeline == "hist"
    assert rec.config == str(path) and len(rec.config_hash) == 16
    full = history.get(rec.id[:15])  # a unique prefix is enough
    assert [(s["id"], s["status"]) for s in full.stages] == [("nums", "run"), ("scaled", "run")]
    assert full.stages[0]["metrics"] == {"rows": 3} and full.stages[1]["rows"] == {"out": 3}
    assert full.stages[0]["key"] == summary["stages"][0]["key"]


def test_failed_and_interrupted_runs(pm, write_config, tmp_path, monkeypatch):
    path = write_config("name: bad\nstages:\n  - {id: boom, uses: toy.fail}\n")
    with pytest.raises(StageError):
        run(pm, path)
    history = History(tmp_path / "datasets" / "cache")
    (rec,) = history.runs("bad")
    assert rec.status == "failed" and "boom" in (rec.error or "")
    assert history.get(rec.id).stages[0]["status"] == "failed"

    ok = write_config(CONFIG.replace("N", "2"))
    monkeypatch.setattr(Runner, "_run", lambda self: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        run(pm, ok)
    assert history.runs("hist")[0].status == "interrupted"


def _die_mid_run(root: str) -> None:
    import os

    History(root).begin(pipeline="killed", config=__import__("pathlib").Path("x.yaml"))
    os._exit(9)  # like SIGKILL: no chance to record the end


def test_a_killed_run_reads_as_interrupted(tmp_path):
    proc = mp.get_context("fork").Process(target=_die_mid_run, args=(str(tmp_path),))
    proc.start()
    proc.join(30)
    (rec,) = History(tmp_path).runs("killed")
    assert rec.status == "interrupted"
    assert History(tmp_path).runs("killed")[0].status == "interrupted"  # stored, not only inferred


def _append(args: tuple[str, int]) -> None:
    root, n = args
    h = History(root)
    for i in range(n):
        rid = h.begin(pipeline="many", config=__import__("pathlib").Path("c.yaml"))
        h.finish(rid, {"ok": True, "seconds": i, "stages": [{"id": "s", "type": "t", "status": "run"}]})


@pytest.mark.slow
def test_concurrent_runs_append_safely(tmp_path):
    # 8 processes creating the same new file at once: the journal-mode switch is the race
    for trial in range(3):
        root = tmp_path / f"t{trial}"
        with mp.get_context("fork").Pool(8) as pool:
            pool.map(_append, [(str(root), 3)] * 8)
        runs = History(root).runs("many")
        assert len(runs) == 24 and len({r.id for r in runs}) == 24
        assert all(r.status == "ok" for r in runs)


def test_diff_names_what_changed(pm, write_config, tmp_path):
    path = write_config(CONFIG.replace("N", "3"))
    a = run(pm, path)["run_id"]
    path.write_text(CONFIG.replace("N", "5"))
    b = run(pm, path)["run_id"]
    h = History(tmp_path / "datasets" / "cache")
    d = diff_runs(h.get(a), h.get(b))
    assert "config_hash" in d["config"]
    assert d["stages"]["nums"]["metrics"] == {"rows": [3, 5]}
    assert set(d["stages"]["scaled"]) == {"key", "rows"}


def test_pipe_runs_commands(pm, write_config, tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    path = write_config(CONFIG.replace("N", "3"))
    invoke = lambda *a: CliRunner().invoke(cli.app, list(a))  # noqa: E731
    first = invoke("run", str(path))
    assert first.exit_code == 0 and "run 20" in first.stdout
    invoke("run", str(path))
    listed = json.loads(invoke("runs", str(path), "--json").stdout)
    assert len(listed) == 2 and listed[0]["started"] >= listed[1]["started"]
    a, b = listed[1]["id"], listed[0]["id"]
    shown = invoke("runs", "show", a, "--cache", str(tmp_path / "datasets" / "cache"))
    assert shown.exit_code == 0 and "nums" in shown.stdout and "toy.numbers" in shown.stdout
    diff = json.loads(invoke("runs", "diff", a, b, "--cache", str(tmp_path / "datasets" / "cache"), "--json").stdout)
    assert diff["stages"]["nums"]["status"] == ["run", "hit"]
    bad = invoke("runs", "show", "nope", "--cache", str(tmp_path / "datasets" / "cache"))
    assert bad.exit_code == 2 and "no run nope" in bad.output


def test_history_needs_no_import_of_the_web_stack():
    code = "import pipeline.cli, pipeline.history, sys; print(any(m.startswith(('starlette', 'uvicorn')) for m in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "False"


def test_a_run_id_prefix_is_text_not_a_pattern(tmp_path):
    history = History(tmp_path)
    rid = history.begin(pipeline="one", config=tmp_path / "c.yaml")
    assert history.get(rid[:9]).id == rid
    for pattern in ("%", "_", rid[:4] + "%", rid[:-1] + "_", "2" * 100_000):
        with pytest.raises(KeyError):
            history.get(pattern)
