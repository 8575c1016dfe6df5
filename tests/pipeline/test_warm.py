"""A warm rerun replayed from the last run's record: the same summary, and the full path whenever anything changed."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline import codehash, warm
from pipeline.config import load_pipeline
from pipeline.plugins import PluginManager
from pipeline.runner import Runner

PLUGIN = '''"""A plugin written by the test: a stage reading a file its params name, one counting rows."""
from pathlib import Path

import polars as pl
from pydantic import Field

from pipeline import Params, StageSpec, hookimpl


class ReadParams(Params):
    path: str = Field(..., description="A text file.")


def fingerprint(params):
    st = Path(params.path).stat()
    return f"{st.st_size}:{st.st_mtime_ns}"


def watch(params):
    return [params.path]


def read(inputs, params, ctx):
    """Lines of a file."""
    return pl.DataFrame({"line": Path(params.path).read_text().splitlines()})


def count(inputs, params, ctx):
    """How many rows."""
    return pl.DataFrame({"n": [inputs["data"].df.height]})


@hookimpl
def pipe_register_stages(register):
    register(StageSpec("mine.read", read, ReadParams, fingerprint=fingerprint, watch=WATCH))
    register(StageSpec("mine.count", count, inputs=("data",)))
'''

CONFIG = """name: warm
plugins: [./mine.py]
stages:
  - {{id: lines, uses: mine.read, with: {{path: {data}}}}}
  - {{id: count, uses: mine.count, inputs: [lines]}}
"""


@pytest.fixture
def project(tmp_path) -> Path:
    (tmp_path / "pyproject.toml").touch()
    (tmp_path / "mine.py").write_text(PLUGIN.replace("WATCH", "watch"))
    (tmp_path / "data.txt").write_text("a\nb\nc\n")
    (tmp_path / "pipe.yaml").write_text(CONFIG.format(data=tmp_path / "data.txt"))
    return tmp_path


def full(project: Path) -> dict:
    codehash.clear_caches()  # sources edited by the test are read again, as a new process would
    pm = PluginManager(load_defaults=False, load_entry_points=False)
    return Runner(load_pipeline(project / "pipe.yaml", pm), pm).run()


def same(a: dict, b: dict) -> bool:
    """Two summaries equal but for run ids and timings."""
    def strip(d):
        d = {k: v for k, v in d.items() if k not in ("run_id", "seconds", "peak_rss_mb", "jobs")}
        d["stages"] = [{k: v for k, v in s.items() if k != "seconds"} for s in d["stages"]]
        return d
    return strip(a) == strip(b)


def statuses(summary: dict) -> dict[str, str]:
    return {s["id"]: s["status"] for s in summary["stages"]}


def test_an_unchanged_rerun_is_replayed_with_the_full_paths_summary(project):
    first = full(project)
    assert statuses(first) == {"lines": "run", "count": "run"}
    replayed = warm.replay(project / "pipe.yaml")
    assert replayed is not None and replayed["run_id"] != first["run_id"]
    assert same(replayed, full(project))  # the full path, all hits, gives the same summary
    assert statuses(replayed) == {"lines": "hit", "count": "hit"}
    runs = subprocess.run([sys.executable, "-m", "pipeline", "runs", "--cache", str(project / "datasets/cache")],
                          capture_output=True, text=True, cwd=project, env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert runs.stdout.count("warm") >= 3  # the replay is in the history like any run


def test_a_changed_plugin_file_takes_the_full_path(project):
    full(project)
    (project / "mine.py").write_text(PLUGIN.replace("WATCH", "watch").replace('"""How many rows."""',
                                                                               '"""How many rows (edited)."""'))
    assert warm.replay(project / "pipe.yaml") is None
    assert statuses(full(project)) == {"lines": "hit", "count": "run"}


def test_a_changed_config_takes_the_full_path(project):
    full(project)
    config = project / "pipe.yaml"
    config.write_text(config.read_text().replace("name: warm", "name: warm\ndescription: edited"))
    assert warm.replay(config) is None
    assert warm.replay(config, overrides=["count.nothing=1"]) is None  # other overrides: no record


def test_a_changed_input_file_takes_the_full_path(project):
    full(project)
    (project / "data.txt").write_text("a\nb\nc\nd\n")
    assert warm.replay(project / "pipe.yaml") is None
    summary = full(project)
    assert statuses(summary) == {"lines": "run", "count": "run"}
    assert summary["stages"][0]["outputs"]["out"]["rows"] == 4


def test_a_damaged_entry_takes_the_full_path_which_rebuilds_it(project):
    first = full(project)
    stored = Path(first["stages"][1]["outputs"]["out"]["path"])
    data = bytearray(stored.read_bytes())
    data[len(data) // 2] ^= 0xFF
    stored.write_bytes(bytes(data))
    assert warm.replay(project / "pipe.yaml") is None
    summary = full(project)
    assert statuses(summary) == {"lines": "hit", "count": "run"}
    assert "is damaged" in summary["stages"][1]["warnings"][0]
    assert warm.replay(project / "pipe.yaml") is not None  # recorded again after the rebuild


def test_a_fingerprint_without_watch_is_never_replayed(project):
    (project / "mine.py").write_text(PLUGIN.replace("WATCH", "None"))
    full(project)
    assert warm.replay(project / "pipe.yaml") is None


@pytest.mark.slow  # two pipe processes
def test_the_replay_imports_no_plugin_and_no_polars(project):
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    cmd = [sys.executable, "-m", "pipeline", "run", "pipe.yaml"]
    assert subprocess.run(cmd, cwd=project, env=env, capture_output=True).returncode == 0
    second = subprocess.run([sys.executable, "-X", "importtime", *cmd[1:]], cwd=project, env=env,
                            capture_output=True, text=True)
    assert second.returncode == 0, second.stderr
    imported = {line.rsplit("|", 1)[-1].strip() for line in second.stderr.splitlines() if "|" in line}
    assert "pipeline.warm" in imported
    assert not imported & {"polars", "numpy", "pyarrow", "pipeline.runner", "pipeline.config", "pipeline.plugins"}
    assert "cached" in second.stdout and "done in" in second.stdout


def test_a_config_that_is_not_a_regular_file_is_left_to_the_full_path(tmp_path):
    fifo = tmp_path / "p.fifo"
    os.mkfifo(fifo)
    assert warm.replay(fifo) is None and warm.replay(Path("/dev/zero")) is None  # never read without bound
