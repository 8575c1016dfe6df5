"""What a stage type is: a name, typed parameters, declared inputs and outputs, a function.

A stage function is pure::

    def run(inputs: dict[str, Table | list[Table]], params: MyParams, ctx: StageContext)
        -> dict[str, Table | polars.DataFrame] | Table | polars.DataFrame

It reads only its inputs and parameters, does no cache I/O and keeps no
global state. ``ctx`` gives it the few services the engine owns: a parallel
``map`` over items (files, episodes) run on the configured executor, a
directory for files it produces, progress, and a place to report metrics and
warnings that end up in the run summary.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

from pydantic import BaseModel, ConfigDict

T = TypeVar("T")
R = TypeVar("R")


class Params(BaseModel):
    """Base of every stage's parameter schema.

    Subclass it with annotated fields (``pydantic.Field(description=...)``
    documents a field in ``pipe stages``). Unknown keys are rejected, values
    are validated before anything runs, and instances are immutable so that
    their canonical JSON is a stable part of the cache key.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)


class NoParams(Params):
    """For stages that take no parameters."""


@dataclass(frozen=True)
class Input:
    """A declared input of a stage type.

    ``many`` inputs take a list of upstream outputs and are handed to the
    function as a ``list[Table]``; ``optional`` inputs may be left unbound.
    ``lazy`` inputs are handed as a ``Table`` over a ``polars.LazyFrame``
    scanning the stored Parquet file (not read into memory): a stage slices
    it and reads each slice in a worker (``ctx.map_parts``).
    """

    name: str
    optional: bool = False
    many: bool = False
    doc: str = ""
    lazy: bool = False


@dataclass(frozen=True)
class StageSpec:
    """A registered stage type.

    ``version`` is bumped by the plugin author when the stage's output changes
    for the same inputs and parameters in a way the code hash would not catch
    (for example a change in a library the stage calls). The engine also
    hashes the source of the plugin package the function lives in.
    """

    name: str
    func: Callable[..., Any]
    params: type[Params] = NoParams
    inputs: tuple[Input | str, ...] = ()
    outputs: tuple[str, ...] = ("out",)
    version: str = "1"
    doc: str = ""
    plugin: str = ""  # filled in by the registry: the plugin that registered it
    code_modules: tuple[str, ...] = ()  # extra modules whose source goes into the cache key
    #: For stages that read outside data named by their params (files, folders, globs): returns a
    #: string that changes when that data changes (e.g. paths, sizes and mtimes). Evaluated when
    #: the run is planned and made part of the cache key, so new or edited files rerun the stage.
    fingerprint: Callable[[Any], str] | None = None
    #: For stages that are row-local in one input (per scan, per episode): a
    #: ``pipeline.parts.Partitioned`` lets the engine run the function slice by slice on the
    #: executor and store the output in parts, so no process holds the whole input or output.
    partition: Any = None

    @property
    def input_specs(self) -> tuple[Input, ...]:
        return tuple(i if isinstance(i, Input) else Input(i) for i in self.inputs)

    @property
    def summary(self) -> str:
        text = self.doc or (self.func.__doc__ or "")
        return text.strip().splitlines()[0] if text.strip() else ""


class StageContext(Protocol):
    """Services the engine gives a running stage. Plugins use only these."""

    stage_id: str
    files_dir: Path  # write produced files here; list their paths in a Table ``files`` column
    scratch_dir: Path  # temporary space (e.g. Parquet parts behind a LazyFrame), removed after the stage

    def map(self, fn: Callable[[T], R], items: Sequence[T], desc: str = "") -> list[R]:
        """Apply ``fn`` to every item on the run's executor, results in item order.

        ``fn`` must be a module-level function (it may run in another process).
        """
        ...

    def map_parts(self, fn: Callable[[T, str], R], items: Sequence[T], desc: str = "") -> Any:
        """Like ``map``, for items that write rows: ``fn(item, part_path)`` writes one Parquet file
        at ``part_path`` (or none, for no rows) and returns small metadata. Returns a
        ``pipeline.parts.Parts``; return ``Table(parts.scan(), meta)`` and the engine streams the
        parts into the cache, never holding them all in memory.
        """
        ...

    def progress(self, items: Iterable[T], total: int | None = None, desc: str = "") -> Iterable[T]:
        """Wrap a loop done in this process to show progress."""
        ...

    def metric(self, name: str, value: Any) -> None:
        """Report a number (or small JSON value) in the run summary."""
        ...

    def warn(self, message: str) -> None:
        """Report something the user must know (skipped files, dropped rows)."""
        ...


@dataclass
class SimpleContext:
    """A serial, in-process context: what tests and library users get outside a run."""

    stage_id: str = "stage"
    files_dir: Path = field(default_factory=lambda: Path("."))
    scratch_dir: Path = field(default_factory=lambda: Path("."))
    metrics: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def map(self, fn, items, desc: str = ""):
        return [fn(item) for item in items]

    def map_parts(self, fn, items, desc: str = ""):
        from pipeline.parts import map_parts

        return map_parts(self, fn, items, desc)

    def progress(self, items, total=None, desc: str = ""):
        return items

    def metric(self, name: str, value: Any) -> None:
        self.metrics[name] = value

    def warn(self, message: str) -> None:
        self.warnings.append(message)
