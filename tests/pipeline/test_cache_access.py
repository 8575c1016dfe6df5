"""A cache that may not be read or written in places gives clear errors, and a read-only one still serves.

Issue 29, weak 3 to 6: a folder holding only a user's ``history.sqlite`` was adopted as a cache
and its database changed; an unlistable ``objects/<xx>`` made ``pipe cache verify`` say
"0 damaged"; a ``chmod 000`` lock file or ``tmp/`` gave a raw ``PermissionError`` on every run,
cached runs included; a read-only cache gave a traceback on a warm run, and ``pipe runs`` said
"attempt to write a readonly database".

Each case runs twice: in-process with the failing calls simulated (always, fast), and with real
permission bits in a subprocess that obeys them, as root too (``tests/pipeline/permissions.py``).
"""

from __future__ import annotations

import builtins
import hashlib
import io
import json
import os
import shutil
import sqlite3
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline import cli
from pipeline.cache import Cache, NotACache
from pipeline.config import load_pipeline
from pipeline.runner import Runner
from tests.pipeline import permissions
from tests.pipeline.conftest import TOY

CONFIG = """name: access
stages:
  - {id: nums, uses: toy.numbers, with: {n: 50}}
  - {id: scaled, uses: toy.scale, inputs: [nums]}
"""


def project(root: Path, extra: str = "") -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "pyproject.toml").touch()
    cfg = root / "access.yaml"
    cfg.write_text(CONFIG + extra)
    return cfg


def run(pm, cfg: Path, **kw) -> dict:
    return Runner(load_pipeline(cfg, pm), pm, **kw).run()


