"""Per-term confidence: how often the selection keeps a term on resampled data, and coefficient intervals.

A block bootstrap over the regressor table's rows (issue 21): the resampling units are whole
episodes when there are at least ``UNITS`` of them, else contiguous blocks of rows (each
episode cut into blocks so that there are about ``UNITS`` in all; blocks keep the time
dependence within them). Each unit's R factor is computed once; a resample draws as many
units as there are, with replacement (a fixed seed: the result is reproducible), and its R
factor is the QR of the drawn units' R factors stacked, so a resample costs an
``(units x M) x M`` QR and one selection, never a pass over the data.

On each resample the one-step selection runs again with the stage's rules (criterion,
``max_terms``, pruning). Per term of the returned model:

* ``inclusion``: the fraction of resamples whose selection contains the term;
* ``ci_low``, ``ci_high``: the 2.5 and 97.5 percentiles of its least-squares coefficient,
  the returned structure refitted on each resample (a percentile interval).

For a model chosen by simulation or held-out error, or with a noise model, the inclusion is
that of the one-step rules (what resampling can repeat cheaply); the intervals are those of
the returned structure's least-squares fit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import polars as pl

from plugins.narmax.estimation.least_squares import least_squares
from plugins.narmax.estimation.r_factor import r_factor
from plugins.narmax.estimation.tsqr import combine_r
from plugins.narmax.selection.select import select_model
from plugins.narmax.types import Rules

UNITS = 20
SEED = 0


def resampling_units(df: pl.DataFrame, episode: str = "episode") -> np.ndarray:
    """Per row, its resampling unit (module docstring)."""
    n = df.height
    ep = df.get_column(episode) if episode in df.columns else pl.Series(np.zeros(n, dtype=np.int64))
    labels = ep.unique(maintain_order=True).to_list()
    codes = ep.replace_strict(labels, list(range(len(labels))), return_dtype=pl.Int64).to_numpy()
    if len(labels) >= UNITS:
        return codes
    per = -(-UNITS // len(labels))  # blocks per episode
    units = np.zeros(n, dtype=np.int64)
    for c in range(len(labels)):
        rows = np.flatnonzero(codes == c)
        units[rows] = c * per + np.arange(rows.size) * per // max(rows.size, 1)
    return units


def confidence(
    df: pl.DataFrame, candidates: Sequence[str], final: Mapping[str, Sequence[str]], rules: Rules,
    resamples: int, episode: str = "episode", chunk_rows: int = 50_000,
) -> dict[str, dict[str, np.ndarray]]:
    """Per output of ``final`` (its terms), ``{"inclusion", "ci_low", "ci_high"}`` arrays over those terms."""
    outputs = list(final)
    columns = [*candidates, *outputs]
    units = resampling_units(df, episode)
    ids = np.unique(units)
    factors, rows = [], []
    for u in ids:
        part = df.filter(pl.Series(units == u))
        factors.append(r_factor(part, columns, chunk_rows))
        rows.append(part.height)
    rows = np.array(rows)
    m = len(candidates)
    index = {c: i for i, c in enumerate(candidates)}
    rng = np.random.default_rng(SEED)
    hits = {o: np.zeros(len(final[o])) for o in outputs}
    coefs: dict[str, list[np.ndarray]] = {o: [] for o in outputs}
    known = {o: np.array([t in index for t in final[o]], dtype=bool) for o in outputs}  # noise terms are not
    for _ in range(resamples):
        draw = rng.integers(0, ids.size, ids.size)
        R = combine_r([factors[i] for i in draw])
        n = int(rows[draw].sum())
        for j, o in enumerate(outputs):
            sel = select_model(R[:, :m], R[:, m + j], list(candidates), n, output=o, rules=rules)
            chosen = set(sel.terms)
            hits[o] += np.array([t in chosen for t in final[o]], dtype=float)
            cols = [index[t] for t, ok in zip(final[o], known[o], strict=True) if ok]
            if cols:
                coefs[o].append(least_squares(R[:, :m], R[:, m + j], cols, n).theta)
    out = {}
    for o in outputs:
        k = len(final[o])
        low, high = np.full(k, np.nan), np.full(k, np.nan)
        if coefs[o]:
            draws = np.array(coefs[o])
            low[known[o]], high[known[o]] = np.percentile(draws, 2.5, axis=0), np.percentile(draws, 97.5, axis=0)
        inclusion = np.where(known[o], hits[o] / max(resamples, 1), np.nan)
        out[o] = {"inclusion": inclusion, "ci_low": low, "ci_high": high}
    return out
