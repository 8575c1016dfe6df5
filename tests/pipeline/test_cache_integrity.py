"""Damaged cache entries are found, reported, quarantined and rebuilt; results equal a clean run's.

Each case damages one file of a finished run's cache (a byte flipped at
several offsets, a truncation, a removal, an added file, a hand-edited
manifest), then checks that ``pipe cache verify`` names the entry and the
file and exits 1, and that a rerun warns, moves the entry to quarantine/,
recomputes it and leaves every stored output byte-identical to a clean run.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline import cli, parquet
from pipeline.cache import Cache, DamagedEntry
from pipeline.config import load_pipeline
from pipeline.runner import Runner
from tests.robustness.helpers import output_digests

CONFIG = """name: integrity
stages:
  - {id: nums, uses: toy.numbers, with: {n: 50}}
  - {id: scaled, uses: toy.scale, inputs: [nums]}
  - {id: files, uses: toy.files, with: {count: 4}}
  - {id: texts, uses: toy.read_files, inputs: [files]}
  - {id: groups, uses: toy.groups, with: {n: 7}}
  - {id: means, uses: toy.run_means, inputs: [groups]}
"""


def project(root: Path) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "pyproject.toml").touch()
    cfg = root / "integrity.yaml"
    cfg.write_text(CONFIG)
    return cfg


def run(pm, cfg: Path, **kw) -> dict:
    return Runner(load_pipeline(cfg, pm), pm, **kw).run()


def cache_of(cfg: Path) -> Path:
    return cfg.parent / "datasets" / "cache"


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    """A finished run's project folder, copied by each test (the toy plugin is registered per test)."""
    from pipeline.plugins import PluginManager
    from tests.pipeline.conftest import TOY

    pm = PluginManager(load_defaults=False, load_entry_points=False)
    pm.register_module(str(TOY))
    cfg = project(tmp_path_factory.mktemp("clean"))
    run(pm, cfg)
    return cfg.parent


@pytest.fixture
def damaged_project(clean, tmp_path) -> tuple[Path, dict[str, str]]:
    """A copy of the clean project and its stage id -> cache key."""
    root = tmp_path / "p"
    shutil.copytree(clean, root)
    keys = {p["stage_id"]: p["key"] for p in (json.loads(m.read_text()) for m in
                                               (root / "datasets" / "cache" / "objects").glob("*/*/manifest.json"))}
    return root / "integrity.yaml", keys


def flip(fraction: float) -> Callable[[Path], None]:
    def damage(path: Path) -> None:
        data = bytearray(path.read_bytes())
        data[round(fraction * (len(data) - 1))] ^= 0x01
        path.write_bytes(bytes(data))
    damage.__name__ = f"flip@{fraction}"
    return damage


def truncate(fraction: float) -> Callable[[Path], None]:
    def damage(path: Path) -> None:
        data = path.read_bytes()
        path.write_bytes(data[: int(fraction * len(data))])
    damage.__name__ = f"truncate@{fraction}"
    return damage


def remove(path: Path) -> None:
    path.unlink()


def edit_rows(path: Path) -> None:
    m = json.loads(path.read_text())
    m["rows"] = {k: v + 1 for k, v in m["rows"].items()}
    path.write_text(json.dumps(m))


def drop_hashes(path: Path) -> None:
    m = json.loads(path.read_text())
    del m["digest"], m["content"]
    path.write_text(json.dumps(m))


def break_json(path: Path) -> None:
    path.write_text(path.read_text()[:-3])


def add_file(path: Path) -> None:
    (path.parent / "stray.parquet").write_bytes(b"PAR1")


def add_part(path: Path) -> None:
    """A part the manifest does not list, beside the listed ones (a copy of one of them)."""
    (path.parent / "part-000099.parquet").write_bytes(path.read_bytes())


BYTES = [flip(f) for f in (0.0, 0.3, 0.5, 0.8, 1.0)] + [truncate(f) for f in (0.0, 0.5, 0.99)] + [remove]
CASES = (
    [("nums", "out.parquet", d) for d in BYTES]
    + [("files", "files/part2.txt", d) for d in (flip(0.0), flip(1.0), truncate(0.5), truncate(0.0), remove)]
    + [("nums", "manifest.json", d) for d in (edit_rows, drop_hashes, break_json, add_file)]
    # a partitioned output kept as its parts (format 3): each part is hashed and checked
    + [("means", "out.parts/part-000002.parquet", d) for d in (flip(0.5), truncate(0.5), remove)]
    + [("means", "out.parts/part-000000.parquet", add_part)]
)


