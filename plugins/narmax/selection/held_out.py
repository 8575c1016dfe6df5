"""Model choice by held-out simulation: candidate models scored by their free run on data they were not fitted to.

What a practitioner does by hand (issue 21): fit on part of the data, simulate the rest, keep
the model that simulates best. Here:

1. **Folds.** The training rows are dealt into ``folds`` parts: whole episodes (in order of
   appearance, episode ``i`` to fold ``i % folds``) when there are at least ``folds`` episodes,
   else contiguous time blocks (each episode cut into ``folds`` blocks of equal length; fold
   ``f`` is block ``f`` of every episode). :func:`make_folds`.
2. **Scoring.** A candidate structure gets, per fold, least-squares coefficients from the rows
   of the other folds (the R factor of those rows; with blocks, the first ``L`` rows after a
   block boundary are left out of the fit of the block before, since their lags read it), and
   is simulated over the held-out fold's segments, each reset from the real data at its start.
   Its score is the free-run mean squared error over every held-out sample divided by the
   output's variance (summed over outputs). Many structures simulate side by side in one
   compiled loop (:func:`fold_errors`).
3. **Diverging runs** are scored, not discarded as infinity: the simulated values are saturated
   at ``ENVELOPE`` standard deviations around the output's mean before the error is taken, so
   a run that diverges later scores better than one that diverges sooner, and a search can
   pass through a diverging partial model (:func:`saturated`).

The generators of candidate structures and the choice rule are in :mod:`choice`; this module
holds the folds and the scoring they share with the simulation-error search.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.narmax.estimation.r_factor import r_factor
from plugins.narmax.selection.free_run_scorer import (
    FreeRunScorer,
    functions_meta,
    training_segments,
)
from plugins.narmax.terms import parse_term

#: Simulated values are saturated this many output standard deviations around the mean before scoring.
ENVELOPE = 10.0
HOLDOUT_MODES = ("auto", "episodes", "blocks")
PIECE = "__held_out_piece"


@dataclass
class Folds:
    """How the training rows are held out: fold per row, fit rows per fold, scoring segments per fold."""

    mode: str  # "episodes" or "blocks"
    n: int
    row_fold: np.ndarray  # per row: the fold that holds it out
    fit_rows: list[np.ndarray]  # per fold: boolean mask of the rows whose R factor fits that fold's coefficients
    seg_fold: np.ndarray  # per scoring segment: its fold
    ranges: list[dict]  # per fold: the episodes and steps it holds (for the model's metadata)


def candidate_lag(candidates: Sequence[str]) -> int:
    """The largest lag of any factor of any candidate."""
    return max((f.lag for c in candidates for f in parse_term(c)), default=0)


def make_folds(
    df: pl.DataFrame, folds: int, mode: str, lag: int, episode: str = "episode", shift: float = 0.0,
) -> tuple[Folds, pl.Series]:
    """Deal a ``narmax.regressors`` table's rows into folds (module docstring, step 1).

    Returns the folds and, per row, the label of the piece (episode, or episode and block) the
    scoring segments are cut by. Raises :class:`InputError` saying what to change when the
    setting cannot work (more folds than episodes, blocks too short for the lags). With blocks,
    ``shift`` (a fraction of a block, 0 <= shift < 1) moves every block boundary later by that
    share of a block; the rows before the first boundary belong to the last fold (a repeat of
    the time-block split with other boundaries, :mod:`repeated_held_out`).
    """
    if mode not in HOLDOUT_MODES:
        raise InputError(f"holdout must be one of {', '.join(HOLDOUT_MODES)}; got {mode!r}", source="narmax.ope")
    if folds < 2:
        raise InputError(f"a held-out choice needs folds >= 2; got {folds}", source="narmax.ope")
    if df.height == 0:
        raise InputError("no training rows: the regressor table is empty", source="regressor table")
    ep = df.get_column(episode) if episode in df.columns else pl.Series(episode, np.zeros(df.height, np.int64))
    labels = ep.unique(maintain_order=True).to_list()
    if mode == "auto":
        mode = "episodes" if len(labels) >= folds else "blocks"
    codes = ep.replace_strict(labels, list(range(len(labels))), return_dtype=pl.Int64).to_numpy()
    k = df.get_column("k").to_numpy() if "k" in df.columns else np.arange(df.height)
    if mode == "episodes":
        if len(labels) < folds:
            raise InputError(
                f"holdout 'episodes' over {folds} folds needs at least {folds} episodes; the table has {len(labels)}: "
                f"lower folds to {max(len(labels), 2)}, or set holdout: blocks to cut each episode into time blocks",
                source="narmax.ope")
        fold = codes % folds
        guard = np.zeros(df.height, dtype=bool)
        piece = ep.cast(pl.String)
    else:
        fold, guard, run = _blocks(codes, k, folds, lag, labels, shift)
        piece = pl.Series(PIECE, [f"{e}#{b}" for e, b in zip(ep.cast(pl.String).to_list(), run.tolist(), strict=True)])
    prev = (fold - 1) % folds
    fit_rows = [(fold != f) & ~(guard & (prev == f)) for f in range(folds)]
    ranges = [_fold_range(labels, codes, k, fold == f) for f in range(folds)]
    return Folds(mode, folds, fold, fit_rows, np.zeros(0, np.int64), ranges), piece


def _blocks(
    codes: np.ndarray, k: np.ndarray, folds: int, lag: int, labels: list, shift: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row: its block's fold (0..folds-1 in time order within its episode, boundaries moved by ``shift`` of a
    block), whether its lags reach the block before, and the index of its contiguous run of one fold."""
    fold = np.zeros(codes.size, dtype=np.int64)
    guard = np.zeros(codes.size, dtype=bool)
    run = np.zeros(codes.size, dtype=np.int64)
    need = 2 * lag + 2
    for c in np.unique(codes):
        rows = np.flatnonzero(codes == c)
        rows = rows[np.argsort(k[rows], kind="stable")]
        n = rows.size
        if n // folds < need:
            raise InputError(
                f"episode {labels[c]!r} has {n} rows: {folds} time blocks would hold {n // folds} each, fewer than "
                f"the {need} a block needs with lags up to {lag}; lower folds (at most {max(n // need, 1)})",
                source="narmax.ope")
        b = (np.arange(n) * folds - int(round(shift * n))) // n % folds
        fold[rows] = b
        start = np.r_[True, b[1:] != b[:-1]]
        first = np.maximum.accumulate(np.where(start, np.arange(n), 0))
        guard[rows] = (np.arange(n) - first < lag) & (first > 0)
        run[rows] = np.cumsum(start) - 1
    return fold, guard, run


