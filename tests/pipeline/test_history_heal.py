"""Rows of the run history that do not parse are skipped, then removed by the next run (issue 29 broken 2).

SQLite still opens a file in which one byte inside a row flipped (``{"runs.seed": 2}`` ->
``{"runs.seed": 2]``), so nothing set such a file aside: ``pipe runs`` crashed with a raw
``JSONDecodeError``, the web view answered 500, and every later run left it as it was.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline import cli
from pipeline.cache import Cache
from pipeline.config import load_pipeline
from pipeline.history import History, HistoryError
from pipeline.history_rows import (
    SUSPECT_RUNS,
    SUSPECT_STAGES,
    BadRow,
    add_functions,
    run_fields,
    stage_fields,
)
from pipeline.runner import Runner
from pipeline.ui.app import create_app
from tests.pipeline.ui.asgi import asgi_get

TOY = Path(__file__).with_name("toy_plugin.py")
CONFIG = f"""name: heal
plugins: [{TOY}]
stages:
  - {{id: nums, uses: toy.numbers, with: {{n: 3}}}}
  - {{id: scaled, uses: toy.scale, inputs: [nums]}}
"""


def _project(tmp_path: Path) -> tuple[Path, Path]:
    (tmp_path / "pyproject.toml").touch()
    cfg = tmp_path / "heal.yaml"
    cfg.write_text(CONFIG)
    cache = tmp_path / "datasets" / "cache"
    Cache(cache).claim()  # tagged, as a run leaves it: a lone history.sqlite is not a cache (issue 29, weak 3)
    return cfg, cache


def _run(cfg: Path, pm, overrides: list[str] | None = None) -> dict:
    p = load_pipeline(cfg, pm, overrides=overrides)
    return Runner(p, p.plugin_manager or pm).run()


def _flip_a_byte(path: Path, before: bytes, after: bytes) -> None:
    """Edit the file's bytes in place, as a bad sector or a stray write would (same length)."""
    con = sqlite3.connect(path)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    data = path.read_bytes()
    assert data.count(before) == 1 and len(before) == len(after)
    path.write_bytes(data.replace(before, after))


@pytest.fixture
def damaged(tmp_path, pm):
    """Three runs recorded; the middle one's overrides flipped to ``{"nums.n": 2]`` in the file's bytes."""
    cfg, cache = _project(tmp_path)
    ids = [_run(cfg, pm, o)["run_id"] for o in ([], ["nums.n=2"], ["nums.n=4"])]
    _flip_a_byte(cache / "history.sqlite", b'{"nums.n": 2}', b'{"nums.n": 2]')
    return cfg, cache, ids


def test_pipe_runs_skips_a_row_that_does_not_parse_with_a_warning(damaged, monkeypatch, pm):
    cfg, cache, (first, bad, last) = damaged
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    result = CliRunner().invoke(cli.app, ["runs", "--cache", str(cache), "--json"])
    assert result.exit_code == 0, result.output
    assert "Traceback (most recent call last)" not in result.output
    assert f"run {bad!r} does not parse (column 'overrides': not JSON" in result.output
    assert first in result.output and last in result.output
    good = CliRunner().invoke(cli.app, ["runs", "show", first, "--cache", str(cache)])
    assert good.exit_code == 0 and first in good.output
    shown = CliRunner().invoke(cli.app, ["runs", "show", bad, "--cache", str(cache)])
    assert shown.exit_code == 1 and f"Error: the record of run {bad!r}" in shown.output
    assert "Traceback" not in shown.output
    assert not list(cache.glob("history.sqlite.damaged-*"))  # readers move nothing


def test_the_web_view_shows_the_runs_that_parse_and_says_which_row_it_skipped(damaged):
    cfg, cache, (first, bad, last) = damaged
    app = create_app([cfg])
    code, html = asgi_get(app, "/")  # one pipeline: a redirect to its page
    assert code == 302
    for page in ("/p/heal", "/p/heal/runs"):
        code, html = asgi_get(app, page)
        assert code == 200, html
        assert first in html and last in html and "does not parse" in html
    assert asgi_get(app, f"/runs/{first}")[0] == 200
    code, html = asgi_get(app, f"/runs/{bad}")
    assert code == 503 and "does not parse" in html


