"""The parse memo of code hashes: the same keys with or without it, and never a stale record.

A warm rerun hashes the code of every stage; the memo spares it parsing about 80 modules
again. It must give the keys a fresh parse gives, and forget a file as soon as its size,
mtime, ctime or inode moves, even when an edit keeps the size and restores the mtime.
"""

from __future__ import annotations

import importlib
import os
import sys
import threading
import time

import pytest

import pipeline
from pipeline import StageSpec, codehash
from pipeline.cache import CODE_MEMO
from pipeline.plugins import PluginManager

pytestmark = pytest.mark.slow  # the fast subset: pytest -m "not slow"


def builtin_keys() -> dict[str, str]:
    codehash.clear_caches()
    manager = PluginManager(load_entry_points=False)
    return {name: codehash.code_hash(spec) for name, spec in manager.stages.items()}


def test_builtin_keys_are_the_same_from_the_memo_and_it_spares_every_parse(tmp_path, monkeypatch):
    fresh = builtin_keys()
    memo_file = tmp_path / "codehash.json"
    with codehash.remembered(memo_file):
        assert builtin_keys() == fresh  # filling the memo
    assert memo_file.is_file()

    def no_parse(name):
        raise AssertionError(f"{name} was parsed although the memo holds it")

    monkeypatch.setattr(codehash, "_tree", no_parse)
    with codehash.remembered(memo_file):
        assert builtin_keys() == fresh
    monkeypatch.undo()
    codehash.clear_caches()


@pytest.mark.parametrize("content", ["{not json", '{"version": "other", "files": {}}', "[]"])
def test_an_unreadable_or_foreign_memo_is_ignored_and_rewritten(tmp_path, content):
    fresh = builtin_keys()
    memo_file = tmp_path / "codehash.json"
    memo_file.write_text(content)
    with codehash.remembered(memo_file) as memo:
        assert builtin_keys() == fresh
    assert memo.records and memo_file.read_text() != content
    codehash.clear_caches()


