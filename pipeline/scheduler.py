"""Which stage runs when, and where: the DAG on ``jobs`` slots, stages side by side on every core.

A stage starts once every stage it reads from has finished, in the
pipeline's order among those ready, and at most ``jobs`` stages run at once.
Where a stage that missed the cache runs is chosen when it starts, so that
the run never asks for more than ``jobs`` cores (nested parallelism):

- **one stage at a time in the driver**: the first to start while none runs
  there. Its ``ctx.map`` items spread over the pool workers the other stages
  leave free, so a big stage (23 simulated episodes) uses every core that
  would otherwise idle, and alone it uses all of them;
- **the others in worker processes** of that same pool (at most ``jobs - 1``
  beside the driver's), each with its ``ctx.map`` serial there, so two stages
  of Python and numpy use two cores, not one core and the GIL (their driver
  threads only wait). A stage whose job does not pickle (a function defined
  inside a test) runs in a driver thread instead.

So the busy processes are the driver's stage (or its items, in free workers)
plus at most ``jobs - 1`` workers running stages: never more than ``jobs``.

BLAS stays at one thread in the driver and in every worker
(``pipeline/workers.py``), so ``jobs`` processes never become ``jobs x cores``
threads. With ``jobs == 1`` the stages run one after another in the calling
thread, exactly as a serial run always did.

What ran where does not change a byte: every stage is a deterministic function
of its inputs and params, and ``ctx.map`` gives results in item order however
the items ran (``tests/pipeline/test_same_bytes_anywhere.py`` compares a
parallel run's entries with a serial run's). Results are collected per stage
and reported in plan order, so history and summary do not depend on timing.

A stage that fails stops new starts; stages already running finish (their
entries are complete: each is committed with one rename, or not at all), and
the first failure in plan order is the run's error.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import Any

Result = dict[str, Any]


def run_dag(order: Sequence[str], upstream: Mapping[str, Sequence[str]], computes: set[str], jobs: int,
            stage: Callable[[str, bool], Result], failed: Callable[[str, BaseException], Result],
            ) -> tuple[dict[str, Result], BaseException | None]:
    """Run every stage of ``order`` once its ``upstream`` stages are done; results and the first failure.

    ``stage(sid, in_worker)`` runs one stage; ``in_worker`` tells a stage of ``computes`` (the
    cache misses) to run in a worker process, because another one holds the driver.
    ``failed(sid, exc)`` gives the result recorded for a stage that raised.
    """
    results: dict[str, Result] = {}
    errors: dict[str, BaseException] = {}
    pending = list(order)
    done: set[str] = set()
    if jobs <= 1:
        for sid in order:
            try:
                results[sid] = stage(sid, False)
            except BaseException as exc:  # noqa: BLE001 - recorded, then returned to the caller
                results[sid] = failed(sid, exc)
                return results, exc
        return results, None
    running: dict[Future, str] = {}
    in_driver: str | None = None  # the computing stage that runs in the driver, its items on the pool
    with ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="narmax-pipe-stage") as threads:
        while pending or running:
            if not errors:
                ready = [s for s in pending if all(u in done for u in upstream[s])]
                for sid in ready[: jobs - len(running)]:
                    here = in_driver is None and sid in computes
                    in_driver = sid if here else in_driver
                    pending.remove(sid)
                    running[threads.submit(stage, sid, sid in computes and not here)] = sid
            elif not running:
                break
            if not running:
                break  # nothing ready and nothing running: the graph cannot progress (not a DAG)
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in sorted(finished, key=lambda f: order.index(running[f])):
                sid = running.pop(fut)
                in_driver = None if sid == in_driver else in_driver
                exc = fut.exception()
                if exc is None:
                    results[sid] = fut.result()
                    done.add(sid)
                else:
                    errors[sid] = exc
                    results[sid] = failed(sid, exc)
    first = next((errors[s] for s in order if s in errors), None)
    return results, first
