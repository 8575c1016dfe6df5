"""The joint free-run (simulation) error of a coupled model set, and what is built on it alone.

:class:`FreeRunScorer` holds the training data's segments (``training_segments``, rebuilt from a
``narmax.regressors`` table) and the R factor of the candidate matrix; it fits any structure by
least squares (exact, from the factor) and scores it by one free run of the whole model set over
all segments at once, each reset from real data at its start. The joint error is the sum over
outputs of the free-run mean squared error divided by the output's variance (so outputs in metres
and radians weigh alike); a diverging run scores infinity. Many structures are scored side by side
in one compiled loop (:meth:`FreeRunScorer.batch_errors`). With folds, a segment's coefficients come
from the other folds' rows (:func:`fold_factors`). :func:`refine_coefficients` refines all
coefficients together on the simulation residuals (``scipy.optimize.least_squares``), kept only
when they lower the error.

The searches over structures that use it are ``greedy_search`` (from each output's first path
term) and ``add_prune_search`` (from a given model); the strategy that runs them is
``identification/simulation_search.py``, and the held-out folds are in ``held_out``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.narmax.basis.functions import META_KEY, CandidateFunctions
from plugins.narmax.estimation.least_squares import LeastSquares, least_squares
from plugins.narmax.estimation.r_factor import r_factor
from plugins.narmax.model import Model
from plugins.narmax.simulation.prediction import (
    VECTORISE_ABOVE,
    Segments,
    compile_free_run,
    free_run,
    segments_from_frame,
    set_functions,
    set_max_lag,
    variables,
    with_functions,
)
from plugins.narmax.terms import parse_term


def training_segments(
    df: pl.DataFrame, candidates: Sequence[str], outputs: Sequence[str], functions: Mapping[str, str] | None = None,
    episode: str = "episode",
) -> Segments:
    """The training episodes' time series, rebuilt from a ``narmax.regressors`` table.

    The column of a single lagged variable ``x(k-j)`` at row ``k`` is ``x`` at step
    ``k - j``; the outputs' own columns are their values at ``k``. Every variable the
    candidates use is rebuilt this way (the candidate functions from their arguments
    later); gaps split the episodes into segments.
    """
    fns = CandidateFunctions.parse(functions)
    where: dict[str, list[tuple[str, int]]] = {y: [(y, 0)] for y in outputs}
    for c in candidates:
        factors = parse_term(c)
        if len(factors) == 1 and factors[0].power == 1 and factors[0].name not in fns.exprs:
            where.setdefault(factors[0].name, []).append((c, factors[0].lag))
    missing = [a for a in fns.arguments if a not in where]
    if missing:
        raise InputError(f"free-run selection needs the candidate functions' argument(s) {', '.join(missing)} "
                         "among the inputs or outputs", source="regressor table")
    ep = df.get_column(episode) if episode in df.columns else pl.Series(episode, np.zeros(df.height, np.int64))
    k = df.get_column("k").to_numpy()
    parts = []
    for var, cols in where.items():
        for col, lag in cols:
            parts.append(pl.DataFrame({"episode": ep, "pos": k - lag, "var": var, "value": df.get_column(col)}))
    long = pl.concat(parts).unique(["episode", "pos", "var"], keep="first", maintain_order=True)
    wide = long.pivot(on="var", index=["episode", "pos"], values="value").sort(["episode", "pos"], maintain_order=True)
    seg, _ = segments_from_frame(wide, list(where), "episode", position="pos")
    return seg


@dataclass
class FreeRunScorer:
    """The scorer of simulation-error searches over a coupled model set (and its log of evaluations)."""

    R: np.ndarray  # R factor of [X Y] (inner products of the candidate matrix)
    candidates: list[str]
    outputs: list[str]
    n_samples: int
    seg: Segments
    meta: dict
    loop: Mapping[str, Model] = field(default_factory=dict)  # fixed models closing the loop (e.g. a controller)
    fold_R: list[np.ndarray] | None = None  # per fold: R factor of the rows of the *other* folds
    fold_of: np.ndarray | None = None  # (n_segments,) each segment's fold
    evaluations: int = 0
    log: list[dict] = field(default_factory=list)
    _theta: dict[tuple, np.ndarray] = field(default_factory=dict, repr=False)

    def least_squares(self, terms: Mapping[str, Sequence[str]]) -> dict[str, LeastSquares]:
        """Least-squares fit of each output's terms (one-step, exact, from the R factor)."""
        index = {c: i for i, c in enumerate(self.candidates)}
        m = len(self.candidates)
        return {
            out: least_squares(self.R[:, :m], self.R[:, m + j], [index[t] for t in terms[out]], self.n_samples)
            for j, out in enumerate(self.outputs)
        }

    def theta(self, output: str, terms: Sequence[str], fold: int | None = None) -> np.ndarray:
        """Least-squares coefficients of one output's terms, on all rows or without ``fold``'s (cached)."""
        key = (output, tuple(terms), fold)
        if key not in self._theta:
            R = self.R if fold is None or self.fold_R is None else self.fold_R[fold]
            index = {c: i for i, c in enumerate(self.candidates)}
            m, j = len(self.candidates), self.outputs.index(output)
            A = R[:, [index[t] for t in terms]]
            scale = np.linalg.norm(A, axis=0)
            scale[scale == 0] = 1.0
            self._theta[key] = np.linalg.lstsq(A / scale, R[:, m + j], rcond=None)[0] / scale
        return self._theta[key]

    def fit(self, terms: Mapping[str, Sequence[str]]) -> dict[str, Model]:
        """The model set with each output's least-squares coefficients."""
        return {
            out: Model(out, tuple(terms[out]), ls.theta, ls.std_errors, meta=self.meta)
            for out, ls in self.least_squares(terms).items()
        }

    def error(self, models: Mapping[str, Model]) -> float:
        """Joint free-run error: sum over outputs of MSE / variance over the predicted samples."""
        self.evaluations += 1
        sim = free_run({**models, **self.loop}, self.seg)
        mask = self.seg.valid()
        mask[: set_max_lag(models)] = False
        total = 0.0
        for out in self.outputs:
            real, pred = self.seg.data[out][mask], sim[out][mask]
            if not np.all(np.isfinite(pred)):
                return np.inf
            var = float(np.var(real)) or 1.0
            total += float(np.mean((pred - real) ** 2)) / var
        return total

    def batch_errors(self, trials: Sequence[Mapping[str, Sequence[str]]]) -> np.ndarray:
        """Joint free-run errors of many structures, simulated side by side in one loop.

        Each output's terms over all trials form a pool; trial ``j`` is the pool with
        its own least-squares coefficients and zeros for the terms it lacks. The
        segments are repeated once per trial (columns ``j * n + s``) and one compiled
        free run with per-column coefficients steps them all. With folds, a segment's
        coefficients are fitted on the other folds' rows (cross-validation by episode).
        """
        self.evaluations += len(trials)
        pools = {o: list(dict.fromkeys(t for tr in trials for t in tr[o])) for o in self.outputs}
        K, n, T = len(trials), self.seg.n, self.seg.horizon
        fold_of = self.fold_of if self.fold_of is not None else np.zeros(n, dtype=np.int64)
        folds = [None] if self.fold_R is None else list(range(len(self.fold_R)))
        coefs = {o: np.zeros((K, len(folds), len(pools[o]))) for o in self.outputs}
        for j, tr in enumerate(trials):
            for o in self.outputs:
                pos = [pools[o].index(t) for t in tr[o]]
                for f in folds:
                    coefs[o][j, f or 0, pos] = self.theta(o, tr[o], f)
        seg, names, buffers, lag = self.simulate_pools(pools, coefs, fold_of, K)
        mask = self.seg.valid()
        mask[:lag] = False
        total = np.zeros(K)
        for o in self.outputs:
            real = seg.data[o]
            var = float(np.var(real[mask])) or 1.0
            pred = buffers[names.index(o)].reshape(T, K, n)
            with np.errstate(all="ignore"):
                sq = np.where(mask[:, None, :], (pred - real[:, None, :]) ** 2, 0.0)
                total += sq.sum(axis=(0, 2)) / mask.sum() / var
        return np.where(np.isfinite(total), total, np.inf)

    def simulate_pools(
        self, pools: Mapping[str, list[str]], coefs: Mapping[str, np.ndarray], fold_of: np.ndarray, K: int
    ) -> tuple[Any, list[str], list[np.ndarray], int]:
        """Free-run ``K`` trials side by side in one compiled loop (segments repeated once per trial).

        ``pools[o]`` is output ``o``'s terms over all trials and ``coefs[o]`` their coefficients,
        shaped ``(K, n_folds, len(pools[o]))`` (zeros for a term a trial lacks); segment ``s``
        takes fold ``fold_of[s]``'s coefficients. Fixed loop models (a controller) run with their
        own. Returns the segments with functions, the variable names, the filled buffers (one
        ``(T, K * n)`` array per name) and the first simulated sample.
        """
        models = {o: Model(o, tuple(pools[o]), np.ones(len(pools[o])), meta=self.meta) for o in self.outputs}
        models.update(self.loop)  # fixed models closing the loop run with their own coefficients
        seg = with_functions(models, self.seg)
        lag = set_max_lag(models)
        names = variables(models)
        derived = set(set_functions(models).depending_on(models))
        buffers = []
        for v in names:
            a = np.tile(seg.data[v], (1, K))
            if v in models or v in derived:
                a[lag:] = np.nan
            buffers.append(a)
        c = {o: [coefs[o][:, fold_of, t].reshape(-1) for t in range(len(pools[o]))] for o in self.outputs}
        c.update({o: m.coefficients.tolist() for o, m in self.loop.items()})
        with np.errstate(all="ignore"):
            compile_free_run(models, symbolic=True)(buffers, lag, self.seg.horizon, c)
        return seg, names, buffers, lag

    def score(self, terms: Mapping[str, Sequence[str]]) -> float:
        """The joint free-run error of one structure, as :meth:`batch_errors` scores it."""
        if any(not t for t in terms.values()):
            return np.inf
        return float(self.batch_errors([terms])[0])


