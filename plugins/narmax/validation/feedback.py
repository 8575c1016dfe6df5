"""The closed-loop check of ``narmax.ope`` on a candidate table: a Granger test per input.

The candidate table holds lagged copies of the inputs and outputs (``cmd_v(k-1)``, ``odom_v(k-2)``)
at each row ``k`` of an episode, and each output itself at ``k``. From them this module rebuilds
each variable's series by position in its episode (``u(k-j)`` on row ``k`` is ``u`` at position
``k - j``), and tests each input ``u`` at every position ``p`` (:func:`~plugins.narmax.validation.
closed_loop.granger_feedback`):

- restricted model: every input at ``p-1 .. p-L`` (the inputs' own past);
- full model: plus every output at ``p-s .. p-L``, with ``s = 0`` when the candidates have no
  input at lag 0 (a command acts from the next step on, so the output at ``p`` was measured before
  the command of ``p`` was given, and a controller reads it), else ``s = 1``;

``L`` is the candidate set's largest lag (at least 1). The test is linear in the lagged values.
An input is reported when the outputs' past explains at least ``threshold`` of what its own past
leaves unexplained *and* the F-test rejects "no feedback" at level ``alpha``; the first guards
against warnings on huge tables where a negligible effect is significant, the second against
noise on short ones.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import polars as pl

from plugins.narmax.terms import parse_term
from plugins.narmax.validation.closed_loop import FeedbackShare, granger_feedback

ALPHA = 1e-3  # the F-test's level: a rare false alarm on open-loop data


def _pieces(names: list[str], variables: set[str]) -> dict[str, list[tuple[str, int]]]:
    """For each variable, the (candidate column, lag) pairs that hold a lagged copy of it."""
    out: dict[str, list[tuple[str, int]]] = {}
    for name in names:
        factors = parse_term(name)
        if len(factors) == 1 and factors[0].power == 1 and factors[0].name in variables:
            out.setdefault(factors[0].name, []).append((name, factors[0].lag))
    return out


def _series(frame: pl.DataFrame, pieces: Mapping[str, list[tuple[str, int]]], episode: str) -> pl.DataFrame:
    """One row per (episode, position) with every variable's value there (null where no copy reaches)."""
    ep = pl.col(episode).cast(pl.String).alias("__ep")
    parts = {v: pl.concat([frame.select(ep, (pl.col("k") - lag).alias("__p"), pl.col(c).cast(pl.Float64).alias(v))
                           for c, lag in cols]).unique(subset=["__ep", "__p"], keep="first")
             for v, cols in pieces.items()}
    keys = pl.concat([p.select("__ep", "__p") for p in parts.values()]).unique()
    for part in parts.values():
        keys = keys.join(part, on=["__ep", "__p"], how="left")
    return keys.sort("__ep", "__p")


def _lagged(series: pl.DataFrame, variables: list[str], lags: range) -> np.ndarray:
    """(rows, len(variables) * len(lags)) values at ``position - lag``, within episodes (NaN where absent)."""
    cols = []
    for lag in lags:
        shifted = series.select("__ep", (pl.col("__p") + lag).alias("__p"), *variables)
        joined = series.select("__ep", "__p").join(shifted, on=["__ep", "__p"], how="left", maintain_order="left")
        cols.append(joined.select(variables).fill_null(np.nan).to_numpy().astype(np.float64))
    return np.hstack(cols) if cols else np.empty((series.height, 0))


def granger_check(frame: pl.DataFrame | pl.LazyFrame, meta: Mapping, threshold: float, *, alpha: float = ALPHA,
                  max_rows: int = 200_000) -> list[FeedbackShare]:
    """Inputs whose past outputs predict them beyond their own past (see the module docstring).

    ``frame`` is a candidate table (``episode``, ``k``, the outputs, the candidates) and ``meta``
    its metadata (``inputs``, ``outputs``, ``candidates``, ``max_lag``, ``input_lags``). At most
    ``max_rows`` evenly spaced positions are tested. Inputs without a lagged copy among the
    candidates, or a table without outputs, give nothing.
    """
    inputs, outputs = list(meta.get("inputs") or ()), list(meta.get("outputs") or ())
    episode = meta.get("episode", "episode")
    names = list(meta.get("candidates") or ())
    pieces = _pieces(names, set(inputs) | set(outputs))
    for y in outputs:
        pieces.setdefault(y, []).append((y, 0))
    columns = frame.collect_schema().names()
    pieces = {v: [(c, lag) for c, lag in cols if c in columns] for v, cols in pieces.items()}
    pieces = {v: cols for v, cols in pieces.items() if cols}
    tested = [u for u in inputs if u in pieces]
    seen = [y for y in outputs if y in pieces]
    if not tested or not seen or "k" not in columns:
        return []
    wanted = [c for c in dict.fromkeys([episode, "k", *(c for cols in pieces.values() for c, _ in cols)]) if c in columns]
    frame = frame.select(wanted)
    frame = frame.collect() if isinstance(frame, pl.LazyFrame) else frame
    series = _series(frame.with_columns(pl.lit("0").alias(episode)) if episode not in frame.columns else frame,
                     pieces, episode)
    order = max(int(meta.get("max_lag") or 1), 1)
    first = 1 if 0 in (meta.get("input_lags") or ()) else 0
    own = _lagged(series, tested, range(1, order + 1))
    past = _lagged(series, seen, range(first, order + 1))
    step = max(1, int(np.ceil(series.height / max_rows)))
    out = []
    for u in tested:
        share = granger_feedback(u, series[u].fill_null(np.nan).to_numpy()[::step], own[::step], past[::step])
        if share is not None and share.explained >= threshold and (share.p_value or 0.0) < alpha:
            out.append(share)
    return out
