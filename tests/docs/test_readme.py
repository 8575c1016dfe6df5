"""The README's tutorial and commands are true: its plugin code runs, its config runs."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import polars as pl
import pytest

from pipeline.config import load_pipeline
from pipeline.plugins import PluginManager
from pipeline.runner import Runner

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()


def block_after(marker: str) -> str:
    match = re.search(re.escape(marker) + r"\s*```\w*\n(.*?)```", README, re.S)
    assert match, f"README has no code block after {marker!r}"
    return match.group(1)


def test_tutorial_files_are_the_readme_blocks():
    assert block_after("<!-- tutorial: smooth_plugin.py -->") == (ROOT / "docs/tutorial/smooth_plugin.py").read_text()
    assert block_after("<!-- tutorial: smoothed.yaml -->") == (ROOT / "docs/tutorial/smoothed.yaml").read_text()


def test_tutorial_pipeline_runs(tmp_path):
    project = tmp_path / "project"
    project.mkdir()
    (project / "pyproject.toml").touch()
    for name in ("smooth_plugin.py", "smoothed.yaml"):
        shutil.copy(ROOT / "docs/tutorial" / name, project / name)
    pm = PluginManager(load_entry_points=False)
    pipeline = load_pipeline(project / "smoothed.yaml", pm)
    summary = Runner(pipeline, pm).run()
    assert [s["status"] for s in summary["stages"]] == ["run"] * 4
    runner = Runner(pipeline, pm)
    key = {p.stage_id: p.key for p in runner.plan()}["smooth_d"]
    df = runner.cache.load(key, "out").df
    assert "d_smooth" in df.columns
    first = df.filter(pl.col("episode") == df["episode"][0])
    d = first["d"][:4]
    assert d.null_count() == 0  # the robot sees the door from its start
    assert abs(first["d_smooth"][3] - d.mean()) < 1e-12
    assert first["d_smooth"][0] == d[0]


def test_readme_commands_match_ci():
    ci = (ROOT / ".ci" / "run").read_text()
    readme_install = re.search(r'^pip install -e "\.\[test\]"\npython -m pytest -q$', ci, re.M)
    assert readme_install, ".ci/run must run the README's install and test commands exactly"
    assert 'pip install -e ".[test]" && python -m pytest -q' in README and "`.[test,anchor]`" in README
    assert re.search(r'^pip install -q -e "\.\[test,anchor\]"$', ci, re.M)  # then the anchor tests
    assert "pipe run configs/door_simplified.yaml" in README


def test_stage_reference_is_current():
    from pipeline.docs import stages_markdown

    current = stages_markdown(list(PluginManager(load_entry_points=False).stages.values()))
    assert (ROOT / "docs" / "stages.md").read_text().strip() == current.strip(), (
        "docs/stages.md is stale: regenerate it with `pipe stages --markdown > docs/stages.md`")


@pytest.mark.slow
def test_readme_error_example_is_what_pipe_run_prints():
    """The README's error example is regenerated: `pipe run` on the committed broken config, from the root."""
    block = block_after("<!-- error example: docs/tutorial/broken.yaml -->")
    command, *expected = block.rstrip("\n").splitlines()
    assert command == "$ pipe run docs/tutorial/broken.yaml"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "80"}
    env.pop("PIPE_TRACE_HOOKS", None)
    done = subprocess.run([sys.executable, "-m", "pipeline", "run", "docs/tutorial/broken.yaml"], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.rstrip("\n").splitlines() == expected, (
        "the README's error example is stale; its output today:\n" + done.stderr)