@pytest.fixture
def invoke(pm, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    runner = CliRunner()
    return lambda *args: runner.invoke(cli.app, [str(a) for a in args])


@pytest.fixture
def denied(monkeypatch):
    """Make a folder or file answer as ``chmod 000`` makes it answer to a user who is not root.

    The path itself may still be looked at (its parent is readable); listing or opening it, and
    anything below it, fails with ``PermissionError``.
    """

    def make(path: Path) -> None:
        target = str(path)

        def blocked(p) -> bool:
            s = os.fspath(p) if isinstance(p, (str, os.PathLike)) else None
            return s is not None and (s == target or s.startswith(target + os.sep))

        def guard(fn, inside_only: bool = False):
            def wrapped(p, *args, **kwargs):
                s = os.fspath(p) if isinstance(p, (str, os.PathLike)) else ""
                if blocked(p) and not (inside_only and s == target):
                    raise PermissionError(13, "Permission denied", s)
                return fn(p, *args, **kwargs)
            return wrapped

        for module, name in ((os, "scandir"), (os, "listdir"), (builtins, "open"), (io, "open"), (os, "open"),
                             (os, "mkdir")):
            monkeypatch.setattr(module, name, guard(getattr(module, name)))
        monkeypatch.setattr(os, "stat", guard(os.stat, inside_only=True))

    return make


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# -- weak 3: a user's history.sqlite is not a cache --------------------------------------------
def users_database(folder: Path) -> Path:
    folder.mkdir(parents=True)
    db = folder / "history.sqlite"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE diary (day TEXT, entry TEXT)")
    con.execute("INSERT INTO diary VALUES ('monday', 'mine')")
    con.commit()
    con.close()
    return db


def test_a_folder_with_only_a_users_history_sqlite_is_not_adopted(pm, invoke, tmp_path):
    db = users_database(tmp_path / "mine")
    before = digest(db)
    cfg = project(tmp_path / "p", f"cache: {db.parent}\n")
    with pytest.raises(NotACache):
        run(pm, cfg)
    result = invoke("run", cfg)
    assert result.exit_code == 1 and "is not a narmax-pipe cache" in result.output and "Traceback" not in result.output
    listed = invoke("runs", "--cache", db.parent)
    assert listed.exit_code == 1 and "not a narmax-pipe run history" in listed.output, listed.output
    assert digest(db) == before and sorted(p.name for p in db.parent.iterdir()) == ["history.sqlite"]
    con = sqlite3.connect(f"{db.as_uri()}?mode=ro", uri=True)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "delete"  # not switched to WAL
    con.close()


def test_a_new_folder_another_run_is_tagging_right_now_is_a_cache(tmp_path):
    """Two runs claiming one new cache: the first has written its tag's temporary file, not yet
    renamed it; the second must not take the folder for a user's (a race seen in CI)."""
    root = tmp_path / "cache"
    root.mkdir()
    (root / ".CACHEDIR.TAG.4242.0badf00d").write_text("Signature: 8a477f597d28d172789f06886806bc55\n")
    cache = Cache(root)
    assert cache.is_cache()
    cache.claim()
    assert (root / "CACHEDIR.TAG").is_file()
    other = tmp_path / "mine"  # beside a user's file, a stray tag file does not make a cache
    other.mkdir()
    (other / ".CACHEDIR.TAG.4242.0badf00d").write_text("x")
    (other / "notes.txt").write_text("a user's")
    assert not Cache(other).is_cache()


def test_readers_leave_an_empty_history_file_as_it_is(tmp_path):
    """Readers open the history read-only: an empty file (a run stopped as it created it) is no runs."""
    from pipeline.history import History

    (tmp_path / "history.sqlite").touch()
    assert History(tmp_path).runs() == [] and (tmp_path / "history.sqlite").stat().st_size == 0


# -- weak 4: an unlistable objects/<xx> --------------------------------------------------------
def test_an_unlistable_objects_folder_is_reported_by_verify_and_ls(pm, invoke, tmp_path, denied):
    cfg = project(tmp_path / "p")
    key = run(pm, cfg)["stages"][0]["key"]
    cache = Cache(tmp_path / "p" / "datasets" / "cache")
    denied(cache.root / "objects" / key[:2])
    check = invoke("cache", "verify", "--cache", cache.root)
    assert check.exit_code == 1, check.output
    assert f"objects/{key[:2]} cannot be listed (Permission denied)" in check.output
    assert "1 folders of objects/ could not be listed" in check.output
    listed = invoke("cache", "ls", "--cache", cache.root)
    assert listed.exit_code == 1 and f"objects/{key[:2]} cannot be listed" in listed.output, listed.output
    as_json = json.loads(invoke("cache", "verify", "--cache", cache.root, "--json").stdout)
    assert as_json["unlisted"] == [{"folder": f"objects/{key[:2]}", "problem": as_json["unlisted"][0]["problem"]}]


# -- weak 5: a lock file or tmp/ that cannot be opened -----------------------------------------
def test_an_unopenable_lock_file_still_serves_hits_and_names_itself_for_a_miss(pm, invoke, tmp_path, denied):
    cfg = project(tmp_path / "p")
    keys = [s["key"] for s in run(pm, cfg)["stages"]]
    lock = tmp_path / "p" / "datasets" / "cache" / "locks" / f"{keys[0]}.lock"
    assert lock.is_file()
    denied(lock)
    warm = invoke("run", cfg, "--json")
    assert warm.exit_code == 0 and [s["status"] for s in json.loads(warm.stdout)["stages"]] == ["hit", "hit"]
    forced = invoke("run", cfg, "--force", "nums")
    assert forced.exit_code == 1 and f"cannot open the cache's {lock} (Permission denied)" in forced.output
    assert "fix its permissions" in forced.output and "Traceback" not in forced.output


def test_an_unreadable_tmp_folder_still_serves_hits_and_names_itself_for_a_miss(pm, invoke, tmp_path, denied):
    cfg = project(tmp_path / "p")
    run(pm, cfg)
    tmp = tmp_path / "p" / "datasets" / "cache" / "tmp"
    tmp.mkdir(exist_ok=True)
    denied(tmp)
    warm = invoke("run", cfg)
    assert warm.exit_code == 0 and "Traceback" not in warm.output, warm.output
    forced = invoke("run", cfg, "--force", "nums")
    assert forced.exit_code == 1 and f"cannot read the cache's {tmp} (Permission denied)" in forced.output
    assert "Traceback" not in forced.output


# -- the same with real permission bits --------------------------------------------------------
@pytest.fixture
def unprivileged_project(tmp_path):
    """A project with the toy plugin that ``permissions.pipe`` runs, and the permissions restored after."""
    root = tmp_path / "p"
    cfg = project(root, "plugins: [toy_plugin.py]\n")
    shutil.copy(TOY, root / "toy_plugin.py")
    env = {"PIPE_NO_BUILTINS": "1", "HOME": str(tmp_path)}
    yield cfg, (lambda *args: permissions.pipe(*args, cwd=root, env=env))
    permissions.restore(tmp_path)


@pytest.mark.slow  # subprocesses
def test_real_permission_problems_are_reported_without_a_traceback(unprivileged_project):
    cfg, pipe = unprivileged_project
    first = pipe("run", cfg, "--json")
    assert first.returncode == 0, first.stderr
    keys = [s["key"] for s in json.loads(first.stdout)["stages"]]
    cache = cfg.parent / "datasets" / "cache"
    lock, tmp, prefix = cache / "locks" / f"{keys[0]}.lock", cache / "tmp", cache / "objects" / keys[0][:2]
    tmp.mkdir(exist_ok=True)
    for path in (lock, tmp):
        os.chmod(path, 0)
    warm = pipe("run", cfg, "--json")
    assert warm.returncode == 0 and [s["status"] for s in json.loads(warm.stdout)["stages"]] == ["hit", "hit"], warm
    forced = pipe("run", cfg, "--force", "nums")
    assert forced.returncode == 1 and "Permission denied" in forced.stderr and "Traceback" not in forced.stderr
    os.chmod(prefix, 0)
    for args in (("cache", "verify", "--cache", cache), ("cache", "ls", "--cache", cache)):
        result = pipe(*args)
        assert result.returncode == 1 and f"objects/{keys[0][:2]} cannot be listed" in result.stderr, result
        assert "Traceback" not in result.stderr


@pytest.mark.slow  # subprocesses
def test_a_read_only_cache_serves_a_warm_run_and_its_history(unprivileged_project):
    """Issue 29, weak 6: every folder and file of the cache without write permission."""
    cfg, pipe = unprivileged_project
    assert pipe("run", cfg).returncode == 0
    cache = cfg.parent / "datasets" / "cache"
    before = {p.relative_to(cache).as_posix(): p.read_bytes() for p in cache.rglob("*") if p.is_file()}
    for path in [cache, *cache.rglob("*")]:
        os.chmod(path, 0o555 if path.is_dir() else 0o444)
    warm = pipe("run", cfg, "--json")
    assert warm.returncode == 0, warm.stderr
    summary = json.loads(warm.stdout)
    assert [s["status"] for s in summary["stages"]] == ["hit", "hit"] and "Traceback" not in warm.stderr
    assert any("could not be written" in w for w in summary.get("warnings", [])), summary.get("warnings")
    runs = pipe("runs", "--cache", cache, "--json")
    assert runs.returncode == 0 and len(json.loads(runs.stdout)) == 1, runs
    forced = pipe("run", cfg, "--force", "nums")
    assert forced.returncode == 1 and "read-only" in forced.stderr and "Traceback" not in forced.stderr, forced
    after = {p.relative_to(cache).as_posix(): p.read_bytes() for p in cache.rglob("*") if p.is_file()}
    assert after == before
