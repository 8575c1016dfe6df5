"""The cache removes only what it created, replaces forced entries, and never serves a wrong folder.

Each test reproduces one failure of a hostile trial (issue 26): a `cache:` naming a user's
folder, a cache at the file system root, `--force` over an edited entry, two entry folders
swapped, a deleted manifest, an unreadable entry, and concurrent cleaners of stale folders.
"""

from __future__ import annotations

import builtins
import io
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import polars as pl
import pytest
from typer.testing import CliRunner

from pipeline import cli, integrity
from pipeline.cache import TAG, Cache, NotACache
from pipeline.config import load_pipeline
from pipeline.errors import PipeError
from pipeline.runner import Runner
from tests.robustness.helpers import output_digests

CONFIG = """name: safety
stages:
  - {id: nums, uses: toy.numbers, with: {n: 50}}
  - {id: scaled, uses: toy.scale, inputs: [nums]}
"""


def project(root: Path, config: str = CONFIG) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "pyproject.toml").touch()
    cfg = root / "safety.yaml"
    cfg.write_text(config)
    return cfg


def run(pm, cfg: Path, **kw) -> dict:
    return Runner(load_pipeline(cfg, pm), pm, **kw).run()


def keys_of(summary: dict) -> dict[str, str]:
    return {s["id"]: s["key"] for s in summary["stages"]}


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.fixture
def invoke(pm, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    runner = CliRunner()
    return lambda *args: runner.invoke(cli.app, [str(a) for a in args])


# -- 2: only folders the cache created ---------------------------------------------------------
def test_a_cache_naming_a_users_folder_is_refused_and_nothing_is_removed(pm, invoke, tmp_path):
    mine = tmp_path / "photos"
    (mine / "tmp" / "photos.2019.d").mkdir(parents=True)
    (mine / "tmp" / "photos.2019.d" / "beach.jpg").write_bytes(b"jpeg")
    (mine / "notes.txt").write_text("mine")
    cfg = project(tmp_path / "p", CONFIG + f"cache: {mine}\n")
    with pytest.raises(NotACache, match=rf"cache folder {mine} exists, is not empty and is not a narmax-pipe"):
        run(pm, cfg)
    result = invoke("run", cfg)
    assert result.exit_code == 1 and "Error: cache folder" in result.output and "Traceback" not in result.output
    assert invoke("cache", "verify", "--cache", mine).exit_code == 1
    assert (mine / "tmp" / "photos.2019.d" / "beach.jpg").read_bytes() == b"jpeg"
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt", "tmp"]  # no tag, no history, no objects


def test_a_cache_at_a_system_root_sweeps_nothing(tmp_path):
    root = tmp_path / "root"
    stale = root / "tmp" / f"systemd-private.{dead_pid()}.d"  # what the old rule read as a dead pid
    stale.mkdir(parents=True)
    (root / "etc").mkdir()
    with pytest.raises(NotACache):
        Cache(root).clean_stale()
    with pytest.raises(NotACache):
        Cache(root).begin("0" * 32)
    assert stale.is_dir() and sorted(p.name for p in (root / "tmp").iterdir()) == [stale.name]
    assert not Cache(Path("/")).is_cache()


def test_clean_stale_removes_only_the_names_the_cache_gives(pm, tmp_path):
    cfg = project(tmp_path / "p")
    run(pm, cfg)
    cache = Cache(tmp_path / "p" / "datasets" / "cache")
    assert (cache.root / TAG).read_text().startswith("Signature: 8a477f597d28d172789f06886806bc55")
    pid = dead_pid()
    ours = [f"{'a' * 32}.{pid}.0123abcd", f"scratch.{'a' * 32}.{pid}.0123abcd"]
    theirs = [f"photos.{pid}.d", f"{'a' * 32}.{pid}.notatoken", "x.1.y"]
    for name in ours + theirs:
        (cache.root / "tmp" / name).mkdir(parents=True)
    (cache.root / "tmp" / f"dask-probe.{pid}.89abcdef").write_text("token")
    keep = tmp_path / "kept"
    (keep / "x").mkdir(parents=True)
    (cache.root / "tmp" / f"{'b' * 32}.{pid}.0123abcd").symlink_to(keep, target_is_directory=True)
    assert cache.clean_stale() == 4
    assert sorted(p.name for p in (cache.root / "tmp").iterdir()) == sorted(theirs)
    assert (keep / "x").is_dir()  # a link is removed, never what it points to


def test_an_untagged_cache_of_an_earlier_version_is_adopted(pm, tmp_path):
    cfg = project(tmp_path / "p")
    first = run(pm, cfg)
    cache = tmp_path / "p" / "datasets" / "cache"
    (cache / TAG).unlink()
    again = run(pm, cfg)
    assert [s["status"] for s in again["stages"]] == ["hit", "hit"] and keys_of(again) == keys_of(first)
    assert (cache / TAG).is_file()


# -- 8: concurrent cleaners --------------------------------------------------------------------
def test_concurrent_cleaners_of_many_stale_folders_do_not_crash(tmp_path):
    cache = Cache(tmp_path / "cache")
    cache.claim()
    pid = dead_pid()
    for i in range(400):
        folder = cache.root / "tmp" / f"{i:032x}.{pid}.{i:08x}" / "files"
        folder.mkdir(parents=True)
        (folder / "x.bin").write_bytes(b"x" * 100)
    errors: list[BaseException] = []
    counts: list[int] = []
    barrier = threading.Barrier(8)

    def clean() -> None:
        barrier.wait()
        try:
            counts.append(cache.clean_stale())
        except BaseException as exc:  # noqa: BLE001 - collected for the assertion
            errors.append(exc)

    threads = [threading.Thread(target=clean) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and sum(counts) == 400
    assert list((cache.root / "tmp").iterdir()) == []


# -- 3: --force replaces ---------------------------------------------------------------------
def test_force_replaces_an_edited_and_resealed_entry(pm, tmp_path):
    cfg = project(tmp_path / "p")
    keys = keys_of(run(pm, cfg))
    cache = Cache(tmp_path / "p" / "datasets" / "cache")
    clean = cache.load(keys["nums"], "out").df
    entry = cache.entry_dir(keys["nums"])
    edited = clean.with_columns(pl.col("x") * 2)
    edited.write_parquet(entry / "out.parquet")
    manifest = json.loads((entry / "manifest.json").read_text())
    (entry / "manifest.json").write_text(json.dumps(integrity.seal(manifest, entry)))
    assert cache.verify(keys["nums"]) == [] and cache.load(keys["nums"], "out").df.equals(edited)

    summary = run(pm, cfg, force=["nums"])
    assert [s["status"] for s in summary["stages"]] == ["run", "run"]
    assert cache.load(keys["nums"], "out").df.equals(clean)
    assert cache.verify(keys["nums"]) == [] and list((cache.root / "tmp").iterdir()) == []


# -- 4: swapped folders ------------------------------------------------------------------------
def test_swapped_entry_folders_are_damaged_quarantined_and_rebuilt(pm, invoke, tmp_path):
    cfg = project(tmp_path / "p")
    keys = keys_of(run(pm, cfg))
    cache = Cache(tmp_path / "p" / "datasets" / "cache")
    clean = output_digests(cache.root)
    a, b = cache.entry_dir(keys["nums"]), cache.entry_dir(keys["scaled"])
    a.rename(a.with_name("swap"))
    b.rename(a)
    a.with_name("swap").rename(b)

    for args in (("--cache", cache.root), (cfg,)):
        check = invoke("cache", "verify", *args)
        assert check.exit_code == 1 and "2 damaged" in check.output, check.output
        assert "moved or swapped" in check.output
    with pytest.raises(PipeError, match="moved or swapped"):
        cache.load(keys["nums"], "out")
    plan = invoke("run", cfg, "--dry-run")
    assert plan.output.count("damaged") >= 2, plan.output
    summary = run(pm, cfg)
    assert [s["status"] for s in summary["stages"]] == ["run", "run"]
    assert all("moved or swapped" in s["warnings"][0] for s in summary["stages"])
    assert output_digests(cache.root) == clean


# -- weak spot: a deleted manifest ---------------------------------------------------------------
def test_a_deleted_manifest_is_reported_and_not_rebuilt_silently(pm, invoke, tmp_path):
    cfg = project(tmp_path / "p")
    keys = keys_of(run(pm, cfg))
    cache = Cache(tmp_path / "p" / "datasets" / "cache")
    (cache.entry_dir(keys["nums"]) / "manifest.json").unlink()
    check = invoke("cache", "verify", cfg)
    assert check.exit_code == 1 and "1 damaged" in check.output and keys["nums"][:12] in check.output
    plan = invoke("run", cfg, "--dry-run")
    assert "damaged" in plan.output and "manifest.json" in plan.output, plan.output
    summary = run(pm, cfg)
    nums = summary["stages"][0]
    assert nums["status"] == "run" and "quarantine" in nums["warnings"][0]
    assert len(list((cache.root / "quarantine").iterdir())) == 1


def test_dry_run_shows_a_damaged_entry_as_damaged(pm, invoke, tmp_path):
    cfg = project(tmp_path / "p")
    keys = keys_of(run(pm, cfg))
    table = Cache(tmp_path / "p" / "datasets" / "cache").entry_dir(keys["scaled"]) / "out.parquet"
    data = bytearray(table.read_bytes())
    data[len(data) // 2] ^= 1
    table.write_bytes(bytes(data))
    plan = invoke("run", cfg, "--dry-run", "--json")
    assert [p["action"] for p in json.loads(plan.stdout)] == ["hit", "damaged"]
    text = invoke("run", cfg, "--dry-run").output
    assert "damaged" in text and "content hash differs" in text


# -- 6: an unreadable entry --------------------------------------------------------------------
@pytest.fixture
def unreadable(monkeypatch):
    """Make an entry folder behave as ``chmod 000`` does for a user who is not root."""

    def make(entry: Path) -> None:
        inside = str(entry) + os.sep

        def guard(fn):
            def wrapped(path, *args, **kwargs):
                if isinstance(path, (str, os.PathLike)) and os.fspath(path).startswith(inside):
                    raise PermissionError(13, "Permission denied", os.fspath(path))
                return fn(path, *args, **kwargs)
            return wrapped

        for module, name in ((os, "stat"), (os, "scandir"), (os, "listdir"), (builtins, "open"), (io, "open")):
            monkeypatch.setattr(module, name, guard(getattr(module, name)))
        real_rename = os.rename

        def rename(src, dst, *args, **kwargs):  # moving a directory to another parent needs write access to it
            if os.fspath(src) == str(entry):
                raise PermissionError(13, "Permission denied", os.fspath(src))
            return real_rename(src, dst, *args, **kwargs)

        monkeypatch.setattr(os, "rename", rename)

    return make


def test_an_unreadable_entry_is_an_error_naming_it_or_damaged(pm, invoke, tmp_path, unreadable):
    cfg = project(tmp_path / "p")
    keys = keys_of(run(pm, cfg))
    cache = Cache(tmp_path / "p" / "datasets" / "cache")
    unreadable(cache.entry_dir(keys["nums"]))
    key = keys["nums"][:12]

    ran = invoke("run", cfg)
    assert ran.exit_code == 1 and key in ran.output and "Permission denied" in ran.output, ran.output
    plan = invoke("run", cfg, "--dry-run")
    assert plan.exit_code == 0 and "damaged" in plan.output and key in plan.output, plan.output
    for args in ((cfg,), ("--cache", cache.root), (cfg, "--repair")):
        check = invoke("cache", "verify", *args)
        assert check.exit_code == 1 and key in check.output and "unreadable" in check.output, check.output
    assert "not moved" in check.output
    for result in (ran, plan, check):
        assert result.exception is None or isinstance(result.exception, SystemExit), result.exception


@pytest.mark.slow  # subprocesses
def test_a_real_chmod_000_entry_as_an_unprivileged_user(tmp_path):
    """With a real ``chmod 000``; as root (who ignores permissions) the runs drop the capabilities that do."""
    import shutil

    from tests.pipeline import permissions
    from tests.pipeline.conftest import TOY

    root = tmp_path
    try:
        cfg = project(root / "p", CONFIG.replace("name: safety\n", "name: safety\nplugins: [toy_plugin.py]\n"))
        shutil.copy(TOY, root / "p" / "toy_plugin.py")
        env = {"PIPE_NO_BUILTINS": "1", "HOME": str(root)}

        def pipe(*args: str):
            return permissions.pipe(*args, cwd=root / "p", env=env)

        first = pipe("run", str(cfg), "--json")
        assert first.returncode == 0, first.stderr
        key = json.loads(first.stdout)["stages"][0]["key"]
        os.chmod(Cache(root / "p" / "datasets" / "cache").entry_dir(key), 0)
        for args in (("run", str(cfg)), ("cache", "verify", str(cfg)), ("cache", "verify", str(cfg), "--repair")):
            result = pipe(*args)
            assert result.returncode == 1 and key[:12] in result.stderr + result.stdout, result
            assert "Traceback" not in result.stderr, result.stderr
        plan = pipe("run", str(cfg), "--dry-run")
        assert plan.returncode == 0 and "damaged" in plan.stdout and "Traceback" not in plan.stderr, plan
    finally:
        permissions.restore(root)
