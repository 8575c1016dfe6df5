"""After a SIGKILL of a ``--jobs 2`` run, its workers, forkserver and resource tracker exit.

Before, a worker blocked on its task queue never saw the driver die, and the pool's
processes (about 265 MB) stayed alive for minutes (issue 26). The run here keeps both
workers busy, is killed once they exist, and every process it started must be gone soon
after (each worker checks for its driver every half second).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from tests.pipeline.test_crash_safety import make_project

pytestmark = pytest.mark.slow  # the fast subset: pytest -m "not slow"

psutil = pytest.importorskip("psutil")


def descendants(pid: int) -> list:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def running(p) -> bool:
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def describe(p) -> str:
    try:
        return " ".join(p.cmdline())
    except psutil.Error:
        return str(p.pid)


def test_workers_exit_when_the_driver_is_killed(tmp_path):
    cfg = make_project(tmp_path / "p")
    cfg.write_text(cfg.read_text().replace("{n: 12, sleep: 0.01}", "{n: 400, sleep: 0.1}"))
    env = {**os.environ, "PIPE_NO_BUILTINS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "run", str(cfg), "--jobs", "2"], cwd=cfg.parent,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while len(children := descendants(proc.pid)) < 4 and time.monotonic() < deadline:  # server, tracker, 2
            time.sleep(0.1)
        assert len(children) >= 4, children
        time.sleep(0.5)  # both workers busy with items
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    deadline = time.monotonic() + 15
    alive = children
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [p for p in alive if running(p)]
    names = [describe(p) for p in alive]
    for p in alive:  # do not leave them behind, whatever the result
        p.kill()
    assert names == []