def test_the_next_run_keeps_a_copy_and_removes_the_row(damaged, pm):
    cfg, cache, (first, bad, last) = damaged
    summary = _run(cfg, pm)
    assert summary["ok"]
    (warning,) = summary["warnings"]
    assert f"had 1 row(s) that do not parse (run {bad!r}: column 'overrides'" in warning
    (aside,) = cache.glob("history.sqlite.damaged-*")
    assert aside.name in warning
    assert not aside.name.endswith(".partial")
    copy = sqlite3.connect(aside)
    assert copy.execute("SELECT overrides FROM runs WHERE id = ?", (bad,)).fetchone() == ('{"nums.n": 2]',)
    copy.close()
    history = History(cache)
    assert [r.id for r in history.runs()] == [summary["run_id"], last, first]
    assert history.problems == []
    with pytest.raises(KeyError):
        history.get(bad)
    assert _run(cfg, pm).get("warnings", []) == []  # healed once: later runs find nothing
    assert len(list(cache.glob("history.sqlite.damaged-*"))) == 1


@pytest.mark.parametrize(("column", "value", "message"), [
    ("pid", "abc", "column 'pid': expected an integer, got str 'abc'"),
    ("pid", 2**40, "column 'pid': 1099511627776 is out of range"),
    ("started", "yesterday", "column 'started': expected a number"),
    ("started", 1e300, "column 'started': 1e+300 is out of range"),
    ("seconds", b"\x00\x01", "column 'seconds': expected a number, got 2 bytes"),
    ("overrides", "[1, 2]", "column 'overrides': expected a JSON object, got list"),
    ("status", b"ok", "column 'status': expected text, got 2 bytes"),
    ("config", b"a\xffb", "column 'config': the text is not UTF-8"),
])
def test_every_kind_of_damage_in_a_run_row_is_skipped_then_removed(tmp_path, pm, column, value, message):
    cfg, cache = _project(tmp_path)
    keep = _run(cfg, pm)["run_id"]
    bad = _run(cfg, pm)["run_id"]
    con = sqlite3.connect(cache / "history.sqlite")
    if column == "config":  # text that is not UTF-8: written as a blob, then cast to text
        con.execute("UPDATE runs SET config = CAST(? AS TEXT) WHERE id = ?", (value, bad))
    else:
        con.execute(f"UPDATE runs SET {column} = ? WHERE id = ?", (value, bad))
    con.commit()
    con.close()
    history = History(cache)
    assert [r.id for r in history.runs()] == [keep]
    assert message in history.problems[0]
    summary = _run(cfg, pm)
    assert message in summary["warnings"][0]
    assert [r.id for r in History(cache).runs()] == [summary["run_id"], keep]
    assert History(cache).get(keep).stages  # the good run keeps its stages; the bad one's went with it
    con = sqlite3.connect(cache / "history.sqlite")
    assert con.execute("SELECT count(*) FROM stages WHERE run_id = ?", (bad,)).fetchone() == (0,)
    con.close()


def test_a_stage_row_that_does_not_parse_is_skipped_and_removed_alone(tmp_path, pm):
    cfg, cache = _project(tmp_path)
    rid = _run(cfg, pm)["run_id"]
    con = sqlite3.connect(cache / "history.sqlite")
    con.execute("UPDATE stages SET metrics = '{\"rows\": 3' WHERE run_id = ? AND stage_id = 'nums'", (rid,))
    con.commit()
    con.close()
    history = History(cache)
    assert [s["id"] for s in history.get(rid).stages] == ["scaled"]
    assert "a stage of run" in history.problems[0] and "column 'metrics': not JSON" in history.problems[0]
    code, html = asgi_get(create_app([cfg]), f"/runs/{rid}")  # the run's page: its good stage and a note
    assert code == 200 and "scaled" in html and "column &#39;metrics&#39;: not JSON" in html
    summary = _run(cfg, pm)
    assert "had 1 row(s) that do not parse" in summary["warnings"][0]
    assert [s["id"] for s in History(cache).get(rid).stages] == ["scaled"]  # the run stays, its good stage too


