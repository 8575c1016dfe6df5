"""The Python API: run a pipeline from a notebook and read its tables.

::

    import pipeline

    run = pipeline.run("configs/door_simplified.yaml", set={"terms.degree": 3}, until="validate")
    run.table("controller")            # the polars DataFrame of the stage's first output
    run.table("validate.metrics")      # a named output
    run.meta("controller")             # its metadata (a model's output, lags, ...)
    run.summary["stages"]              # what ran, what hit the cache, rows, metrics

It is the command line's ``pipe run`` without the printing: the same
validation, cache and exceptions (``ConfigError`` for a bad config or
override, ``StageError`` for a failing stage, both ``PipeError``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.cache import Cache
from pipeline.config import Pipeline, _hint, load_pipeline, pipeline_from_dict
from pipeline.errors import ConfigError, PipeError, Problem
from pipeline.executors import default_jobs
from pipeline.matrix import split_ref
from pipeline.plugins import PluginManager, get_plugin_manager
from pipeline.runner import Runner
from pipeline.table import Table

Overrides = Mapping[str, Any] | Iterable[str] | None


def _got(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"[:120]


def _check_type(name: str, value: Any, types: tuple[type, ...], expected: str) -> None:
    """A ``TypeError`` naming the argument, what it takes and what it got (``True`` is not an int here)."""
    if value is not None and (not isinstance(value, types) or (isinstance(value, bool) and bool not in types)):
        raise TypeError(f"{name} must be {expected}, got {_got(value)}")


def _overrides(set_: Any) -> Mapping[str, Any] | list[str] | None:
    """``set`` as ``load_pipeline`` takes it: one ``"a.b=c"`` string is one override, not one per character."""
    if set_ is None:
        return None
    if isinstance(set_, str):
        return [set_]
    if isinstance(set_, Mapping):
        bad = [k for k in set_ if not isinstance(k, str)]
        if bad:
            raise TypeError(f"set: the keys of a mapping must be 'stage.param' strings, got {_got(bad[0])}")
        return set_
    if isinstance(set_, bytes | bytearray) or not isinstance(set_, Iterable):
        raise TypeError(f"set must be a mapping, a 'stage.param=value' string or a list of them, got {_got(set_)}")
    items = list(set_)
    bad = [i for i in items if not isinstance(i, str)]
    if bad:
        raise TypeError(f"set: each override must be a 'stage.param=value' string, got {_got(bad[0])}")
    return items


def _forced(force: Any) -> list[str]:
    """``force`` as stage ids (``["*"]``: every stage)."""
    if force is True:
        return ["*"]
    if force is None or force is False:
        return []
    if isinstance(force, str):
        return [force]
    if isinstance(force, Iterable) and not isinstance(force, bytes | bytearray | Mapping):
        items = list(force)
        if all(isinstance(i, str) for i in items):
            return items
    raise TypeError(f"force must be True, a stage id or a list of stage ids, got {_got(force)}")


def _check_common(cache: Any, pm: Any) -> None:
    """(A config that is neither a path nor a mapping is the loader's ``ConfigError``.)"""
    _check_type("cache", cache, (str, os.PathLike), "a folder path")
    _check_type("pm", pm, (PluginManager,), "a pipeline.plugins.PluginManager")


def load(config: str | Path | Mapping[str, Any], *, set: Overrides = None, cache: str | Path | None = None,
         pm: PluginManager | None = None) -> Pipeline:
    """Validate a pipeline (a YAML path or a dict of its shape) with overrides applied; nothing runs.

    The config's own ``plugins:`` are registered on a manager of the returned
    pipeline's own (``Pipeline.plugin_manager``), never on ``pm``: loading one
    config does not change how another validates.
    """
    _check_common(cache, pm)
    overrides = _overrides(set)
    pm = pm or get_plugin_manager()
    if isinstance(config, str | os.PathLike):
        return load_pipeline(config, pm, cache_dir=cache, overrides=overrides)
    return pipeline_from_dict(config, pm, cache_dir=cache, overrides=overrides)


def run(config: str | Path | Mapping[str, Any], *, set: Overrides = None, until: str | None = None,
        force: bool | str | Iterable[str] | None = None, jobs: int = 1, executor: str | None = None,
        cache: str | Path | None = None, pm: PluginManager | None = None, progress: bool = False) -> Run:
    """Run a pipeline, reusing cached stages, and return a :class:`Run` to read its outputs.

    Parameters
    ----------
    config:
        A pipeline YAML path, or a dict of the same shape (relative paths
        resolve against the current folder).
    set:
        Overrides: ``{"terms.degree": 3, "vars.seed": 2}`` (values as given)
        or ``["terms.degree=3"]`` (values read as YAML), as ``pipe run --set``.
    until, force, jobs, executor:
        As ``pipe run``: run only ``until`` and what it needs; rerun the
        named stages (``True``: all) and what depends on them; ``jobs`` 0
        runs one job per core, as ``pipe run`` does by default; the default
        here is 1 (serial), because worker processes import the calling
        script's ``__main__`` again, and a script without an
        ``if __name__ == "__main__":`` guard would fail; ``executor``
        None takes the config's ``executor:`` (default ``process``).
    pm:
        A plugin manager (default: built-ins and installed plugins).

    Every argument is checked before anything loads: a wrong type is a ``TypeError`` and a
    negative ``jobs`` a ``ValueError``, each naming the argument; ``jobs=0`` means one per core.
    """
    _check_common(cache, pm)
    overrides = _overrides(set)
    forced = _forced(force)
    _check_type("jobs", jobs, (int,), "an integer (0: one worker per core)")
    if jobs is None or jobs < 0:
        raise ValueError(f"jobs must be 0 (one worker per core) or more, got {jobs!r}")
    _check_type("until", until, (str,), "a stage id")
    _check_type("executor", executor, (str,), "an executor name (serial, process, dask)")
    _check_type("progress", progress, (bool,), "True or False")
    pm = pm or get_plugin_manager()
    pipe = load(config, set=overrides, cache=cache, pm=pm)
    pm = pipe.plugin_manager or pm  # with the config's own plugins
    runner = Runner(pipe, pm, jobs=jobs or default_jobs(), executor=executor, force=forced, until=until,
                    progress=progress)
    return Run(pipe, runner.run(), runner.cache, pm)


def resolve_output(pipe: Pipeline, ref: str) -> tuple[str, str]:
    """``stage`` or ``stage.output`` -> (stage id, output name); a ``ConfigError`` with a hint if unknown."""
    sid, output = split_ref(ref)
    where = str(pipe.path)
    if sid not in pipe.stages:
        if sid in pipe.variants:
            raise ConfigError(Problem(f"stage {sid!r} is swept by a matrix; name one variant: "
                                      + ", ".join(pipe.variants[sid]), where))
        known = list(pipe.stages) + list(pipe.variants)
        raise ConfigError(Problem(f"no stage {sid!r}{_hint(sid, known)}; stages: {', '.join(pipe.order)}", where))
    outputs = pipe.stages[sid].spec.outputs
    output = output or outputs[0]
    if output not in outputs:
        raise ConfigError(Problem(f"stage {sid!r} has no output {output!r}{_hint(output, outputs)}; "
                                  f"outputs: {', '.join(outputs)}", where))
    return sid, output


@dataclass
class Run:
    """The outcome of :func:`run`: the validated pipeline, its summary, and its outputs in the cache."""

    pipeline: Pipeline
    summary: dict[str, Any]
    cache: Cache
    pm: PluginManager = field(repr=False)

    @property
    def ok(self) -> bool:
        return bool(self.summary.get("ok"))

    @property
    def stages(self) -> list[str]:
        """The ids of the stages this run covered, in run order."""
        return [s["id"] for s in self.summary["stages"]]

    def key(self, stage_id: str) -> str:
        """The cache key of a stage of this run."""
        for s in self.summary["stages"]:
            if s["id"] == stage_id:
                return s["key"]
        raise PipeError(f"stage {stage_id!r} was not part of this run (until={self.stages[-1]!r}?); "
                        f"stages run: {', '.join(self.stages)}")

    def output(self, ref: str) -> Table:
        """The stored :class:`~pipeline.Table` of ``stage`` or ``stage.output`` (frame, meta, files)."""
        sid, output = resolve_output(self.pipeline, ref)
        return self.cache.load(self.key(sid), output)

    def table(self, ref: str) -> pl.DataFrame:
        """The polars DataFrame of ``stage`` (its first output) or ``stage.output``."""
        return self.output(ref).df

    def tables(self, ref: str) -> dict[str, pl.DataFrame]:
        """Every variant's DataFrame of a swept stage (``model`` or ``model.path``), by variant id.

        For a stage that is not swept, the one table under its own id.
        """
        sid, output = split_ref(ref)
        ids = self.pipeline.resolve(sid)
        if not ids:
            resolve_output(self.pipeline, ref)  # raises the "no stage" error with its hint
        suffix = f".{output}" if output else ""
        return {vid: self.table(vid + suffix) for vid in ids}

    def meta(self, ref: str) -> dict[str, Any]:
        """The metadata of an output (a model's output name, lags, stopping rule, ...)."""
        return dict(self.output(ref).meta)

    def files(self, ref: str) -> list[Path]:
        """The files an output lists (MCAP logs, figures), as absolute paths in the cache."""
        table = self.output(ref)
        return [Path(p) for col in table.files for p in table.df.get_column(col).drop_nulls()]

    def export(self, ref: str, format: str) -> str | bytes:
        """An output rendered by the plugin that knows its kind (``pipe export``), e.g. a model as C."""
        from pipeline.exporting import export_table

        return export_table(self.pm, self.output(ref), format, ref)
