"""Bring a time-indexed table to a fixed rate, group by group (e.g. a 40 Hz scan log to 4 Hz).

The grid of each group (episode) starts at its first time ``t0``: ticks
``t_k = t0 + round(k * 1e9 / rate)`` ns, up to its last time, so step k of the
output is k / rate seconds into the episode. Two rules, both causal (a row uses
nothing logged after its tick):

* ``latest``: the row of the last sample at or before ``t_k`` (a sample exactly
  on a tick belongs to it), every column taken from that one sample;
* ``mean``: the mean over the window ``(t_{k-1}, t_k]`` (``[t0, t0]`` for the
  first tick) of each numeric column, element by element for list/array
  columns (equal lengths); NaN and null are left out of a mean, +/-inf are
  kept (a no-return beam stays visible); other columns (strings, booleans)
  take the window's first value. A window without samples gives a row of
  nulls (counted): nothing is invented. Samples after the last tick are not
  used.

Rows need not come in time order: each group is sorted by time (stably) first. A row whose
time is before the previous row's is counted (``unordered``, with the first one's row), since
one glitched stamp (``t = -5`` in a log from 0 to 60 s) moves the group's start and makes the
grid begin there, holding that row's values until the next sample. Rows that share a time are
counted too (``duplicates``): ``latest`` takes the last of them in the input's order, ``mean``
averages them all. The stage warns about both.

Times: a float column is seconds, an integer one nanoseconds; the output's time
column holds the ticks, and so do ``t`` and ``t_ns`` beside it (ingest.topics
writes both). Float seconds of
epoch stamps carry ~0.2 microseconds of rounding noise, so they are rounded to
``resolution`` before being compared with the grid; otherwise a 40 Hz sample
stamped on a 4 Hz tick could fall a hair before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.time_align import grid, match_latest

TIME_COLUMNS = {"t", "t_ns"}  # beside the time column, also set to the ticks (in their unit)


@dataclass
class ResampleStats:
    rows_in: int = 0
    rows_out: int = 0
    empty_windows: int = 0
    groups: int = 0
    unordered: int = 0  # rows whose time is before the previous row's (same group, input order)
    duplicates: int = 0  # rows whose time equals another row's (same group, after rounding)
    first_unordered: str = ""  # where the first one is, for the warning
    first_duplicate: str = ""


_ROW = "__resample_row__"  # the input's row number, carried through the partition


def _order_stats(t: np.ndarray, rows: np.ndarray, group: object, col: pl.Series, stats: ResampleStats) -> None:
    """Count the rows that go back in time and the repeated times of one group, in the input's order."""
    back = np.flatnonzero(np.diff(t) < 0) + 1
    if len(back):
        i = int(back[0])
        if not stats.unordered:
            stats.first_unordered = (f"row {int(rows[i])}{_in(group)}: {col.name} = {col[i]} after {col[i - 1]}")
        stats.unordered += len(back)
    ordered = np.sort(t, kind="stable")
    same = np.flatnonzero(np.diff(ordered) == 0)
    if len(same):
        if not stats.duplicates:
            stats.first_duplicate = f"{col.name} = {ordered[same[0]] / 1e9 if col.dtype.is_float() else ordered[same[0]]}"
            stats.first_duplicate += _in(group)
        stats.duplicates += len(same)


def _in(group: object) -> str:
    return "" if group is None else f" of group {group!r}"


def _times_ns(col: pl.Series, resolution: float) -> np.ndarray:
    if col.dtype.is_integer():
        return col.to_numpy().astype(np.int64)
    if not col.dtype.is_float():
        raise InputError(f"time column {col.name!r} is {col.dtype}, expected seconds (float) or ns (int)")
    step = int(round(resolution * 1e9))
    return (np.round(col.to_numpy() / resolution).astype(np.int64)) * step


def _latest(g: pl.DataFrame, t: np.ndarray, ticks: np.ndarray) -> tuple[pl.DataFrame, int]:
    idx = match_latest(ticks, t)  # t[0] == ticks[0]: every tick has a sample
    return g[idx.tolist()], 0


