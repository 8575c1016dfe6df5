"""Running one stage that missed the cache: inputs loaded, the function called, the entry committed.

The same code runs a stage in the driver (a thread of ``pipe run``, its
``ctx.map`` on the run's executor) and in a worker process of the run's pool
(:func:`run_in_worker`: its ``ctx.map`` serial in that worker), so where a stage
ran never changes what it stores. A :class:`StageJob` is everything either
needs, and it pickles: the function by reference, the params, the keys and
paths of its inputs in the cache, the staging folder, the manifest's fields.
A worker reads its inputs from the cache itself and commits the entry itself
(write, seal, rename), so no table travels between processes; the driver holds
the key's lock meanwhile.

Errors of the stage itself (its function, or outputs of the wrong shape) come
back as a :class:`StageFailure` carrying the exception and its traceback text,
for the driver to report through the ``pipe_on_stage_error`` hook; failures
while committing (a file column naming a file the stage did not write) raise.
Either way the staging folder is removed, so the cache never holds a partial
entry.
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.parts import Parts, map_parts


@dataclass
class RunContext:
    """The ``StageContext`` a stage gets during a run."""

    stage_id: str
    files_dir: Path
    scratch_dir: Path
    executor: Any
    progress_ui: Any  # pipeline.progress.Progress (or NoProgress in a worker)
    metrics: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def map(self, fn: Callable, items: Sequence, desc: str = "") -> list:
        items = list(items)
        with self.progress_ui.task(desc or f"{self.stage_id}", total=len(items)) as advance:
            return self.executor.map(fn, items, on_done=advance)

    def map_parts(self, fn: Callable, items: Sequence, desc: str = "") -> Parts:
        return map_parts(self, fn, items, desc)

    def progress(self, items: Iterable, total: int | None = None, desc: str = "") -> Iterable:
        if total is None and hasattr(items, "__len__"):
            total = len(items)  # type: ignore[arg-type]
        with self.progress_ui.task(desc or self.stage_id, total=total) as advance:
            for item in items:
                yield item
                advance()

    def metric(self, name: str, value: Any) -> None:
        self.metrics[name] = value

    def warn(self, message: str) -> None:
        self.warnings.append(str(message))


@dataclass(frozen=True)
class InputRef:
    """One bound input as a worker finds it: ``stage.output`` stored under ``key``."""

    ref: str  # "stage.output", the Table's source
    stage: str
    output: str
    key: str
    lazy: bool
    verify: bool  # False for entries already verified or written during this run
    variant: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class StageNodeView:
    """What :func:`pipeline.slices.run_partitioned` reads of a node: id, type, spec, params."""

    id: str
    type: str
    spec: Any
    params: Any


@dataclass(frozen=True)
class StageJob:
    """A stage to run and commit: picklable, so a worker process can do all of it."""

    node: StageNodeView
    inputs: dict[str, InputRef | list[InputRef]]
    cache_root: Path
    key: str
    manifest: dict[str, Any]  # every field but metrics, warnings and seconds
    replace: bool  # a forced rerun: swap out an existing entry


@dataclass
class StageFailure:
    """The stage's own exception and where it was raised (its traceback text)."""

    error: BaseException
    traceback: str


def normalise_outputs(node: Any, returned: Any) -> dict[str, Any]:
    """The stage's return value as ``{output: Table}`` in declared order; a wrong shape is a TypeError."""
    from pipeline.table import as_table

    declared = node.spec.outputs
    if not isinstance(returned, dict):
        if len(declared) != 1:
            raise TypeError(f"{node.type} declares outputs {declared} and must return a dict of them")
        returned = {declared[0]: returned}
    missing = [n for n in declared if n not in returned]
    extra = [n for n in returned if n not in declared]
    if missing or extra:
        raise TypeError(f"{node.type} returned outputs {sorted(returned)}, declared {list(declared)}")
    return {name: as_table(returned[name]) for name in declared}


def execute(job: StageJob, cache: Any, load: Callable[[InputRef], Any], executor: Any,
            progress: Any) -> StageFailure | None:
    """Run ``job`` here and commit its entry; the stage's own failure is returned, not raised."""
    from pipeline.lazy_parts import as_parts
    from pipeline.slices import run_partitioned

    inputs = {name: [load(r) for r in bound] if isinstance(bound, list) else load(bound)
              for name, bound in job.inputs.items()}
    staging = cache.begin(job.key)
    node = job.node
    ctx = RunContext(node.id, staging.files_dir.resolve(), staging.scratch_dir.resolve(), executor, progress)
    t0 = time.perf_counter()
    try:
        try:
            if node.spec.partition is not None:
                returned = run_partitioned(node, inputs, ctx)
            else:
                returned = node.spec.func(inputs, node.params, ctx)
            outputs = {name: as_parts(table, ctx.scratch_dir / "lazy-parts" / name, ctx, f"{node.id} {name} parts")
                       for name, table in normalise_outputs(node, returned).items()}
        except Exception as exc:  # noqa: BLE001 - the stage's failure, reported by the driver
            cache.abort(staging)
            return StageFailure(exc, traceback.format_exc())
        manifest = {**job.manifest, "metrics": ctx.metrics, "warnings": ctx.warnings,
                    "seconds": round(time.perf_counter() - t0, 3)}
        cache.commit(staging, outputs, manifest, replace=job.replace)
    except BaseException:
        cache.abort(staging)
        raise
    return None


class NoProgress:
    """The progress interface doing nothing (a worker has no terminal to draw on)."""

    def task(self, description: str, total: int | None):
        import contextlib

        return contextlib.nullcontext(lambda: None)


def load_from_cache(cache: Any, ref: InputRef) -> Any:
    """An input read straight from the cache (a worker's loader): a lazy scan or the whole table."""
    table = cache.scan(ref.key, ref.output, verify=ref.verify) if ref.lazy else \
        cache.load(ref.key, ref.output, verify=ref.verify)
    return dataclasses.replace(table, source=ref.ref, **({} if ref.lazy else {"variant": dict(ref.variant)}))


def run_in_worker(job: StageJob) -> StageFailure | None:
    """A worker process's whole share of a stage: load, run (``ctx.map`` serial here), commit."""
    from pipeline.cache import Cache
    from pipeline.executors import SerialExecutor

    cache = Cache(job.cache_root)
    return execute(job, cache, lambda ref: load_from_cache(cache, ref), SerialExecutor(), NoProgress())
