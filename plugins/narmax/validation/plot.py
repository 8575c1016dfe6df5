"""The validation figure: real vs predicted values over the chained validation episodes.

Like the paper's Figure 16: one panel per output, the real values as a line and the
predictions dashed (free run) or dotted (one step), the episodes' samples chained one
after the other, with a faint vertical line where a new episode (or a segment after a
gap) starts, since the jumps there are the effect of chaining, not of the model.

Given the validation data (``context``: :func:`plot_context`), the x axis is time (each
episode from its first validation row, chained after the previous one) instead of the sample
number, a last panel shows the inputs the models were driven with, and each prediction's
legend entry gives its fit, ``100 (1 - rrse)`` % (issue 31).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import polars as pl

from plugins.narmax.validation.metrics import regression_metrics

_STYLE = {"free_run": ("--", "tab:red", "free run"), "one_step": (":", "tab:blue", "one step ahead")}


def plot_context(data: pl.DataFrame, episode: str | None, position: str, time: str | None,
                 inputs: Sequence[str]) -> pl.DataFrame:
    """What the figure reads beside the predictions: ``episode``, ``k``, ``__time`` (when ``time`` is a
    numeric column of ``data``) and the ``inputs`` that are numeric columns of it."""
    ep = pl.col(episode) if episode is not None and episode in data.columns else pl.lit(0)
    cols = [ep.alias("episode"), pl.col(position).cast(pl.Int64).alias("k")]
    if time is not None and time in data.columns and data.schema[time].is_numeric():
        cols.append(pl.col(time).cast(pl.Float64).alias("__time"))
    cols += [pl.col(c).cast(pl.Float64) for c in inputs if c in data.columns and data.schema[c].is_numeric()]
    return data.select(cols)


def plot_validation(predictions: pl.DataFrame, path: Path, title: str | None = None,
                    context: pl.DataFrame | None = None) -> Path:
    """Draw the validation figure of a predictions table to a PNG file.

    Parameters
    ----------
    predictions : polars.DataFrame
        Columns ``episode``, ``k``, ``output``, ``actual``, ``predicted``, ``mode``, as
        :func:`plugins.narmax.validation.validate.validate` returns them (rows in time order per
        episode).
    path : pathlib.Path
        The PNG to write.
    context : polars.DataFrame, optional
        :func:`plot_context` of the validation data: time on the x axis, an inputs panel.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    fig = validation_figure(predictions, title, context)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


DPI = 110


def _with_context(part: pl.DataFrame, context: pl.DataFrame | None) -> pl.DataFrame:
    """``part`` with the context's columns joined on (episode, k), in ``part``'s order."""
    if context is None:
        return part
    ctx = context.with_columns(pl.col("episode").cast(part.schema["episode"]))
    return part.join(ctx, on=["episode", "k"], how="left", maintain_order="left")


def _x(part: pl.DataFrame) -> np.ndarray:
    """The x of each row: chained time from each episode's first row, or the sample number without time."""
    if "__time" not in part.columns or part["__time"].null_count():
        return np.arange(part.height, dtype=np.float64)
    t = part["__time"].to_numpy().astype(np.float64)
    ep = part["episode"].to_list()
    x, offset, first = np.empty_like(t), 0.0, 0
    steps = np.diff(t)
    step = float(np.median(steps[steps > 0])) if (steps > 0).any() else 1.0
    for i in range(t.size):
        if i and ep[i] != ep[i - 1]:
            offset, first = x[i - 1] + step, i
        x[i] = offset + t[i] - t[first]
    return x


def _fit(part: pl.DataFrame) -> str:
    fit = regression_metrics(part["actual"].to_numpy(), part["predicted"].to_numpy())["fit"]
    return f" (fit {fit:.1f}%)" if np.isfinite(fit) else ""