def _fold_range(labels: list, codes: np.ndarray, k: np.ndarray, mask: np.ndarray) -> dict:
    """The episodes and step ranges of the rows in ``mask``."""
    out = []
    for c in np.unique(codes[mask]):
        kk = k[mask & (codes == c)]
        out.append({"episode": str(labels[c]), "k_min": int(kk.min()), "k_max": int(kk.max())})
    return {"parts": out}


def held_out_search(
    df: pl.DataFrame, meta: Mapping, outputs: Sequence[str], folds: int, mode: str = "auto",
    episode: str = "episode", chunk_rows: int = 50_000, shift: float = 0.0,
) -> tuple[FreeRunScorer, Folds]:
    """A :class:`FreeRunScorer` whose segments are the held-out pieces, with one R factor per fold."""
    candidates = list(meta["candidates"])
    lag = candidate_lag(candidates)
    f, piece = make_folds(df, folds, mode, lag, episode, shift)
    pdf = df.with_columns(piece.alias(PIECE))
    seg = training_segments(pdf, candidates, outputs, meta.get("functions"), PIECE)
    columns = [*candidates, *outputs]
    R = r_factor(df, columns, chunk_rows)
    fold_R = []
    for f_i in range(f.n):
        rows = df.filter(pl.Series(f.fit_rows[f_i]))
        if rows.height <= len(candidates):
            raise InputError(f"fold {f_i} leaves {rows.height} rows to fit {len(candidates)} candidates; "
                             "lower folds or use fewer candidates", source="narmax.ope")
        fold_R.append(r_factor(rows, columns, chunk_rows))
    fold_of_piece = _piece_folds(pdf, f)
    seg_fold = np.array([fold_of_piece[p] for p in seg.episode], dtype=np.int64)
    f.seg_fold = seg_fold
    search = FreeRunScorer(R, candidates, list(outputs), df.height, seg, functions_meta(meta),
                              fold_R=fold_R, fold_of=seg_fold)
    return search, f


def _piece_folds(pdf: pl.DataFrame, f: Folds) -> dict:
    """The fold of each piece label (every row of a piece is in one fold)."""
    out: dict = {}
    for lab, fo in zip(pdf.get_column(PIECE).to_list(), f.row_fold.tolist(), strict=True):
        out.setdefault(lab, fo)
    return out


def saturated(pred: np.ndarray, mean: float, std: float) -> np.ndarray:
    """Simulated values saturated at ``ENVELOPE`` standard deviations around ``mean`` (NaN counts as the upper edge)."""
    lo, hi = mean - ENVELOPE * std, mean + ENVELOPE * std
    return np.clip(np.nan_to_num(pred, nan=hi, posinf=hi, neginf=lo), lo, hi)


