"""As-of join of two time-indexed tables within groups (IMU or odometry columns beside scans).

Every row of the left table gets the columns of the right table's row that is
the latest at or before its time, in the same group (episode), provided that
row is no older than ``tolerance`` seconds; otherwise those columns are null
(counted, never filled in). A right row stamped exactly at the left row's time
counts as "at or before". Times are compared as integer nanoseconds: float
seconds are rounded to ``resolution`` first (epoch stamps as float seconds
carry ~0.2 us of noise), integers are nanoseconds already. The left table's
rows and their order are kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import polars as pl

from plugins.errors import InputError

_ROW, _KEY, _HIT = "__join_row", "__join_t_ns", "__join_hit"


@dataclass
class JoinStats:
    rows: int = 0
    unmatched: int = 0  # left rows with no right row within the tolerance
    groups_without_right: list[str] = field(default_factory=list)


def _ns(col: pl.Series, resolution: float, side: str) -> pl.Series:
    if col.dtype.is_integer():
        return col.cast(pl.Int64)
    if not col.dtype.is_float():
        raise InputError(f"{side} time column {col.name!r} is {col.dtype}, expected seconds (float) "
                         "or nanoseconds (int)")
    step = int(round(resolution * 1e9))
    return pl.Series(np.round(col.to_numpy() / resolution).astype(np.int64) * step)


def _check(df: pl.DataFrame, cols: list[str], side: str) -> None:
    for c in cols:
        if c not in df.columns:
            raise InputError(f"the {side} table has no column {c!r} (columns: {', '.join(df.columns)})")
    if df[cols[0]].null_count():
        raise InputError(f"the {side} table's time column {cols[0]!r} has nulls")


def _right_columns(left: pl.DataFrame, right: pl.DataFrame, keys: set[str],
                   columns: list[str] | None, suffix: str) -> dict[str, str]:
    """The right columns to bring in, each to its name in the output: ``name + suffix`` when the left has it."""
    names = columns if columns is not None else [c for c in right.columns if c not in keys]
    missing = [c for c in names if c not in right.columns]
    if missing:
        raise InputError(f"the right table has no column {', '.join(map(repr, missing))} "
                         f"(columns: {', '.join(right.columns)})")
    renamed = {c: c + suffix if c in left.columns else c for c in names}
    clash = [new for old, new in renamed.items() if old != new and new in left.columns]
    if clash:
        raise InputError(f"column {', '.join(map(repr, clash))} is in both tables even with the suffix "
                         f"{suffix!r}: choose another `suffix`, or list the right columns to bring in `columns`")
    return renamed


def asof_join(left: pl.DataFrame, right: pl.DataFrame, time: str = "t", by: str | None = "episode",
              tolerance: float | None = None, columns: list[str] | None = None,
              resolution: float = 1e-6, suffix: str = "_right") -> tuple[pl.DataFrame, JoinStats]:
    """``left`` with the right table's ``columns`` of the latest row at or before each time.

    A right column the left table has too (two ingest tables both have ``source``; two
    ``ingest.topics`` tables both have ``t_ns``) comes in as ``name + suffix``, polars' rule
    for joins: the left's own column stays as it is. Raises ``InputError`` for a missing column,
    a suffixed name the left has as well, or time columns of different kinds.
    """
    keys = [time, *([by] if by else [])]
    _check(left, keys, "left")
    _check(right, keys, "right")
    if left[time].dtype.is_integer() != right[time].dtype.is_integer():
        raise InputError(f"time column {time!r} is {left[time].dtype} on the left and "
                         f"{right[time].dtype} on the right: both seconds or both nanoseconds")
    renamed = _right_columns(left, right, set(keys), columns, suffix)
    lk = left.with_row_index(_ROW).with_columns(_ns(left[time], resolution, "left").alias(_KEY))
    rk = right.select(*keys, *[pl.col(c).alias(n) for c, n in renamed.items() if c not in keys])
    rk = rk.with_columns(_ns(right[time], resolution, "right").alias(_KEY))
    rk = rk.drop(time).with_columns(pl.lit(True).alias(_HIT))
    if by:
        rk = rk.with_columns(pl.col(by).cast(left[by].dtype))
    tol = None if tolerance is None else int(round(tolerance * 1e9))
    joined = lk.sort(_KEY).join_asof(
        rk.sort(_KEY), on=_KEY, by=by, strategy="backward", tolerance=tol, check_sortedness=False,
    )
    joined = joined.sort(_ROW)
    stats = JoinStats(rows=joined.height, unmatched=joined[_HIT].null_count())
    out = joined.drop(_ROW, _KEY, _HIT)
    if by:
        have = set(right[by].cast(pl.String).unique().to_list())
        stats.groups_without_right = [
            g for g in left[by].cast(pl.String).unique(maintain_order=True).to_list() if g not in have
        ]
    return out, stats
