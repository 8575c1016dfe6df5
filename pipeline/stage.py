"""What a stage type is: a name, typed parameters, declared inputs and outputs, a function.

A stage function is pure::

    def run(inputs: dict[str, Table | list[Table]], params: MyParams, ctx: StageContext)
        -> dict[str, Table | polars.DataFrame] | Table | polars.DataFrame

It reads only its inputs and parameters, does no cache I/O and keeps no
global state. ``ctx`` (``pipeline.context``) gives it the few services the
engine owns: a parallel ``map`` over items (files, episodes) run on the
configured executor, a directory for files it produces, progress, and a place
to report metrics and warnings that end up in the run summary.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict

from pipeline.context import SimpleContext, StageContext  # noqa: F401 - re-exported: their old home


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
    Downstream of a swept stage (``matrix:``) a stage expands into one stage
    per variant; a ``gather`` input (many) instead receives every variant at
    once, for stages that compare them (``narmax.compare``). A config can ask
    any many input to gather by naming ``stage[*]``.
    """

    name: str
    optional: bool = False
    many: bool = False
    doc: str = ""
    lazy: bool = False
    gather: bool = False


@dataclass(frozen=True)
class StageSpec:
    """A registered stage type.

    ``version`` is bumped by the plugin author when the stage's output changes
    for the same inputs and parameters in a way the code hash would not catch
    (for example a change in a third-party library the stage calls). The
    engine also hashes the code the function can reach (``pipeline.codehash``:
    the definitions of its module it uses, and the modules they come from);
    ``code_modules`` adds modules it reaches in ways the source does not show.

    A spec checks itself when it is built (kedro's ``Node`` does the same), so
    a plugin author sees a mistake at import, not in the middle of a run: a
    dotted lower-case name (``plugin.stage``), a module-level function (it
    is pickled to worker processes and its module's source is hashed), a
    ``Params`` subclass, unique input and output names that are identifiers,
    and a docstring or ``doc`` for ``pipe stages``. ``requires`` names the
    plugins whose stage types (``narmax.*``) this one needs, typically because
    it reads their tables; a missing one is reported when stages are
    registered. ``pipeline.testing.check_stage`` runs the full contract.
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
    #: For stages with a ``fingerprint``: the files and folders it reads (``params -> paths``;
    #: folders count with everything under them). A warm rerun compares their sizes and times
    #: with the last run's before any plugin is imported (``pipeline/warm.py``); a pipeline with
    #: a fingerprint and no ``watch`` always takes the full path.
    watch: Callable[[Any], Iterable[str | Path]] | None = None
    #: The same stages: the files ``fingerprint`` describes, as paths. On request (``pipe run
    #: --rehash``, a config's ``inputs: hash``) the engine hashes their content, records it in the
    #: entry's manifest and reruns a cached stage whose files' content differs, for edits the
    #: fingerprint cannot see (``pipeline/inputs.py``). Not part of the cache key.
    input_files: Callable[[Any], Iterable[Any]] | None = None
    requires: tuple[str, ...] = ()
    #: For stages whose params name other stages' outputs (a report's tables): returns
    #: ``(reference, path inside the params)`` pairs, checked against the stage's inputs at config load.
    references: Callable[[Any], Iterable[tuple[str, tuple]]] | None = None

    #: For stages that are row-local in one input (per scan, per episode): a
    #: ``pipeline.parts.Partitioned`` lets the engine run the function slice by slice on the
    #: executor and store the output in parts, so no process holds the whole input or output.
    partition: Any = None

    def __post_init__(self) -> None:
        problems = spec_problems(self)
        if problems:
            raise TypeError(f"invalid StageSpec {self.name!r}: " + "; ".join(problems))

    @property
    def input_specs(self) -> tuple[Input, ...]:
        return tuple(i if isinstance(i, Input) else Input(i) for i in self.inputs)

    @property
    def summary(self) -> str:
        text = self.doc or (self.func.__doc__ or "")
        return text.strip().splitlines()[0] if text.strip() else ""


NAME_RE = re.compile(r"^[a-z][a-z0-9_]*(\.[a-z][a-z0-9_]*)+$")


def spec_problems(spec: StageSpec) -> list[str]:
    """What is wrong with a spec's shape (empty when nothing): the checks ``StageSpec`` runs when built."""
    problems = []
    if not isinstance(spec.name, str) or not NAME_RE.match(spec.name):
        problems.append(f"the name must be dotted lower case like 'myplugin.smooth', got {spec.name!r}")
    func = spec.func
    qualname = getattr(func, "__qualname__", "")
    if not callable(func) or not inspect.isfunction(func):
        problems.append(f"func must be a function, got {type(func).__name__}")
    elif "<" in qualname or "." in qualname:  # <lambda>, <locals>, methods
        problems.append(f"func must be a module-level function (it runs in worker processes), got {qualname!r}")
    if not (isinstance(spec.params, type) and issubclass(spec.params, Params)):
        problems.append(f"params must be a subclass of pipeline.Params, got {spec.params!r}")
    names = [i.name if isinstance(i, Input) else i for i in spec.inputs]
    for kind, values in (("input", names), ("output", list(spec.outputs))):
        bad = [v for v in values if not isinstance(v, str) or not v.isidentifier()]
        if bad:
            problems.append(f"{kind} names must be identifiers, got {bad}")
        dups = sorted({v for v in values if values.count(v) > 1}, key=str)
        if dups:
            problems.append(f"duplicate {kind} names: {dups}")
    if not spec.outputs:
        problems.append("a stage needs at least one output")
    gathers = [i.name for i in spec.inputs if isinstance(i, Input) and i.gather and not i.many]
    if gathers:
        problems.append(f"only many inputs can gather variants: {gathers}")
    if not (spec.doc or "").strip() and not (getattr(func, "__doc__", None) or "").strip():
        problems.append("give it a docstring or doc= (the line 'pipe stages' prints)")
    if isinstance(spec.requires, str) or not all(isinstance(r, str) and r for r in spec.requires):
        problems.append(f"requires must be a tuple of plugin names such as ('narmax',), got {spec.requires!r}")
    sliced = getattr(spec.partition, "input", None)
    if spec.partition is not None and (sliced not in names or any(
            isinstance(i, Input) and i.name == sliced and i.many for i in spec.inputs)):
        problems.append(f"partition must name one of the inputs (not a many input), got {sliced!r}")
    return problems