def _window_sums(x: np.ndarray, k: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Sums and counts of the non-NaN values of ``x`` (rows) per window ``k`` (sorted)."""
    ok = ~np.isnan(x)
    sums = np.zeros((n, *x.shape[1:]))
    counts = np.zeros((n, *x.shape[1:]))
    if len(k):
        win, starts = np.unique(k, return_index=True)
        sums[win] = np.add.reduceat(np.where(ok, x, 0.0), starts, axis=0)
        counts[win] = np.add.reduceat(ok.astype(float), starts, axis=0)
    return sums, counts


def _matrix(s: pl.Series, name: str) -> np.ndarray:
    if isinstance(s.dtype, pl.Array) and not s.null_count():
        x = s.to_numpy().astype(np.float64)
    else:
        width = {len(v) for v in s.to_list() if v is not None}
        if len(width) > 1:
            raise InputError(f"column {name!r}: lists of unequal length cannot be averaged")
        w = width.pop() if width else 0
        x = np.array([v if v is not None else [np.nan] * w for v in s.to_list()], dtype=np.float64)
    return x.reshape(len(s), -1)


def _mean_column(s: pl.Series, k: np.ndarray, n: int, name: str) -> pl.Series:
    """Mean of one column over windows ``k`` (sample -> window index, non-decreasing)."""
    dtype = s.dtype
    if dtype.is_numeric():
        sums, counts = _window_sums(s.cast(pl.Float64).fill_null(np.nan).to_numpy(), k, n)
        with np.errstate(invalid="ignore", divide="ignore"):
            return pl.Series(name, sums / counts).fill_nan(None)
    if isinstance(dtype, pl.Array | pl.List) and dtype.inner.is_numeric():
        x = _matrix(s, name)  # (m, width)
        sums, counts = _window_sums(x, k, n)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = sums / counts
        has = np.bincount(k, minlength=n) > 0
        rows = [m.tolist() if h else None for m, h in zip(mean, has, strict=True)]
        out = pl.Series(name, rows, dtype=pl.List(pl.Float64))
        inner = dtype.inner if dtype.inner.is_float() else pl.Float64  # float32 ranges stay float32
        if isinstance(dtype, pl.Array):
            return out.cast(pl.Array(inner, x.shape[1]))
        return out.cast(pl.List(inner))
    first = np.full(n, -1, dtype=np.int64)
    first[k[::-1]] = np.arange(len(k))[::-1]  # the first sample of each window
    values = s.to_list()
    return pl.Series(name, [values[i] if i >= 0 else None for i in first], dtype=dtype)


def _mean(g: pl.DataFrame, t: np.ndarray, ticks: np.ndarray, skip: set[str]):
    k = np.searchsorted(ticks, t, side="left")  # window (t_{k-1}, t_k] holds t
    use = k < len(ticks)  # samples after the last tick
    k = k[use]
    g = g.filter(pl.Series(use))
    n = len(ticks)
    cols = [_mean_column(g[c], k, n, c) for c in g.columns if c not in skip]
    empty = int((np.bincount(k, minlength=n) == 0).sum())
    return pl.DataFrame(cols), empty


def resample(
    df: pl.DataFrame, rate: float, rule: str = "latest", time: str = "t",
    by: str | None = "episode", resolution: float = 1e-6,
) -> tuple[pl.DataFrame, ResampleStats]:
    """Resample ``df`` to ``rate`` Hz within each ``by`` group (see the module docstring).

    The time column of the output holds the tick times (same unit as the
    input); ``by`` holds the group. Raises ``InputError`` for a missing column.
    """
    for c in (time, by):
        if c is not None and c not in df.columns:
            raise InputError(f"no column {c!r} (columns: {', '.join(df.columns)})")
    stats = ResampleStats(rows_in=df.height)
    keys = [by] if by else []
    frames = []
    indexed = df.with_row_index(_ROW)
    groups = indexed.partition_by(keys, maintain_order=True) if by else [indexed]
    for g in groups:
        rows, g = g[_ROW].to_numpy(), g.drop(_ROW)
        if g[time].null_count():
            raise InputError(f"time column {time!r} has nulls", where=f"group {g[by][0] if by else ''}")
        _order_stats(_times_ns(g[time], resolution), rows, g[by][0] if by else None, g[time], stats)
        g = g.sort(time, maintain_order=True)
        t = _times_ns(g[time], resolution)
        ticks = grid(int(t[0]), int(t[-1]), rate)
        skip = {time, *keys, *(TIME_COLUMNS & set(g.columns))}
        out, empty = _latest(g, t, ticks) if rule == "latest" else _mean(g, t, ticks, skip)
        stats.empty_windows += empty
        for name in {time, *(TIME_COLUMNS & set(g.columns))}:  # t and t_ns of ingest.topics
            tick_col = pl.Series(name, ticks if g[name].dtype.is_integer() else ticks / 1e9)
            out = out.with_columns(tick_col.cast(g[name].dtype))
        if by:
            out = out.with_columns(pl.lit(g[by][0], dtype=g[by].dtype).alias(by))
        frames.append(out.select(g.columns))
        stats.groups += 1
    result = pl.concat(frames, how="vertical_relaxed") if frames else df.clear()
    stats.rows_out = result.height
    return result, stats