#: Joint simulation errors (fractions of the outputs' variances) closer than this are equal: round-off.
ERROR_FLOOR = 1e-12


def refine_coefficients(search: FreeRunScorer, models: Mapping[str, Model], max_nfev: int = 20) -> dict[str, Model]:
    """Step 4: all coefficients refined on the simulation residuals (scipy least_squares, from LS)."""
    from scipy.optimize import least_squares as scipy_lsq

    outs = list(models)
    sizes = [len(models[o].terms) for o in outs]
    x0 = np.concatenate([models[o].coefficients for o in outs])
    mask = search.seg.valid()
    mask[: set_max_lag(models)] = False
    scale = {o: float(np.std(search.seg.data[o][mask])) or 1.0 for o in outs}

    def build(x: np.ndarray) -> dict[str, Model]:
        parts = np.split(x, np.cumsum(sizes)[:-1])
        return {o: models[o].replace(coefficients=p, std_errors=None) for o, p in zip(outs, parts, strict=True)}

    def residuals(x: np.ndarray) -> np.ndarray:
        sim = free_run({**build(x), **search.loop}, search.seg)
        r = np.concatenate([(sim[o][mask] - search.seg.data[o][mask]) / scale[o] for o in outs])
        return np.where(np.isfinite(r), r, 1e6)

    batched = _batched_differences(search, models, outs, sizes, mask, scale)
    fit = scipy_lsq(residuals, x0, method="trf", x_scale="jac", max_nfev=max_nfev * (x0.size + 1), **batched)
    refined = build(fit.x)
    return refined if search.error(refined) < search.error(models) else dict(models)