@pytest.fixture
def invoke(pm, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    runner = CliRunner()
    return lambda *args: runner.invoke(cli.app, list(args))


@pytest.mark.parametrize(("stage", "file", "damage"), CASES,
                         ids=[f"{s}:{f}:{d.__name__}" for s, f, d in CASES])
def test_damage_is_detected_quarantined_and_recomputed(pm, invoke, clean, damaged_project, stage, file, damage):
    cfg, keys = damaged_project
    cache = cache_of(cfg)
    entry = Cache(cache).entry_dir(keys[stage])
    damage(entry / file)

    # without a config an entry without hashes is taken for one written before them
    check = invoke("cache", "verify", *([str(cfg)] if damage is drop_hashes else ["--cache", str(cache)]))
    assert check.exit_code == 1, check.output
    assert keys[stage][:12] in check.output and "1 damaged" in check.output
    if damage is add_part:
        assert "file out.parts/part-000099.parquet is not listed" in check.output
    elif damage is not add_file and damage is not break_json:
        assert f"stage {stage}" in check.output and f"file {file}" in check.output

    summary = run(pm, cfg)
    by_id = {s["id"]: s for s in summary["stages"]}
    assert {sid: s["status"] for sid, s in by_id.items()} == {
        sid: "run" if sid == stage else "hit" for sid in keys}
    warning = by_id[stage]["warnings"][0]
    assert keys[stage][:12] in warning and f"stage {stage}" in warning and "quarantine" in warning
    assert output_digests(cache) == output_digests(cache_of(clean / "integrity.yaml"))
    (moved,) = (cache / "quarantine").iterdir()
    assert moved.name.startswith(keys[stage])
    note = json.loads((moved / "QUARANTINE.json").read_text())
    assert note["key"] == keys[stage] and note["problems"]
    assert invoke("cache", "verify", "--cache", str(cache)).exit_code == 0


def test_downstream_is_rebuilt_from_the_recomputed_entry(pm, clean, damaged_project):
    cfg, keys = damaged_project
    store = Cache(cache_of(cfg))
    flip(0.5)(store.entry_dir(keys["nums"]) / "out.parquet")
    store.remove(keys["scaled"])  # so scaled must load nums, after nums is rebuilt
    summary = run(pm, cfg)
    assert {s["id"]: s["status"] for s in summary["stages"]} == {"nums": "run", "scaled": "run", "files": "hit",
                                                                 "texts": "hit", "groups": "hit", "means": "hit"}
    assert output_digests(store.root) == output_digests(cache_of(clean / "integrity.yaml"))


def test_verify_repair_quarantines_and_config_restricts(pm, invoke, damaged_project, tmp_path):
    cfg, keys = damaged_project
    cache = cache_of(cfg)
    truncate(0.5)(Cache(cache).entry_dir(keys["texts"]) / "out.parquet")
    other = tmp_path / "other.yaml"
    other.write_text(CONFIG.replace("{n: 50}", "{n: 51}").split("  - {id: files")[0])
    only_other = invoke("cache", "verify", str(other), "--cache", str(cache))
    assert only_other.exit_code == 0 and "checked 0 entries" in only_other.output  # n: 51 has no entries yet
    repaired = invoke("cache", "verify", str(cfg), "--repair", "--json")
    assert repaired.exit_code == 1
    report = json.loads(repaired.stdout)
    assert report["checked"] == 6 and [d["key"] for d in report["damaged"]] == [keys["texts"]]
    assert Path(report["damaged"][0]["quarantined"]).is_dir()
    assert invoke("cache", "verify", str(cfg)).exit_code == 0
    assert {s["id"]: s["status"] for s in run(pm, cfg)["stages"]} == {
        "nums": "hit", "scaled": "hit", "files": "hit", "texts": "run", "groups": "hit", "means": "hit"}


def test_entries_without_hashes_are_unverifiable_not_damaged(invoke, damaged_project):
    cfg, keys = damaged_project
    cache = cache_of(cfg)
    drop_hashes(Cache(cache).entry_dir(keys["nums"]) / "manifest.json")
    legacy = invoke("cache", "verify", "--cache", str(cache))
    assert legacy.exit_code == 0 and "unverifiable" in legacy.output and keys["nums"][:12] in legacy.output
    assert invoke("cache", "verify", str(cfg)).exit_code == 1  # at a key this version writes: edited


def test_load_verifies_and_names_entry_stage_and_file(damaged_project):
    cfg, keys = damaged_project
    store = Cache(cache_of(cfg))
    flip(0.5)(store.entry_dir(keys["scaled"]) / "out.parquet")
    with pytest.raises(DamagedEntry, match=rf"entry {keys['scaled'][:12]} \(stage scaled, toy.scale\).*"
                                           r"file out.parquet content hash differs"):
        store.load(keys["scaled"], "out")
    assert store.load(keys["nums"], "out").df.height == 50


def test_load_and_scan_of_a_damaged_part_name_the_part(damaged_project):
    cfg, keys = damaged_project
    store = Cache(cache_of(cfg))
    whole = store.load(keys["means"], "out")
    assert whole.df.height == 28 and whole.meta == {"kind": "means"}
    assert store.scan(keys["means"], "out").df.collect().equals(whole.df)
    flip(0.5)(store.entry_dir(keys["means"]) / "out.parts" / "part-000003.parquet")
    for read in (store.load, store.scan):
        with pytest.raises(DamagedEntry, match=r"\(stage means, toy.run_means\).*file out.parts/part-000003.parquet "
                                               r"content hash differs"):
            read(keys["means"], "out")


def test_format_2_entries_of_partitioned_outputs_are_still_read_and_hit(pm, damaged_project):
    """An entry written before parts (one ``out.parquet``, no ``format``) is read and reused as it is."""
    cfg, keys = damaged_project
    store = Cache(cache_of(cfg))
    key = keys["means"]
    table = store.load(key, "out")
    manifest = {k: v for k, v in store.entry(key).manifest.items()
                if k not in ("format", "parts", "content", "digest", "key", "rows", "outputs", "created")}
    store.remove(key)
    staging = store.begin(key)
    whole = type(table)(table.df, table.meta)  # no part list: written as one file, as format 2 did
    store.commit(staging, {"out": whole}, manifest)
    old = json.loads((store.entry_dir(key) / "manifest.json").read_text())
    del old["format"]  # what a format-2 manifest looked like, sealed again
    from pipeline import integrity
    (store.entry_dir(key) / "manifest.json").write_text(json.dumps(integrity.seal(old, store.entry_dir(key))))
    assert (store.entry_dir(key) / "out.parquet").is_file() and not (store.entry_dir(key) / "out.parts").exists()
    assert store.load(key, "out").df.equals(table.df) and store.load(key, "out").meta == {"kind": "means"}
    assert {s["id"]: s["status"] for s in run(pm, cfg)["stages"]}["means"] == "hit"
    assert not store.verify(key)


def test_parquet_page_checksums_catch_a_flip_without_the_manifest(pm, write_config, tmp_path):
    path = write_config("name: lazy\nstages:\n  - {id: parts, uses: toy.lazy, with: {n: 3000}}\n")
    key = run(pm, path)["stages"][0]["key"]
    table = Cache(tmp_path / "datasets" / "cache").entry_dir(key) / "out.parquet"
    assert parquet.read(table)[0].height == 6000
    flip(0.3)(table)
    with pytest.raises(OSError, match="CRC checksum verification failed"):
        parquet.read(table)


@pytest.mark.slow
def test_two_runs_at_once_on_a_damaged_entry_both_succeed_and_agree(tmp_path):
    import os
    import subprocess
    import sys

    from tests.pipeline.conftest import TOY

    root = tmp_path / "both"
    cfg = project(root)
    shutil.copy(TOY, root / "toy_plugin.py")
    cfg.write_text(CONFIG.replace("name: integrity\n", "name: integrity\nplugins: [toy_plugin.py]\n")
                   .replace("{n: 50}", "{n: 50, sleep: 0.002}"))
    env = {**os.environ, "PIPE_NO_BUILTINS": "1"}
    cmd = [sys.executable, "-m", "pipeline", "run", str(cfg), "--json"]
    subprocess.run(cmd, cwd=root, env=env, check=True, capture_output=True)
    clean_digests = output_digests(cache_of(cfg))
    store = Cache(cache_of(cfg))
    (key,) = [k for k in store.entry_keys() if store.entry(k).manifest["stage_id"] == "nums"]
    flip(0.5)(store.entry_dir(key) / "out.parquet")
    procs = [subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(2)]
    summaries = [json.loads(p.communicate(timeout=120)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    warned = [s for summary in summaries for s in summary["stages"] if s["warnings"] and s["id"] == "nums"]
    assert len(warned) == 1 and key[:12] in warned[0]["warnings"][0]  # one run found it, the other waited
    assert len(list((store.root / "quarantine").iterdir())) == 1
    assert output_digests(store.root) == clean_digests
