"""The Dask executor on a LocalCluster: the same bytes as a serial run, killed workers, blind workers."""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline import hookimpl
from pipeline.config import load_pipeline
from pipeline.errors import ConfigError
from pipeline.plugins import PluginManager
from pipeline.runner import Runner

pytest.importorskip("distributed")

from pipeline.dask_executor import DaskExecutor, ExecutorError  # noqa: E402
from tests.robustness.helpers import REAL_PIPELINE  # noqa: E402

pytestmark = pytest.mark.slow  # the fast subset: pytest -m "not slow"

REAL = REAL_PIPELINE.replace("name: robust", "name: dask")  # the robustness suite's real chain


@pytest.fixture(scope="module")
def cluster():
    """One LocalCluster of two worker processes for the whole module (start-up costs seconds)."""
    ex = DaskExecutor(2)
    ex.client  # noqa: B018 - start it now
    yield ex
    ex.close()


class Shared:
    """The module's cluster behind the executor interface; ``close`` leaves it running.

    ``kill_after``: SIGKILL one worker process once that many items of a map have finished.
    """

    def __init__(self, ex: DaskExecutor, kill_after: int | None = None):
        self.ex, self.kill_after, self.killed = ex, kill_after, []

    def prepare(self, cache_root: Path) -> None:
        self.ex.prepare(cache_root)

    def map(self, fn, items, on_done=None):
        items = list(items)
        if self.kill_after is None or self.killed or len(items) <= self.kill_after:
            return self.ex.map(fn, items, on_done)
        finished = []

        def done() -> None:
            finished.append(1)
            if len(finished) == self.kill_after and not self.killed:
                pid = next(iter(self.ex.client.run(os.getpid).values()))
                os.kill(pid, signal.SIGKILL)
                self.killed.append(pid)
            if on_done:
                on_done()

        return self.ex.map(fn, items, done)

    def close(self) -> None:
        pass


def manager(executor: Shared) -> PluginManager:
    pm = PluginManager(load_defaults=False, load_entry_points=False)

    class TestExecutors:
        @hookimpl
        def pipe_register_executors(self, register):
            register("test-dask", lambda jobs, **_: executor)

    pm.register(TestExecutors(), name="test-executors")
    return pm


def digests(cache: Path) -> dict[str, str]:
    """Digest of every stored table, by entry and output name."""
    return {str(p.relative_to(cache)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((cache / "objects").rglob("*.parquet"))}


def run_real(folder: Path, pm: PluginManager, **kw) -> dict[str, str]:
    """Run the real pipeline in a fresh cache in ``folder``; the digests of what it stored."""
    shutil.rmtree(folder / "datasets", ignore_errors=True)
    summary = Runner(load_pipeline(folder / "pipe.yaml", pm), pm, **kw).run()
    assert summary["ok"]
    return digests(folder / "datasets" / "cache")


@pytest.fixture
def project(tmp_path) -> Path:
    (tmp_path / "pyproject.toml").touch()
    (tmp_path / "pipe.yaml").write_text(REAL)
    return tmp_path


def test_dask_run_stores_the_bytes_of_a_serial_run(project, cluster):
    serial = run_real(project, manager(Shared(cluster)), jobs=1)
    on_dask = run_real(project, manager(Shared(cluster)), jobs=2, executor="test-dask")
    assert any(k.endswith("model.parquet") for k in serial) and on_dask == serial


def test_worker_killed_mid_map_is_replaced_and_outputs_are_identical(project, cluster):
    serial = run_real(project, manager(Shared(cluster)), jobs=1)
    killer = Shared(cluster, kill_after=1)  # the first map of 6 episodes loses a worker after one
    assert run_real(project, manager(killer), jobs=2, executor="test-dask") == serial
    assert killer.killed
    cluster.client.wait_for_workers(2, timeout=30)  # the nanny started a replacement


def test_workers_that_cannot_see_the_cache_are_named(tmp_path, cluster, monkeypatch):
    cluster.prepare(tmp_path / "cache")  # the local workers see it
    real_run = cluster.client.run

    def one_blind(fn, *args):  # a second machine without the shared mount reads nothing
        seen = real_run(fn, *args)
        return {**seen, "tcp://10.0.0.9:4000": fn("/nonexistent/probe", "token")}

    monkeypatch.setattr(cluster.client, "run", one_blind)
    with pytest.raises(ExecutorError, match=r"tcp://10\.0\.0\.9:4000 cannot see the cache folder"):
        cluster.prepare(tmp_path / "cache")


def test_config_executor_and_cli_flags(project, monkeypatch):
    pm = PluginManager(load_defaults=False, load_entry_points=False)
    text = REAL.replace("stages:", "executor: {kind: dask, scheduler: tcp://127.0.0.1:1}\nstages:")
    (project / "pipe.yaml").write_text(text)
    pipeline = load_pipeline(project / "pipe.yaml", pm)
    assert pipeline.executor == {"kind": "dask", "scheduler": "tcp://127.0.0.1:1"}
    runner = Runner(pipeline, pm, jobs=2)
    assert (runner.executor_name, runner.executor_options) == ("dask", {"scheduler": "tcp://127.0.0.1:1"})
    assert Runner(pipeline, pm, executor="process").executor_options == {}  # the CLI wins
    with pytest.raises(ConfigError, match="executor 'serial' takes no options, got workers"):
        pm.executors()["serial"](1, workers=3)


def test_a_warm_rerun_with_the_dask_executor_imports_no_dask(tmp_path):
    toy = Path(__file__).with_name("toy_plugin.py")
    (tmp_path / "pyproject.toml").touch()
    cfg = tmp_path / "pipe.yaml"
    cfg.write_text(f"name: warm\nplugins: [{toy}]\nexecutor: {{kind: dask}}\n"
                   "stages:\n  - {id: nums, uses: toy.numbers, with: {n: 4}}\n")
    pm = PluginManager(load_defaults=False, load_entry_points=False)
    Runner(load_pipeline(cfg, pm), pm, executor="serial").run()
    script = ("import sys; from pipeline.plugins import PluginManager; from pipeline.config import "
              "load_pipeline; from pipeline.runner import Runner; "
              "pm = PluginManager(load_defaults=False, load_entry_points=False); "
              f"s = Runner(load_pipeline({str(cfg)!r}, pm), pm, jobs=2).run(); "
              "print(s['stages'][0]['status'], 'distributed' in sys.modules, 'dask' in sys.modules)")
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=root,
                         env={**os.environ, "PYTHONPATH": str(root)}, check=True).stdout
    assert out.split() == ["hit", "False", "False"]


def test_map_keeps_item_order_beyond_its_window_and_reraises_the_items_error(cluster):
    import math

    done = []
    assert cluster.map(math.sqrt, [float(i * i) for i in range(150)], lambda: done.append(1)) == \
        [float(i) for i in range(150)]
    assert len(done) == 150
    with pytest.raises(ValueError, match="math domain error"):
        cluster.map(math.sqrt, [1.0, -1.0, 4.0])


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path):
    ex = DaskExecutor(1, scheduler="tcp://127.0.0.1:1", connect_timeout="1s")
    with pytest.raises(ExecutorError, match=r"cannot reach the Dask scheduler tcp://127\.0\.0\.1:1"):
        ex.prepare(tmp_path / "cache")
    assert not (tmp_path / "cache").exists()  # nothing written for a cluster we cannot reach
    ex.close()
