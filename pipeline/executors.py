"""Where per-item work runs: in this process, or in a pool of worker processes.

An executor has ``map(fn, items, on_done=None) -> list`` (results in item
order; ``on_done`` is called once per finished item, for progress) and
``close()``, and optionally ``prepare(cache_root)`` (a start-up check the
runner calls before any stage runs) and ``submit(fn, arg) -> Future`` (one
call in a worker: the runner then runs whole stages there when several run
at once, ``pipeline/scheduler.py``). Plugins add executors through the
``pipe_register_executors`` hook; the built-ins are registered the same way:
``serial``, ``process`` (a local process pool) and ``dask``
(``pipeline.dask_executor``, imported only when chosen).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_EXCEPTION, Future, ProcessPoolExecutor, wait
from typing import Any

from pipeline import hookimpl
from pipeline.errors import ConfigError


class SerialExecutor:
    """Runs every item in the calling process, in order."""

    jobs = 1

    def map(self, fn: Callable, items: Sequence, on_done: Callable[[], None] | None = None) -> list:
        out = []
        for item in items:
            out.append(fn(item))
            if on_done:
                on_done()
        return out

    def close(self) -> None:
        pass


class ProcessExecutor:
    """A process pool of ``forkserver`` workers.

    Not ``fork``: forking a process whose polars (or OpenBLAS) thread pool is
    running can deadlock the child. Workers are forked from a clean server
    process instead, and import what they need: stage functions by module
    name, and plugins loaded from a file path again by path (their module
    names are stable), so pickled references to their functions resolve.
    Items are submitted individually and gathered in order; the first
    failure cancels what has not started and is re-raised in the caller.
    Each worker keeps BLAS at one thread and exits when the driver dies
    (``pipeline/workers.py``).
    """

    def __init__(self, jobs: int):
        self.jobs = max(1, jobs)
        self._pool: ProcessPoolExecutor | None = None

    def _get_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            from pipeline.plugins import PATH_PLUGINS
            from pipeline.workers import init_worker

            self._pool = ProcessPoolExecutor(
                max_workers=self.jobs,
                mp_context=multiprocessing.get_context("forkserver"),
                initializer=init_worker,  # one BLAS thread, exit with the driver, the run's path plugins
                initargs=(os.getpid(), dict(PATH_PLUGINS)),
            )
        return self._pool

    def submit(self, fn: Callable, arg: Any) -> Future:
        """``fn(arg)`` in a worker: a whole stage that runs beside others (``pipeline/scheduler.py``)."""
        return self._get_pool().submit(fn, arg)

    def map(self, fn: Callable, items: Sequence, on_done: Callable[[], None] | None = None) -> list:
        items = list(items)
        if len(items) <= 1 or self.jobs == 1:
            return SerialExecutor().map(fn, items, on_done)
        pool = self._get_pool()
        futures = [pool.submit(fn, item) for item in items]
        if on_done:
            for fut in futures:
                fut.add_done_callback(lambda _f: on_done())
        done, pending = wait(futures, return_when=FIRST_EXCEPTION)
        for fut in futures:
            if fut.done() and fut.exception() is not None:
                for other in pending:
                    other.cancel()
                raise fut.exception()
        return [f.result() for f in futures]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def default_jobs() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask, e.g. a container's share), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS, Windows
        return max(1, os.cpu_count() or 1)


def cap_jobs(jobs: int) -> tuple[int, str | None]:
    """``--jobs N`` as a worker count: at most the usable CPUs (but 2 allowed on one CPU, so that
    ``--jobs 2`` still means a process pool), and a note saying so when it cuts.

    More worker processes than CPUs only add start-up time and memory (each imports numpy and
    polars; ``--jobs 1000`` started a thousand). The count per stage is bounded by its items too:
    the process pool starts a worker only for an item no idle worker can take.
    """
    jobs = max(1, jobs)
    cpus = usable_cpus()
    most = max(cpus, 2)
    if jobs <= most:
        return jobs, None
    return most, (f"--jobs {jobs} is more than the {cpus} CPU(s) this process may use: running at most {most} "
                  "workers at once")


def _no_options(kind: str, options: dict[str, Any]) -> None:
    if options:
        raise ConfigError(f"executor {kind!r} takes no options, got {', '.join(sorted(options))}")


def serial_executor(jobs: int, **options: Any) -> SerialExecutor:
    _no_options("serial", options)
    return SerialExecutor()


def process_executor(jobs: int, **options: Any) -> ProcessExecutor | SerialExecutor:
    _no_options("process", options)
    return ProcessExecutor(jobs) if jobs > 1 else SerialExecutor()


def dask_executor(jobs: int, scheduler: str | None = None, **options: Any):
    """A ``DaskExecutor``: ``jobs`` local workers, or the cluster behind ``scheduler``."""
    try:
        from pipeline.dask_executor import DaskExecutor
    except ImportError as exc:
        raise ConfigError("the dask executor needs dask and distributed: "
                          "pip install 'narmax-pipe[dask]'") from exc
    return DaskExecutor(jobs, scheduler=scheduler, **options)


@hookimpl
def pipe_register_executors(register: Any) -> None:
    register("serial", serial_executor)
    register("process", process_executor)
    register("dask", dask_executor)
