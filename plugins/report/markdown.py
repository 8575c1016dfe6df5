"""Build a Markdown report from tables: sections, tables, equations, figures, comparisons.

Knows nothing of pluggy or the cache: it takes tables keyed by the name the
config uses for them (``stage`` or ``stage.output``) and returns Markdown text
plus the figure files it references.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import polars as pl

from plugins.errors import InputError


@dataclass(frozen=True)
class Comparison:
    quantity: str
    paper: float | str | None
    ours: float | str | None
    unit: str
    note: str

    @property
    def difference(self) -> float | None:
        if isinstance(self.paper, int | float) and isinstance(self.ours, int | float):
            return float(self.ours) - float(self.paper)
        return None


def fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if value.is_integer() and abs(value) < 1e6:
            return str(int(value))  # counts, rates of 1 and chosen values such as K = 10
        if value != 0 and (abs(value) >= 1e5 or abs(value) < 1e-3):
            return f"{value:.{digits}g}"
        return f"{value:.{digits}f}"
    if isinstance(value, list):
        return "[" + ", ".join(fmt(v, digits) for v in value) + "]"
    return str(value)


def markdown_table(df: pl.DataFrame, max_rows: int = 40, columns: Sequence[str] | None = None) -> str:
    """A pipe table of ``df`` (nested values shortened), at most ``max_rows`` rows."""
    if columns:
        missing = [c for c in columns if c not in df.columns]
        if missing:
            raise InputError(f"columns {missing} not in table (has {df.columns})")
        df = df.select(columns)
    nested = [c for c, t in df.schema.items() if t.is_nested()]
    if nested:
        df = df.drop(nested)
    head = "| " + " | ".join(df.columns) + " |"
    rule = "|" + "|".join("---" for _ in df.columns) + "|"
    lines = [head, rule]
    for row in df.head(max_rows).iter_rows():
        lines.append("| " + " | ".join(fmt(v).replace("|", "\\|") for v in row) + " |")
    if df.height > max_rows:
        lines.append(f"\n*{df.height - max_rows} more rows not shown.*")
    return "\n".join(lines)


def pick(tables: Mapping[str, pl.DataFrame], ref: str, column: str, where: Mapping[str, Any] | None,
         agg: str | None) -> Any:
    """One value from a table: ``column`` of the row matching ``where``, or an aggregate of it."""
    if ref not in tables:
        raise InputError(f"no input table {ref!r}; inputs: {', '.join(sorted(tables))}")
    df = tables[ref]
    if column not in df.columns:
        raise InputError(f"table {ref!r} has no column {column!r}; columns: {', '.join(df.columns)}")
    for key, value in (where or {}).items():
        if key not in df.columns:
            raise InputError(f"table {ref!r} has no column {key!r} to filter on")
        df = df.filter(pl.col(key) == value)
    series = df.get_column(column)
    if agg:
        aggregates: dict[str, Callable[[pl.Series], Any]] = {
            "median": pl.Series.median, "mean": pl.Series.mean, "min": pl.Series.min, "max": pl.Series.max,
            "sum": pl.Series.sum, "count": pl.Series.len, "first": lambda s: s[0] if len(s) else None,
        }
        if agg not in aggregates:
            raise InputError(f"unknown aggregate {agg!r}; known: {', '.join(aggregates)}")
        return aggregates[agg](series)
    if series.len() != 1:
        raise InputError(f"{ref}.{column} with {dict(where or {})} matches {series.len()} rows, not 1; "
                               "add 'where' or 'agg'")
    return series[0]


def comparison_table(rows: Sequence[Comparison]) -> str:
    lines = ["| quantity | paper | ours | difference | note |", "|---|---|---|---|---|"]
    for r in rows:
        unit = f" {r.unit}" if r.unit else ""
        diff = r.difference
        lines.append(f"| {r.quantity} | {fmt(r.paper)}{unit} | {fmt(r.ours)}{unit} | "
                     f"{'-' if diff is None else f'{diff:+.3f}'} | {r.note} |")
    return "\n".join(lines)