def _batched_differences(search: FreeRunScorer, models: Mapping[str, Model], outs: list[str], sizes: list[int],
                         mask: np.ndarray, scale: Mapping[str, float]) -> dict:
    """``least_squares``'s ``workers``: the free runs of a finite-difference Jacobian side by side.

    scipy (1.16 and later) hands the ``x0.size`` perturbed coefficient vectors of each Jacobian
    to ``workers(fun, xs)``; they are one structure with ``K`` coefficient sets, so one compiled
    free run steps them all (:meth:`FreeRunScorer.simulate_pools`, segments repeated once per
    set) instead of ``K`` runs one after the other. scipy still chooses the steps and forms the
    differences, so the iterations are its own. Only where a single free run also steps its
    segments on numpy rows (more than ``VECTORISE_ABOVE`` segments) is each set's residual vector
    bit for bit the one ``residuals`` computes (the same operations on the same numbers; tested),
    so elsewhere, or with an older scipy, nothing is passed and the Jacobian is scipy's loop.
    """
    import inspect

    from scipy.optimize import least_squares as scipy_lsq

    if search.seg.n <= VECTORISE_ABOVE or "workers" not in inspect.signature(scipy_lsq).parameters:
        return {}
    n = search.seg.n
    pools = {o: list(models[o].terms) for o in outs}
    fold_of = np.zeros(n, dtype=np.int64)
    cuts = np.cumsum(sizes)[:-1]

    def workers(fun, xs) -> list[np.ndarray]:
        parts = [np.split(np.asarray(x, dtype=np.float64), cuts) for x in xs]
        coefs = {o: np.stack([p[i] for p in parts])[:, None, :] for i, o in enumerate(outs)}
        _, names, buffers, _ = search.simulate_pools(pools, coefs, fold_of, len(parts))
        out = []
        for j in range(len(parts)):
            r = np.concatenate([(buffers[names.index(o)][:, j * n : (j + 1) * n][mask] - search.seg.data[o][mask])
                                / scale[o] for o in outs])
            out.append(np.where(np.isfinite(r), r, 1e6))
        return out

    return {"workers": workers}


def fold_factors(
    df: pl.DataFrame, columns: list[str], seg: Segments, folds: int, episode: str, chunk_rows: int
) -> tuple[list[np.ndarray], np.ndarray]:
    """Episodes dealt to ``folds`` folds in order of appearance; per fold the R factor of the other folds' rows."""
    eps = df.get_column(episode).unique(maintain_order=True).to_list() if episode in df.columns else [0]
    if len(eps) < folds:
        raise InputError(f"cross-validation over {folds} folds needs at least {folds} episodes; the table has "
                         f"{len(eps)}", source="regressor table")
    fold = {e: i % folds for i, e in enumerate(eps)}
    rows = df.get_column(episode).replace_strict(fold, return_dtype=pl.Int64) if episode in df.columns else None
    fold_R = [r_factor(df.filter(rows != f), columns, chunk_rows) for f in range(folds)]
    return fold_R, np.array([fold[e] for e in seg.episode], dtype=np.int64)


def functions_meta(meta: Mapping) -> dict:
    """The shared model-table metadata the free runs need (the candidate functions)."""
    return {META_KEY: dict(meta[META_KEY])} if meta.get(META_KEY) else {}
