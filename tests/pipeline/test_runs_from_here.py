"""Cache and history found from where the user stands (issue 31 item 3).

A config in a folder with no project root above it keeps its cache beside it (``configs/datasets/``);
the hint ``pipe run`` prints, a bare ``pipe runs`` and ``pipe runs show`` must still find that history
from the folder ``pipe run`` was called in.
"""

from __future__ import annotations

import json
import re

import pytest
from typer.testing import CliRunner

from pipeline import cli

CONFIG = """name: here
stages:
  - {id: nums, uses: toy.numbers, with: {n: 3}}
"""
RUN_ID = re.compile(r"\b\d{8}-\d{6}-[0-9a-f]{4}\b")


@pytest.fixture
def rootless(pm, monkeypatch, tmp_path):
    """A folder that is no project (no marker at or above it) with configs/here.yaml; the cwd is that folder."""
    work = tmp_path / "work"
    (work / "configs").mkdir(parents=True)
    (work / "configs" / "here.yaml").write_text(CONFIG)
    monkeypatch.chdir(work)
    monkeypatch.delenv("PIPE_CACHE", raising=False)
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    return work


def invoke(*args):
    return CliRunner().invoke(cli.app, [str(a) for a in args])


def test_the_printed_hint_works_from_where_pipe_run_was_called(rootless):
    ran = invoke("run", "configs/here.yaml")
    assert ran.exit_code == 0, ran.output
    assert (rootless / "configs" / "datasets" / "cache" / "history.sqlite").is_file()
    assert "note: no project root" in ran.stdout and "configs/datasets/cache" in ran.stdout
    hint = re.search(r"\((pipe runs show [^)]*)\)", ran.stdout).group(1)
    assert hint.endswith("--cache configs/datasets/cache")
    shown = invoke(*hint.split()[1:])
    assert shown.exit_code == 0, shown.output
    (rid,) = set(RUN_ID.findall(ran.stdout))
    assert f"run {rid}" in shown.stdout


def test_bare_pipe_runs_finds_the_history_of_configs_run_from_here(rootless):
    rid = json.loads(invoke("run", "configs/here.yaml", "--json").stdout)["run_id"]
    listed = invoke("runs")
    assert listed.exit_code == 0, listed.output
    assert rid in listed.stdout and "configs/datasets/cache" in listed.stdout
    assert [r["id"] for r in json.loads(invoke("runs", "--json").stdout)] == [rid]
    assert invoke("runs", "show", rid).exit_code == 0  # no --cache needed from here
    assert invoke("runs", "diff", rid, rid).exit_code == 0


def test_bare_pipe_runs_says_where_to_look_when_nothing_was_run_from_here(rootless, tmp_path, monkeypatch):
    assert invoke("run", "configs/here.yaml").exit_code == 0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    listed = invoke("runs")
    assert listed.exit_code == 0
    assert "no run history in" in listed.stdout and "pipe runs CONFIG" in listed.stdout
    assert str(elsewhere / "datasets" / "cache") in listed.stdout


def test_a_project_root_keeps_the_plain_hint(rootless):
    (rootless / "pipe.toml").touch()
    ran = invoke("run", "configs/here.yaml")
    assert ran.exit_code == 0, ran.output
    assert "note: no project root" not in ran.stdout
    assert (rootless / "datasets" / "cache" / "history.sqlite").is_file()
    assert re.search(r"\(pipe runs show \S+\)", ran.stdout)