#: Contiguous batches the scored samples are cut into for the standard error of a difference in held-out error.
BATCHES = 20


@dataclass
class Scores:
    """Held-out errors of K trials: pooled ``(K,)``, per fold ``(K, F)``, per batch of contiguous samples ``(K, B)``.

    ``batches[j].sum() == pooled[j]``: each batch holds its samples' share of the pooled error,
    so the difference of two trials' batch rows gives the standard error of their difference
    by batch means (free-run errors are autocorrelated: single samples are not independent).
    """

    pooled: np.ndarray
    per_fold: np.ndarray
    batches: np.ndarray

    def difference(self, i: int, j: int) -> tuple[float, float]:
        """Trial ``i``'s error minus trial ``j``'s, and the standard error of that difference."""
        d = self.batches[i] - self.batches[j]
        if not np.all(np.isfinite(d)):
            return float(self.pooled[i] - self.pooled[j]), 0.0
        return float(d.sum()), float(np.sqrt(d.size) * d.std(ddof=1)) if d.size > 1 else 0.0


def _batch_ids(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Per scored sample (T, n) its batch: contiguous runs of samples within each segment, about BATCHES in all."""
    total = int(mask.sum())
    size = max(int(np.ceil(total / BATCHES)), 1)
    ids = np.full(mask.shape, -1, dtype=np.int64)
    nxt = 0
    for s in range(mask.shape[1]):
        t = np.flatnonzero(mask[:, s])
        if t.size:
            ids[t, s] = nxt + np.arange(t.size) // size
            nxt = int(ids[t, s].max()) + 1
    return ids, nxt


def fold_errors(
    search: FreeRunScorer, trials: Sequence[Mapping[str, Sequence[str]]], lag: int,
    coefficients: Sequence[Mapping[str, np.ndarray] | None] | None = None,
) -> Scores:
    """Saturated free-run errors of many structures on their held-out folds (:class:`Scores`).

    Trial ``j`` simulates each segment with the coefficients of that segment's fold: least
    squares on the other folds' rows (``search.fold_R``), or ``coefficients[j][output]`` of shape
    ``(n_folds, len(terms))`` when given (refined coefficients). With no folds in ``search``,
    one fit on all rows scores every segment. Samples before ``lag`` in each segment are not
    scored, so every trial is judged on the same samples. The error is the sum over outputs of
    the mean squared (saturated) error divided by the output's variance.
    """
    outputs = search.outputs
    n_folds = 1 if search.fold_R is None else len(search.fold_R)
    seg_fold = search.fold_of if search.fold_of is not None else np.zeros(search.seg.n, dtype=np.int64)
    pools = {o: list(dict.fromkeys(t for tr in trials for t in tr[o])) for o in outputs}
    K, n, T = len(trials), search.seg.n, search.seg.horizon
    coefs = {o: np.zeros((K, n_folds, len(pools[o]))) for o in outputs}
    for j, tr in enumerate(trials):
        given = coefficients[j] if coefficients is not None else None
        for o in outputs:
            pos = [pools[o].index(t) for t in tr[o]]
            for f in range(n_folds):
                coefs[o][j, f, pos] = given[o][f] if given is not None else search.theta(o, tr[o],
                                                                                       None if search.fold_R is None else f)
    search.evaluations += K
    seg, names, buffers, start = search.simulate_pools(pools, coefs, seg_fold, K)
    mask = search.seg.valid()
    mask[: max(lag, start)] = False
    ids, n_batches = _batch_ids(mask)
    batch_of = np.zeros((T * n, max(n_batches, 1)))
    flat = ids.reshape(-1)
    batch_of[np.flatnonzero(flat >= 0), flat[flat >= 0]] = 1.0
    fold_of = np.zeros((T * n, n_folds))
    fold_of[np.arange(T * n), np.tile(seg_fold, T)] = 1.0
    fold_of[~mask.reshape(-1)] = 0.0
    counts = fold_of.sum(axis=0)
    total = max(float(counts.sum()), 1.0)
    per_fold = np.zeros((K, n_folds))
    batches = np.zeros((K, batch_of.shape[1]))
    for o in outputs:
        real = seg.data[o]
        vals = real[mask]
        mean, std = float(vals.mean()), float(vals.std()) or 1.0
        pred = saturated(buffers[names.index(o)].reshape(T, K, n), mean, std)
        with np.errstate(all="ignore"):
            sq = np.where(mask[:, None, :], (pred - real[:, None, :]) ** 2, 0.0) / std**2  # (T, K, n)
        sq = sq.transpose(1, 0, 2).reshape(K, T * n)
        per_fold += (sq @ fold_of) / np.maximum(counts, 1)
        batches += (sq @ batch_of) / total
    return Scores(batches.sum(axis=1), per_fold, batches)
