"""Simulation-error (free-run) selection: choose the terms by how the models simulate, not predict.

One-step-ahead selection (FROLS/ERR) judges a term by how much it lowers the one-step
residual; on closed-loop or non-polynomial data it picks terms that predict one step
well and simulate badly (issue 12). This module refines the forward pass's result by
the *free-run error over the training episodes*, in the spirit of Piroddi and Spinelli
(2003, simulation error minimisation with pruning) and Farina and Piroddi:

1. **Pool.** The one-step forward pass (``ope.select_from_table``) gives each output its ordered
   path of up to ``max_terms`` terms: the candidates the simulation search considers.
2. **Forward selection by simulation error.** Each output starts from the first term of
   its path; each step adds the pool term (to whichever output) that lowers the *joint*
   simulation error most, while it lowers it by more than ``min_improvement`` of the
   current value (a rule stated in the config).
3. **Pruning.** Each term of every output is tried out; the removal that raises the
   joint simulation error least is made while that rise stays below ``min_improvement``
   of the current value (the rule of step 2 backwards: a term stays only if it is worth
   as much as a term must be worth to enter), until no removal qualifies.
4. **Refinement** (optional). All coefficients are refined together by
   ``scipy.optimize.least_squares`` on the simulation residuals, from the least-squares
   start; kept only when it lowers the simulation error.

Every candidate structure gets least-squares coefficients (exact, from the R factor of
the candidate matrix), then one free run of the whole model set over all training
segments at once (``free_run.free_run``, vectorised across episodes), each reset from
real data at its start. The joint simulation error is the sum over outputs of the
free-run mean squared error divided by the output's variance (so outputs in metres
and radians weigh alike); a diverging run scores infinity. Coupled outputs (d, alpha,
beta) are therefore selected against their joint free run.

Exact: the least-squares coefficients of each structure, the free-run errors. Heuristic:
the search (greedy additions from the one-step path, then greedy removals) explores a
small part of the structures; it can miss a term the forward pass never ranked, and
neither greedy pass is a global optimum.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.narmax.basis.functions import META_KEY, CandidateFunctions
from plugins.narmax.estimation.least_squares import LeastSquares, least_squares
from plugins.narmax.estimation.r_factor import r_factor
from plugins.narmax.model import Model
from plugins.narmax.selection.ope import Selection
from plugins.narmax.simulation.free_run import (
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
class SimulationSearch:
    """The state of one simulation-error search over a coupled model set."""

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


def select_by_simulation(
    search: SimulationSearch,
    paths: Mapping[str, Sequence[str]],
    *,
    max_terms: int = 30,
    min_improvement: float = 0.01,
    prune: bool = True,
) -> tuple[dict[str, list[str]], float]:
    """Steps 2-3 of the module docstring: forward selection from the pool, then pruning.

    Each output starts from the first term of its one-step path. A forward step tries
    every pool term missing from every output and keeps the one that lowers the joint
    simulation error most, while it lowers it by more than ``min_improvement`` (a
    fraction of the current error). Each step scores all its candidate structures in
    one batched free run (:meth:`SimulationSearch.batch_errors`), never one loop per
    candidate.
    """
    terms = {o: list(paths[o][:1]) for o in search.outputs}
    best = search.score(terms)
    search.log.append({"step": "start", "output": None, "term": None, "error": best})
    while sum(len(t) for t in terms.values()) < max_terms * len(terms):
        moves = [(o, t) for o in search.outputs for t in paths[o] if t not in terms[o] and len(terms[o]) < max_terms]
        if not moves:
            break
        trials = [{**terms, o: [*terms[o], t]} for o, t in moves]
        errors = search.batch_errors(trials)
        i = int(np.argmin(errors))
        if not errors[i] < best - _margin(best, min_improvement):
            break
        best, terms = float(errors[i]), trials[i]
        search.log.append({"step": "add", "output": moves[i][0], "term": moves[i][1], "error": best})
    while prune:
        moves = [(o, t) for o in search.outputs for t in terms[o] if len(terms[o]) > 1]
        if not moves:
            break
        trials = [{**terms, o: [x for x in terms[o] if x != t]} for o, t in moves]
        errors = search.batch_errors(trials)
        i = int(np.argmin(errors))
        if not errors[i] <= best + _margin(best, min_improvement):  # a term stays only when worth its keep
            break
        best, terms = float(errors[i]), trials[i]
        search.log.append({"step": "prune", "output": moves[i][0], "term": moves[i][1], "error": best})
    return terms, best


#: Joint simulation errors (fractions of the outputs' variances) closer than this are equal: round-off.
ERROR_FLOOR = 1e-12


def _margin(error: float, min_improvement: float) -> float:
    """How much a term must change the joint error to count (relative, with the round-off floor)."""
    return max(error * min_improvement, ERROR_FLOOR) if np.isfinite(error) else 0.0


def refine_coefficients(search: SimulationSearch, models: Mapping[str, Model], max_nfev: int = 20) -> dict[str, Model]:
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


def _batched_differences(search: SimulationSearch, models: Mapping[str, Model], outs: list[str], sizes: list[int],
                         mask: np.ndarray, scale: Mapping[str, float]) -> dict:
    """``least_squares``'s ``workers``: the free runs of a finite-difference Jacobian side by side.

    scipy (1.16 and later) hands the ``x0.size`` perturbed coefficient vectors of each Jacobian
    to ``workers(fun, xs)``; they are one structure with ``K`` coefficient sets, so one compiled
    free run steps them all (:meth:`SimulationSearch.simulate_pools`, segments repeated once per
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


def _fold_factors(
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


def simulation_selection(
    df: pl.DataFrame,
    meta: Mapping,
    selections: Sequence[Selection],
    *,
    chunk_rows: int = 50_000,
    refine: bool = False,
    episode: str = "episode",
    max_terms: int = 30,
    min_improvement: float = 0.01,
    folds: int = 1,
    loop: Mapping[str, Model] | None = None,
    start: str = "first_term",
) -> tuple[list[Selection], dict]:
    """Re-select one-step ``selections`` (one per output, a coupled set) by the joint free-run error.

    Returns the new selections (``chosen_from = "free_run"``, coefficients by least
    squares or refined) and a summary: the errors of the one-step and the chosen
    structures, the number of free runs, and the search's log.
    """
    candidates = list(meta["candidates"])
    outputs = [s.output for s in selections]
    seg = training_segments(df, candidates, outputs, meta.get(META_KEY), episode)
    columns = [*candidates, *outputs]
    R = r_factor(df, columns, chunk_rows)
    search = SimulationSearch(R, candidates, outputs, df.height, seg, functions_meta(meta), loop=dict(loop or {}))
    clash = sorted(set(search.loop) & set(outputs))
    if clash:
        raise InputError(f"loop models predict {clash}, which this stage identifies", source="loop")
    unknown = sorted({v for m in search.loop.values() for v, _ in m.regressors} - set(seg.data))
    if unknown:
        raise InputError(f"loop models read {unknown}, which the regressor table does not provide", source="loop")
    if folds > 1:
        search.fold_R, search.fold_of = _fold_factors(df, columns, seg, folds, episode, chunk_rows)
    paths = {s.output: [r["term"] for r in s.path if r["pass"] == "forward"] or list(s.terms) for s in selections}
    one_step_error = search.score({s.output: list(s.terms) for s in selections}) if all(s.terms for s in selections) else np.inf
    warnings: list[str] = []
    if start == "one_step" and np.isfinite(one_step_error):
        # imported here: simulation_search builds on this module
        from plugins.narmax.selection.simulation_search import search_from

        found = search_from(search, {s.output: list(s.terms) for s in selections}, paths,
                            max(set_max_lag(search.fit(paths)), 0), min_improvement=min_improvement,
                            max_terms=max_terms)
        terms, warnings = found.terms, found.warnings
        best = search.score(terms)
    else:
        terms, best = select_by_simulation(search, paths, max_terms=max_terms, min_improvement=min_improvement)
    if not best <= one_step_error and np.isfinite(one_step_error):  # never return worse than the one-step choice
        warnings.append(f"the simulation-error search ended worse than the one-step choice ({best:.4g} > "
                        f"{one_step_error:.4g} joint free-run error); returning the one-step model")
        terms, best = {s.output: list(s.terms) for s in selections}, one_step_error
    models = search.fit(terms)
    refined = False
    if refine:
        better = refine_coefficients(search, models)
        refined = better is not models and any(better[o] is not models[o] for o in models)
        models, best = better, search.error(better)
    fits = search.least_squares(terms)
    out = []
    for s in selections:
        m, ls = models[s.output], fits[s.output]
        err_of = {r["term"]: r["err"] for r in s.path if r["pass"] == "forward"}
        out.append(replace(
            s, terms=list(m.terms), coefficients=m.coefficients,
            std_errors=np.full(len(m.terms), np.nan) if refined else ls.std_errors,  # no LS errors for refined ones
            rss=ls.rss, sigma2=ls.sigma2, criterion_value=None,
            err=np.array([err_of.get(t, np.nan) for t in m.terms]), chosen_from="free_run",
            warnings=[*s.warnings, *warnings],
        ))
    summary = {"one_step_error": one_step_error, "free_run_error": best, "free_runs": search.evaluations,
               "refined": refined, "log": search.log}
    return out, summary