def validation_figure(predictions: pl.DataFrame, title: str | None = None, context: pl.DataFrame | None = None):
    """The validation figure (a matplotlib ``Figure``, not yet drawn): one panel per output, then the inputs."""
    from matplotlib.backends.backend_agg import (
        FigureCanvasAgg,  # imported when drawing: light start-up
    )
    from matplotlib.figure import Figure

    outputs = predictions.get_column("output").unique(maintain_order=True).to_list()
    modes = [m for m in ("one_step", "free_run") if m in set(predictions.get_column("mode").to_list())]
    inputs = [c for c in (context.columns if context is not None else []) if c not in ("episode", "k", "__time")]
    panels = max(1, len(outputs)) + bool(inputs)
    fig = Figure(figsize=(10, 2.6 * panels), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(panels, 1, squeeze=False, sharex=True)[:, 0]
    timed = context is not None and "__time" in context.columns
    for ax, out in zip(axes, outputs, strict=False):
        rows = predictions.filter(pl.col("output") == out)
        for i, mode in enumerate(modes):
            part = _with_context(rows.filter(pl.col("mode") == mode), context)
            x = _x(part)
            if i == 0:
                ax.plot(x, part["actual"].to_numpy(), "-", color="black", lw=1.0, label="real")
                _mark_starts(ax, part, x)
            style, color, label = _STYLE[mode]
            predicted = part["predicted"].to_numpy().astype(np.float64)
            predicted[~np.isfinite(predicted)] = np.nan  # a diverged free run: draw what is finite
            ax.plot(x, predicted, style, color=color, lw=1.2, label=label + _fit(part))
        _limit_to_actual(ax, rows)
        ax.set_ylabel(out)
        ax.legend(loc="upper right", fontsize="small", ncols=len(modes) + 1)
    if inputs:
        _draw_inputs(axes[-1], predictions, context, inputs)
    axes[-1].set_xlabel("time (s, validation episodes chained)" if timed else "sample (validation episodes chained)")
    if title:
        fig.suptitle(title)
    return fig


def _draw_inputs(ax, predictions: pl.DataFrame, context: pl.DataFrame, inputs: Sequence[str]) -> None:
    """The inputs at the rows of the first output's first mode, on the same x."""
    first = predictions.row(0, named=True)
    part = _with_context(predictions.filter((pl.col("output") == first["output"]) & (pl.col("mode") == first["mode"])),
                         context)
    x = _x(part)
    for name in inputs:
        ax.plot(x, part[name].to_numpy(), "-", lw=1.0, label=name)
    _mark_starts(ax, part, x)
    ax.set_ylabel("inputs")
    ax.legend(loc="upper right", fontsize="small", ncols=min(len(inputs), 6))


def _mark_starts(ax, part: pl.DataFrame, x: np.ndarray) -> None:
    """Vertical lines where a new episode, or a segment after a gap, starts."""
    if part.height < 2:
        return
    ep = part.get_column("episode")
    k = part.get_column("k").to_numpy()
    new_episode = (ep != ep.shift(1)).fill_null(False).to_numpy()
    gap = np.r_[False, np.diff(k) != 1]
    for i in np.flatnonzero(new_episode | gap):
        ax.axvline(x[i], color="0.8", lw=0.8, zorder=0)


def _limit_to_actual(ax, rows: pl.DataFrame) -> None:
    """Keep the real values readable when predictions run far away (or diverge)."""
    actual = rows.get_column("actual").to_numpy().astype(np.float64)
    predicted = rows.get_column("predicted").to_numpy().astype(np.float64)
    actual = actual[np.isfinite(actual)]
    if actual.size == 0:
        return
    lo, hi = float(actual.min()), float(actual.max())
    span = max(hi - lo, 1e-9)
    lo, hi = lo - 0.5 * span, hi + 0.5 * span
    finite = predicted[np.isfinite(predicted)]
    if finite.size and finite.min() >= lo and finite.max() <= hi and finite.size == predicted.size:
        return
    ax.set_ylim(lo, hi)
    ax.text(0.01, 0.95, "predictions leave the plotted range", transform=ax.transAxes, fontsize="small",
            va="top", color="tab:red")
