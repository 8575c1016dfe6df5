"""A model's sample time: the step its lags count in, read off the time column of its training data.

A NARX model's ``y(k-1)`` means "one step ago", and a step is whatever the data's rows were:
20 Hz, 4 Hz, 250 ms. The exports and the response analysis need that step to mean anything
outside the pipeline (a time constant in seconds, a controller run at the right rate), so
``narmax.regressors`` records it (``sample_time`` in its metadata, then in the model's) and every
export states it (issue 31).

The sample time is the median interval between consecutive rows of an episode, in the time
column's units (seconds for the ingest stages' ``t``), rounded to the decimals the column can
resolve (twice the float64 spacing at its largest value), so that the round-off of epoch
seconds does not show: ``0.05``, not ``0.0499999523`` (epoch seconds near 1.7e9 are resolved to
2.4e-7 s), while a time column counted from 0 keeps its digits.
"""

from __future__ import annotations

import math

import numpy as np
import polars as pl

KEY = "sample_time"  # the metadata key of the regressor and model tables


def sample_time(data: pl.DataFrame, episode: str, time: str | None) -> float | None:
    """The median interval between consecutive rows within episodes; None without a numeric time column."""
    if time is None or time not in data.columns or not data.schema[time].is_numeric():
        return None
    dt = pl.col(time).cast(pl.Float64).diff()
    step = data.select((dt.over(episode) if episode in data.columns else dt).alias("dt")).drop_nulls()
    step = step.filter(pl.col("dt") > 0)
    if step.height == 0:
        return None
    resolution = 2 * float(np.spacing(float(data.select(pl.col(time).cast(pl.Float64).abs().max()).item())))
    decimals = max(0, int(math.floor(-math.log10(resolution)))) if resolution > 0 else 15
    return float(f"{round(float(step['dt'].median()), decimals):.12g}")


def describe(dt: float | None) -> str:
    """``0.05 s (20 Hz)``, or a sentence saying the step is unknown."""
    if dt is None:
        return "unknown (the training data had no time column)"
    return f"{dt:g} s ({1 / dt:g} Hz)"


def table_sample_time(frame: pl.DataFrame | pl.LazyFrame, episode: str, time: str | None) -> float | None:
    """:func:`sample_time` of a (lazy) table, reading only its episode and time columns."""
    names = frame.collect_schema().names()
    if time is None or time not in names:
        return None
    part = frame.select([c for c in (episode, time) if c in names])
    return sample_time(part.collect() if isinstance(part, pl.LazyFrame) else part, episode, time)
