"""A damaged or unwritable run history never stops a run (issue 26 item 7)."""

from __future__ import annotations

import os
import random
import sqlite3
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline import cli
from pipeline.cache import Cache
from pipeline.config import load_pipeline
from pipeline.history import History, HistoryError
from pipeline.runner import Runner

CONFIG = """name: hist
stages:
  - {id: nums, uses: toy.numbers, with: {n: 3}}
  - {id: scaled, uses: toy.scale, inputs: [nums]}
"""


def _run(pm, path):
    return Runner(load_pipeline(path, pm), pm).run()


def _cache(tmp_path: Path) -> Path:
    return tmp_path / "datasets" / "cache"


def _damage_a_page(path: Path, page: int = 3, seed: int = 0) -> None:
    """Overwrite one 4 KiB page of a checkpointed SQLite file with random bytes."""
    con = sqlite3.connect(path)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    data = bytearray(path.read_bytes())
    assert len(data) > (page + 1) * 4096, "the file must have the page to damage"
    rng = random.Random(seed)
    data[page * 4096:(page + 1) * 4096] = bytes(rng.randrange(256) for _ in range(4096))
    path.write_bytes(bytes(data))


def test_a_random_bytes_history_is_set_aside_and_the_run_completes(pm, write_config, tmp_path):
    path = write_config(CONFIG)
    hist = _cache(tmp_path) / "history.sqlite"
    Cache(hist.parent).claim()  # a cache (tagged) whose history is damaged: a lone history.sqlite is not one
    hist.write_bytes(random.Random(1).randbytes(20_000))
    summary = _run(pm, path)
    assert summary["ok"] and [s["status"] for s in summary["stages"]] == ["run", "run"]
    (warning,) = summary["warnings"]
    assert "was damaged (file is not a database)" in warning and "moved it to history.sqlite.damaged-" in warning
    aside = [p for p in hist.parent.iterdir() if p.name.startswith("history.sqlite.damaged-")]
    assert len(aside) == 1 and aside[0].read_bytes() == random.Random(1).randbytes(20_000)  # kept, not deleted
    (rec,) = History(hist.parent).runs("hist")  # the new file holds this run
    assert rec.id == summary["run_id"] and rec.status == "ok"


@pytest.mark.slow
def test_a_damaged_page_is_set_aside_and_the_run_is_recorded_anew(pm, write_config, tmp_path):
    path = write_config(CONFIG)
    Cache(_cache(tmp_path)).claim()  # the history of a cache (tagged)
    history = History(_cache(tmp_path))
    fillers = set()
    for _ in range(150):  # enough runs for a file of many pages
        rid = history.begin(pipeline="filler", config=path)
        history.finish(rid, {"ok": True, "stages": [{"id": f"s{j}", "type": "t", "status": "run",
                                                     "metrics": {"m": "x" * 100}} for j in range(5)]})
        fillers.add(rid)
    _damage_a_page(history.path)
    summary = _run(pm, path)
    assert summary["ok"]
    assert any("database disk image is malformed" in w for w in summary["warnings"])
    runs = [r.id for r in History(_cache(tmp_path)).runs()]
    # the new file holds this run and the runs still readable in the damaged one (issue 29: rebuilt
    # from the rows that parse, not started empty)
    assert runs[0] == summary["run_id"] and set(runs[1:]) <= fillers


def test_an_unwritable_history_is_a_warning_not_a_failure(pm, write_config, tmp_path, monkeypatch):
    path = write_config(CONFIG)
    _run(pm, path)  # everything cached now: the next run only reads the cache

    def full_disk(*args, **kwargs):
        raise sqlite3.OperationalError("disk I/O error")

    monkeypatch.setattr(sqlite3, "connect", full_disk)
    summary = _run(pm, path)
    assert summary["ok"] and [s["status"] for s in summary["stages"]] == ["hit", "hit"]
    assert summary["run_id"]  # an id all the same
    assert len(summary["warnings"]) == 2  # the start and the end, each said once
    assert all("could not be written (OperationalError: disk I/O error)" in w for w in summary["warnings"])


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_cache_folder_still_runs_a_cached_pipeline(pm, write_config, tmp_path):
    path = write_config(CONFIG)
    _run(pm, path)
    cache = _cache(tmp_path)
    (cache / "history.sqlite").unlink()
    for side in ("history.sqlite-wal", "history.sqlite-shm"):
        (cache / side).unlink(missing_ok=True)
    cache.chmod(0o555)
    try:
        summary = _run(pm, path)
    finally:
        cache.chmod(0o755)
    assert summary["ok"] and summary["warnings"] and "this run is not recorded" in summary["warnings"][0]


def test_the_end_of_a_run_is_recorded_even_when_its_start_was_not(tmp_path, monkeypatch):
    history = History(tmp_path)
    real = sqlite3.connect
    monkeypatch.setattr(sqlite3, "connect", lambda *a, **k: (_ for _ in ()).throw(sqlite3.OperationalError("full")))
    rid = history.begin(pipeline="late", config=tmp_path / "c.yaml")
    monkeypatch.setattr(sqlite3, "connect", real)
    history.finish(rid, {"ok": True, "seconds": 1.5, "stages": [{"id": "s", "type": "t", "status": "run"}]})
    rec = History(tmp_path).get(rid)
    assert rec.status == "ok" and rec.pipeline == "late" and rec.stages[0]["id"] == "s"


def test_readers_of_a_damaged_history_give_a_clear_message(pm, write_config, tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    cache = _cache(tmp_path)
    cache.mkdir(parents=True)
    (cache / "history.sqlite").write_bytes(b"\xc1" * 5000)
    with pytest.raises(HistoryError, match="is damaged .*the next 'pipe run' moves it aside"):
        History(cache).runs()
    result = CliRunner().invoke(cli.app, ["runs", "--cache", str(cache)])
    assert result.exit_code == 1 and "Error: the run history" in result.output and "Traceback" not in result.output
    assert (cache / "history.sqlite").read_bytes() == b"\xc1" * 5000  # reading moves nothing
