"""Goodness-of-fit numbers for a model's predictions: MAE (with its standard error), RMSE,
RRSE, R^2 and Spearman's rank correlation with its p-value.

These are the numbers of the paper's Table 6 (MAE +- standard error and Spearman's rho)
and section 3.4.1 (Spearman's rho between the model and the hard-wired controller),
plus the usual RMSE, RRSE and R^2. The functions take plain arrays (or a polars frame of
predictions) and know nothing of the pipeline engine.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import polars as pl

#: The columns of a metrics row, in order (after the grouping columns).
METRIC_COLUMNS: tuple[str, ...] = (
    "n",
    "mae",
    "mae_se",
    "rmse",
    "rrse",
    "r2",
    "spearman",
    "spearman_p",
    "fit",
)

_METRIC_SCHEMA: dict[str, pl.DataType] = {
    "n": pl.Int64(),
    **{name: pl.Float64() for name in METRIC_COLUMNS[1:]},
}


def regression_metrics(actual: np.ndarray, predicted: np.ndarray) -> dict[str, float | int]:
    """Compare predictions with the values they estimate.

    Parameters
    ----------
    actual, predicted : array_like, shape (n,)
        Paired samples. Pairs where either value is NaN are left out (``n`` counts the
        pairs used); infinite predictions (a diverged free run) are kept and make the
        error metrics infinite.

    Returns
    -------
    dict
        ``n``; ``mae`` = mean |e| with ``mae_se`` = std(|e|, ddof=1) / sqrt(n), the
        "+-" of the paper's Table 6; ``rmse`` = sqrt(mean e^2); ``rrse`` = sqrt(sum e^2 /
        sum (y - mean y)^2), the RMSE relative to predicting the mean (SysIdentPy's RRSE);
        ``r2`` = 1 - rrse^2; ``spearman`` and its two-sided ``spearman_p`` (scipy's
        t-distribution approximation); ``fit`` = 100 (1 - rrse), the fit in percent of
        MATLAB's ``compare`` (100: perfect, 0: no better than the mean). Values that are undefined for the sample (fewer
        than 2 pairs for ``mae_se``, a constant series for ``rrse``, ``r2`` or the rank
        correlation) are NaN, never a warning or an exception.

    Notes
    -----
    e = actual - predicted throughout.
    """
    from scipy import stats  # imported when used: keeps start-up light

    y = np.asarray(actual, dtype=float).ravel()
    yhat = np.asarray(predicted, dtype=float).ravel()
    if y.shape != yhat.shape:
        raise ValueError(f"actual and predicted differ in length: {y.size} != {yhat.size}")
    keep = ~(np.isnan(y) | np.isnan(yhat))
    y, yhat = y[keep], yhat[keep]
    n = int(y.size)
    out: dict[str, float | int] = dict.fromkeys(METRIC_COLUMNS, math.nan)
    out["n"] = n
    if n == 0:
        return out
    with np.errstate(over="ignore", invalid="ignore"):
        e = y - yhat
        abs_e = np.abs(e)
        sse = float(np.sum(e * e))
        out["mae"] = float(np.mean(abs_e))
        out["mae_se"] = float(np.std(abs_e, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
        out["rmse"] = math.sqrt(sse / n)
        sst = float(np.sum((y - y.mean()) ** 2))
        if sst > 0.0:
            out["rrse"] = math.sqrt(sse / sst)
            out["r2"] = 1.0 - sse / sst
            out["fit"] = 100.0 * (1.0 - out["rrse"])
    if n > 2 and np.all(np.isfinite(yhat)) and np.ptp(y) > 0 and np.ptp(yhat) > 0:
        rho, p = stats.spearmanr(y, yhat)
        out["spearman"], out["spearman_p"] = float(rho), float(p)
    return out


def metrics_frame(
    predictions: pl.DataFrame,
    by: Sequence[str],
    actual: str = "actual",
    predicted: str = "predicted",
) -> pl.DataFrame:
    """Metrics of :func:`regression_metrics` for every group of a predictions table.

    Parameters
    ----------
    predictions : polars.DataFrame
        One row per predicted sample, with the grouping columns and the columns named by
        ``actual`` and ``predicted``.
    by : sequence of str
        Grouping columns, e.g. ``("output", "mode")`` or ``("output", "mode", "episode")``.
        Groups appear in order of first appearance.

    Returns
    -------
    polars.DataFrame
        The grouping columns followed by :data:`METRIC_COLUMNS`, one row per group.
    """
    by = list(by)
    rows: list[dict] = []
    if predictions.height:
        groups = predictions.group_by(by, maintain_order=True).agg(
            pl.col(actual).alias("_a"), pl.col(predicted).alias("_p")
        )
        for row in groups.iter_rows(named=True):
            m = regression_metrics(np.asarray(row["_a"], dtype=float), np.asarray(row["_p"], dtype=float))
            rows.append({**{k: row[k] for k in by}, **m})
    schema = {k: predictions.schema[k] for k in by} | _METRIC_SCHEMA
    return pl.DataFrame(rows, schema=schema, orient="row") if rows else pl.DataFrame(schema=schema)
