"""The unit of data that flows between stages: a polars DataFrame plus small metadata.

Metadata is JSON-serialisable and stored in the Parquet file's key-value
metadata, so an identified model (a table of terms) can carry its inputs,
output and stopping rule without an extra file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import polars as pl


@dataclass(frozen=True)
class Table:
    """A DataFrame with JSON metadata.

    Parameters
    ----------
    df:
        The rows. A stage may return a ``polars.LazyFrame`` (for example over
        Parquet parts it wrote to ``ctx.scratch_dir``); the engine streams it
        into the cache without collecting it. Stages always receive eager
        DataFrames.
    meta:
        Small JSON-serialisable extras (a model's output name, lags, ...).
    source:
        Set by the engine on tables it hands to a stage: ``"stage_id.output"``
        of the upstream output, so a stage taking many inputs can tell them apart.
    variant:
        Set by the engine too: for an output of a swept stage (``matrix:``),
        the swept parameters and their values, e.g. ``{"degree": 2}``.
    files:
        Names of string columns that hold paths of files the stage wrote into
        ``ctx.files_dir``. The engine stores those files beside the table in
        the cache and hands downstream stages absolute paths.
    parts:
        The Parquet files, in order, that a lazy ``df`` is exactly the scan of
        (``Parts.table``; the engine sets it for partitioned stages). The cache
        moves them into the entry with a rename each instead of copying their
        rows (``pipeline/cache.py``).
    """

    df: pl.DataFrame | pl.LazyFrame
    meta: Mapping[str, Any] = field(default_factory=dict)
    files: tuple[str, ...] = ()
    source: str = ""
    variant: Mapping[str, Any] = field(default_factory=dict)
    parts: tuple[str, ...] = ()

    @property
    def height(self) -> int:
        if isinstance(self.df, pl.LazyFrame):
            raise TypeError("height of a lazy table is unknown until it is stored")
        return self.df.height

    def with_df(self, df: pl.DataFrame) -> Table:
        return dataclasses.replace(self, df=df)


def as_table(value: Table | pl.DataFrame) -> Table:
    """Accept either a bare DataFrame or a Table from a stage function."""
    if isinstance(value, Table):
        return value
    if isinstance(value, pl.DataFrame | pl.LazyFrame):
        return Table(value)
    raise TypeError(f"a stage must return polars DataFrames or pipeline.Table, got {type(value).__name__}")