@pytest.fixture
def memopkg(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    pkg = tmp_path / "memopkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "lib.py").write_text("def value():\n    return 1\n")
    (pkg / "stages.py").write_text("from memopkg import lib\n\n\ndef run(inputs, params, ctx):\n"
                                   "    return lib.value()\n\n\ndef other(inputs, params, ctx):\n    return 7\n")
    yield pkg
    for name in [m for m in sys.modules if m.startswith("memopkg")]:
        del sys.modules[name]
    codehash.clear_caches()


def key(memo_file) -> str:
    codehash.clear_caches()
    sys.modules.pop("memopkg.stages", None)
    module = importlib.import_module("memopkg.stages")
    with codehash.remembered(memo_file):
        return codehash.code_hash(StageSpec("m.run", module.run, doc="Memoised."))


def age(path, seconds: float = 60.0) -> None:
    """Date a file back, so that the memo may remember it (it skips files changed in the last seconds)."""
    then = time.time() - seconds
    os.utime(path, (then, then))


def test_an_edit_that_keeps_size_and_mtime_is_still_seen(memopkg, tmp_path):
    memo_file = tmp_path / "codehash.json"
    stages = memopkg / "stages.py"
    for f in memopkg.iterdir():
        age(f)
    first = key(memo_file)
    assert key(memo_file) == first
    stat = stages.stat()
    time.sleep(0.05)  # past the file system's timestamp tick, so that the edit's ctime differs
    text = stages.read_text()
    edited = text.replace("return lib.value()", "return lib.VALUE()")  # same size
    assert len(edited) == len(text)
    stages.write_text(edited)
    os.utime(stages, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # the old mtime restored: ctime still moves
    assert stages.stat().st_size == stat.st_size and stages.stat().st_mtime_ns == stat.st_mtime_ns
    assert key(memo_file) != first


def test_a_file_changed_just_now_is_not_remembered(memopkg, tmp_path):
    memo_file = tmp_path / "codehash.json"
    for f in memopkg.iterdir():
        age(f)
    (memopkg / "stages.py").write_text((memopkg / "stages.py").read_text() + "\n# fresh\n")
    key(memo_file)
    memo = codehash.ParseMemo(memo_file)
    remembered = {k.split(":")[1] for k in memo.records}
    assert "memopkg.stages" not in remembered and "memopkg.lib" in remembered


def test_editing_a_module_hashed_whole_changes_the_key_through_the_memo(memopkg, tmp_path):
    memo_file = tmp_path / "codehash.json"
    for f in memopkg.iterdir():
        age(f)
    first = key(memo_file)
    (memopkg / "lib.py").write_text("def value():\n    return 2\n")
    age(memopkg / "lib.py")
    assert key(memo_file) != first
    (memopkg / "helper.py").write_text("Y = 1\n")  # a new module nobody imports
    (memopkg / "lib.py").write_text("from memopkg import helper\n\n\ndef value():\n    return helper.Y\n")
    age(memopkg / "lib.py")
    second = key(memo_file)
    (memopkg / "helper.py").write_text("Y = 2\n")  # now imported by lib: hashed whole
    assert key(memo_file) != second


PLUGIN = '''
import polars as pl
from pipeline import hookimpl, StageSpec, NoParams


def const(inputs, params, ctx):
    return pl.DataFrame({"value": [1]})


@hookimpl
def pipe_register_stages(register):
    register(StageSpec("mine.const", const, NoParams, doc="One row."))
'''


def test_runs_keep_the_memo_in_their_cache_and_an_edited_stage_still_reruns(tmp_path):
    (tmp_path / "pyproject.toml").touch()
    plugin = tmp_path / "mine.py"
    plugin.write_text(PLUGIN)
    age(plugin)
    cfg = tmp_path / "p.yaml"
    cfg.write_text("name: memo\nplugins: [mine.py]\nstages:\n  - {id: c, uses: mine.const}\n")
    manager = PluginManager(load_defaults=False, load_entry_points=False)

    def status() -> str:
        codehash.clear_caches()  # as a new process would start
        return pipeline.run(cfg, pm=manager).summary["stages"][0]["status"]

    assert status() == "run"
    assert status() == "hit"
    memo_file = tmp_path / "datasets" / "cache" / CODE_MEMO
    assert any(":" + str(plugin) in k for k in codehash.ParseMemo(memo_file).records)
    assert status() == "hit"
    stat = plugin.stat()
    time.sleep(0.05)
    plugin.write_text(PLUGIN.replace('[1]})', '[2]})'))  # the same size, the old mtime restored
    os.utime(plugin, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert plugin.stat().st_size == stat.st_size
    assert status() == "run"


def test_blocks_in_two_threads_that_overlap_keep_their_own_memo(tmp_path):
    """Thread A enters, B enters, A leaves while B is inside, then B leaves (issue 29 weak 13).

    With one module-global memo, A's exit put back None under B, and B's exit called
    ``None.save()``: the sporadic 500s of ``pipe ui`` under concurrent page loads.
    """
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()
    seen: dict[str, object] = {}
    errors: list[BaseException] = []

    def thread_a():
        with codehash.remembered(tmp_path / "a.json") as memo:
            seen["a"] = memo
            a_in.set()
            b_in.wait(10)
        a_out.set()

    def thread_b():
        try:
            a_in.wait(10)
            with codehash.remembered(tmp_path / "b.json") as memo:
                b_in.set()
                a_out.wait(10)
                seen["b inside after a left"] = codehash._MEMO.get() is memo
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=thread_a), threading.Thread(target=thread_b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert errors == [] and seen["b inside after a left"] is True
    assert codehash._MEMO.get() is None  # this thread never entered a block


def test_many_threads_hashing_at_once_agree_with_one(tmp_path):
    fresh = builtin_keys()
    memo_file = tmp_path / "codehash.json"
    results: list[dict[str, str]] = []
    errors: list[BaseException] = []

    def work():
        try:
            for _ in range(3):
                with codehash.remembered(memo_file):
                    manager = PluginManager(load_entry_points=False)
                    results.append({n: codehash.code_hash(s) for n, s in manager.stages.items()})
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert errors == [] and len(results) == 24 and all(r == fresh for r in results)
    assert not list(tmp_path.glob(".*.tmp"))  # every writer's temporary file renamed or removed
