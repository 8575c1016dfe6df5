"""Outside input files: content hashing on request, and ``cache clear --keep`` when they are missing.

Issue 29, weak 22: a CSV edited to the same size with its mtime restored kept serving the stale
result until ``--force``; ``pipe run --rehash`` (or ``inputs: hash``) now reruns it and what
depends on it. Weak 21: ``pipe cache clear --keep CFG`` while CFG's CSV was moved away removed
all of CFG's entries and printed "kept 3".
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline import cli
from pipeline.inputs import FIELD
from tests.pipeline.conftest import TOY
from tests.robustness.helpers import builtin_pm, has_stages

pytestmark = pytest.mark.skipif(not has_stages("ingest.csv"), reason="ingest.csv is not registered")

CONFIG = """name: content
plugins: [toy_plugin.py]
stages:
  - {id: data, uses: ingest.csv, with: {path: data.csv}}
  - {id: scaled, uses: toy.scale, inputs: [data], with: {factor: 2}}
"""


@pytest.fixture
def invoke(monkeypatch):
    pm = builtin_pm()
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    runner = CliRunner()
    return lambda *args: runner.invoke(cli.app, [str(a) for a in args])


def project(root: Path, extra: str = "") -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "pyproject.toml").touch()
    shutil.copy(TOY, root / "toy_plugin.py")
    (root / "data.csv").write_text("t,x\n0.0,1.0\n0.5,2.0\n")
    cfg = root / "content.yaml"
    cfg.write_text(CONFIG + extra)
    return cfg


def run_json(invoke, *args) -> dict:
    result = invoke("run", *args, "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def statuses(summary: dict) -> list[str]:
    return [s["status"] for s in summary["stages"]]


def edit_in_place_keeping_size_and_mtime(path: Path, text: str) -> None:
    st = path.stat()
    assert len(text.encode()) == st.st_size
    path.write_text(text)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def scaled_x(summary: dict) -> list[float]:
    import polars as pl

    return pl.read_parquet(summary["stages"][1]["outputs"]["out"]["path"])["x"].to_list()


@pytest.mark.usefixtures("chdir_project")
def test_rehash_reruns_a_stage_whose_file_changed_without_its_size_or_mtime(invoke, tmp_path):
    cfg = project(tmp_path / "p")
    first = run_json(invoke, cfg, "--rehash")  # a miss run on request records its files' content
    assert scaled_x(first) == [2.0, 4.0]
    edit_in_place_keeping_size_and_mtime(tmp_path / "p" / "data.csv", "t,x\n0.0,3.0\n0.5,2.0\n")
    stale = run_json(invoke, cfg)
    assert statuses(stale) == ["hit", "hit"] and scaled_x(stale) == [2.0, 4.0]  # the fingerprint rule, documented
    plan = json.loads(invoke("run", cfg, "--rehash", "--dry-run", "--json").stdout)
    assert [p["action"] for p in plan] == ["run", "run"]
    fresh = run_json(invoke, cfg, "--rehash")
    assert statuses(fresh) == ["run", "run"] and scaled_x(fresh) == [6.0, 4.0]
    assert "content differs" in fresh["stages"][0]["warnings"][0]
    assert [s["key"] for s in fresh["stages"]] == [s["key"] for s in first["stages"]]  # replaced under its key
    later = run_json(invoke, cfg)  # without --rehash: the fresh entries, not the stale ones
    assert statuses(later) == ["hit", "hit"] and scaled_x(later) == [6.0, 4.0]
    assert statuses(run_json(invoke, cfg, "--rehash")) == ["hit", "hit"]  # unchanged content: nothing reruns


@pytest.mark.usefixtures("chdir_project")
def test_rehash_over_an_entry_written_without_it_reruns_it_once(invoke, tmp_path):
    cfg = project(tmp_path / "p")
    first = run_json(invoke, cfg)  # not on request: nothing read twice, no digest recorded
    entry = Path(first["stages"][0]["outputs"]["scans"]["path"]).parent
    assert FIELD not in json.loads((entry / "manifest.json").read_text())
    once = run_json(invoke, cfg, "--rehash")
    assert statuses(once) == ["run", "run"] and "records no content hash" in once["stages"][0]["warnings"][0]
    assert json.loads((entry / "manifest.json").read_text())[FIELD]
    assert statuses(run_json(invoke, cfg, "--rehash")) == ["hit", "hit"]


@pytest.mark.usefixtures("chdir_project")
def test_inputs_hash_in_the_config_checks_content_on_every_run(invoke, tmp_path):
    cfg = project(tmp_path / "p", "inputs: hash\n")
    first = run_json(invoke, cfg)
    entry = Path(first["stages"][0]["outputs"]["scans"]["path"]).parent
    assert json.loads((entry / "manifest.json").read_text())[FIELD]
    edit_in_place_keeping_size_and_mtime(tmp_path / "p" / "data.csv", "t,x\n0.0,1.0\n0.5,5.0\n")
    again = run_json(invoke, cfg)
    assert statuses(again) == ["run", "run"] and scaled_x(again) == [2.0, 10.0]
    bad = invoke("run", project(tmp_path / "q", "inputs: content\n"))
    assert bad.exit_code == 2 and "'inputs' must be one of stat, hash, got 'content'" in bad.output


@pytest.mark.usefixtures("chdir_project")
def test_clear_keep_refuses_when_the_configs_inputs_are_missing(invoke, tmp_path):
    cfg = project(tmp_path / "p")
    run_json(invoke, cfg)
    cache = tmp_path / "p" / "datasets" / "cache"
    entries = sorted(p.name for p in (cache / "objects").glob("*/*"))
    (tmp_path / "p" / "data.csv").rename(tmp_path / "data.csv.moved")
    cleared = invoke("cache", "clear", "--keep", cfg, "--yes")
    assert cleared.exit_code == 1, cleared.output
    assert "cannot tell which entries it uses, because stage 'data' cannot read its inputs" in cleared.output
    assert "nothing removed" in cleared.output and "Traceback" not in cleared.output
    assert sorted(p.name for p in (cache / "objects").glob("*/*")) == entries
    (tmp_path / "data.csv.moved").rename(tmp_path / "p" / "data.csv")
    cleared = invoke("cache", "clear", "--keep", cfg, "--yes")
    assert cleared.exit_code == 0 and "nothing to remove" in cleared.output, cleared.output


@pytest.fixture
def chdir_project(tmp_path, monkeypatch):
    """A stage's own path parameters resolve against the working directory: the project's."""
    (tmp_path / "p").mkdir()
    monkeypatch.chdir(tmp_path / "p")