def test_the_sql_filter_selects_every_row_the_parser_refuses_and_clears_the_rest(tmp_path, pm):
    """The cheap check each run makes (SQLite's scan) must never miss a row the parser refuses."""
    cfg, cache = _project(tmp_path)
    for _ in range(3):
        _run(cfg, pm)
    con = sqlite3.connect(cache / "history.sqlite")
    con.row_factory = sqlite3.Row
    add_functions(con)
    damage = [("runs", "overrides", "'{'"), ("runs", "pid", "'7'||'x'"), ("runs", "host", "x'00ff'"),
              ("runs", "finished", "-1"), ("runs", "git_rev", "x'41'"), ("stages", "rows", "'[]'"),
              ("stages", "warnings", "'{}'"), ("stages", "position", "'p'"), ("stages", "seconds", "'1s'"),
              ("stages", "error", "CAST(x'c328' AS TEXT)")]
    for table, column, sql in damage:
        con.execute("SAVEPOINT s")
        con.execute(f"UPDATE {table} SET {column} = {sql} WHERE rowid = 1")
        parse, suspect = (run_fields, SUSPECT_RUNS) if table == "runs" else (stage_fields, SUSPECT_STAGES)
        con.text_factory = lambda b: b.decode("utf-8", "surrogateescape")
        row = con.execute(f"SELECT rowid, * FROM {table} WHERE rowid = 1").fetchone()
        with pytest.raises(BadRow):
            parse(row)
        assert 1 in [r["rowid"] for r in con.execute(suspect)], (table, column)
        con.execute("ROLLBACK TO s")
        con.execute("RELEASE s")
    # a metric that is NaN is valid to Python's json (the history writes it) but not to SQLite's:
    # a suspect the parser clears, so it is never removed
    con.execute("UPDATE stages SET metrics = '{\"m\": NaN}' WHERE rowid = 1")
    con.commit()
    con.close()
    assert _run(cfg, pm).get("warnings", []) == []
    assert History(cache).get(History(cache).runs()[-1].id).stages[0]["metrics"] != {}


def test_a_second_heal_finds_nothing_and_keeps_no_second_copy(damaged):
    cfg, cache, _ = damaged
    history = History(cache)
    con = sqlite3.connect(history.path, isolation_level=None)
    try:
        assert history.heal(con) == 1
        assert History(cache).heal(con) == 0
    finally:
        con.close()
    assert len(list(cache.glob("history.sqlite.damaged-*"))) == 1


def test_a_history_damaged_beyond_sqlite_is_still_a_history_error(tmp_path):
    (tmp_path / "history.sqlite").write_bytes(b"\xc1" * 5000)
    with pytest.raises(HistoryError, match="is damaged"):
        History(tmp_path).runs()


@pytest.mark.parametrize("btree", ["runs", "stages", "runs_by_pipeline", "sqlite_autoindex_runs_1",
                                   "sqlite_autoindex_stages_1"])
def test_a_damaged_page_anywhere_is_set_aside_by_the_next_run_and_the_readable_runs_kept(tmp_path, pm, btree):
    """Pages of tables and of indexes: a damaged index page was read by `pipe runs` only (its ORDER BY),
    so runs never set the file aside and `pipe runs` failed for good."""
    import random

    cfg, cache = _project(tmp_path)
    history = History(cache)
    first = history.begin(pipeline="heal", config=cfg)
    history.finish(first, {"ok": True, "stages": [{"id": f"s{j}", "type": "t", "status": "run",
                                                   "metrics": {"m": "x" * 100}} for j in range(5)]})
    con = sqlite3.connect(history.path)
    fillers = {first} | {f"{first}-{i:03d}" for i in range(149)}  # copies of the first run, in one transaction
    with con:
        for rid in sorted(fillers - {first}):
            con.execute("INSERT INTO runs SELECT ?, pipeline, config, config_hash, overrides, git_rev, started, finished, "
                        "status, host, pid, seconds, error FROM runs WHERE id = ?", (rid, first))
            con.execute("INSERT INTO stages SELECT ?, position, stage_id, type, status, seconds, key, rows, metrics, "
                        "warnings, error FROM stages WHERE run_id = ?", (rid, first))
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    try:  # the last page of the b-tree: a leaf when it has several
        (page,) = con.execute("SELECT max(pageno) FROM dbstat WHERE name = ?", (btree,)).fetchone()
    except sqlite3.OperationalError:
        pytest.skip("this SQLite has no dbstat table")
    finally:
        con.close()
    data = bytearray(history.path.read_bytes())
    data[(page - 1) * 4096:page * 4096] = random.Random(page).randbytes(4096)  # pages count from 1
    history.path.write_bytes(bytes(data))
    summary = _run(cfg, pm)
    assert summary["ok"] and "still readable in it" in summary["warnings"][0], summary.get("warnings")
    (aside,) = [p for p in cache.glob("history.sqlite.damaged-*") if not p.name.endswith(("-wal", "-shm"))]
    assert aside.stat().st_size >= len(data) // 2  # kept (with this run's start, written before the check)
    runs = History(cache).runs("heal")  # no HistoryError: the new file is whole
    assert runs[0].id == summary["run_id"] and {r.id for r in runs[1:]} <= fillers and len(runs) > 100
    assert _run(cfg, pm).get("warnings", []) == []

