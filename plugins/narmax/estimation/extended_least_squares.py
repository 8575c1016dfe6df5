"""NARMAX noise models: moving-average terms in the one-step residual, by extended least squares.

A NARX fit to data with coloured noise is biased: the noise ``e(k-j)`` that
is still in ``y(k)`` correlates with ``y(k-j)``, so forward selection picks
proxy terms and drops true ones. The NARMAX remedy (Billings 2013, sections
3.6 and 5.3; Billings, Chen and Korenberg 1989) models the residual too::

    y(k) = F_process(y, u lags) + F_noise(e(k-1..n), y, u lags) + e(k)

where ``e`` is the one-step residual of the current model. Extended least
squares, iterative: fit the process (NARX) model; compute its residuals;
add the noise candidates ``e(k-1) .. e(k-n)`` and their products with the
process factors (the degree-1 candidates: every lagged input and output) up
to ``degree``; re-run the whole selection on the augmented candidate set, so
noise terms compete with process terms for every place of the model (not
only a re-estimation after a NARX selection, which keeps the NARX
structure); recompute the residuals; repeat until the coefficients settle.

What this module decides (and docs/identification.md states):

* Residual lags never cross an episode boundary or a row
  ``narmax.regressors`` dropped: a lag that reaches before the start of its
  gap-free run reads ``e = 0`` (the residual's mean and its value when nothing is
  known); every row is kept, so NARX and NARMAX fits use the same samples
  and their criteria compare.
* Between two selections the structure is held and the coefficients are
  re-estimated by plain ELS (least squares with the noise columns rebuilt
  from the latest residuals) until a step is below ``max(tol, INNER * c)``,
  ``c`` the change the last selection made: no point settling a structure
  the next selection may change, and a re-estimation costs one small least
  squares where a selection costs a pass over all candidates.
  Converged: a selection returns the structure it was given and coefficients
  within ``tol`` (relative change, Euclidean norm over the union of terms,
  an absent term counting 0). ``max_iter`` caps selections plus
  re-estimations; the last selection is returned either way, with a warning
  when it did not converge. Selections that alternate between structures
  (one seen before comes back) stop the loop at the cycle's best criterion.
* The residuals of given coefficients solve the causal recursion
  ``e = y - X theta_p - Z(e) theta_n`` (:func:`solve_residuals`: exactly for
  the linear moving average, by converging sweeps for the rest), for
  identification and for validation (:func:`one_step_noise`) alike.

The alternation of selection and estimation is
``identification/noise_model.py``'s (it owns the selections); this module gives it the noise
columns, the residual recursion, the factor update (:func:`extend_r`) and the loop of one output
(:func:`els_iterations`), which receives the selection as a function, so estimation never
imports selection.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from itertools import combinations_with_replacement

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.narmax.model import Model
from plugins.narmax.terms import NOISE, Term, format_term, parse_term
from plugins.narmax.types import NoiseFit, NoiseSettings, Selection


def base_factors(candidates: Sequence[str]) -> list[tuple[str, int]]:
    """The process factors noise terms may multiply: the degree-1 candidates ``name(k-j)``."""
    out = []
    for c in candidates:
        term = parse_term(c)
        if any(f.name == NOISE for f in term):
            raise InputError(
                f"candidate {c!r} reads a variable named {NOISE!r}, which noise models reserve for "
                "the one-step residual: rename that column",
                source="regressor table",
            )
        if len(term) == 1 and term[0].power == 1:
            out.append((term[0].name, term[0].lag))
    return out


def noise_candidates(base: Sequence[tuple[str, int]], lags: int, degree: int) -> list[str]:
    """Names of the noise candidates: monomials up to ``degree`` with at least one ``e(k-j)``.

    Process factors come first in a name (``u(k-1)*e(k-2)``); degree 1 is
    ``e(k-1) .. e(k-lags)``, the linear moving average.
    """
    noise = [(NOISE, j) for j in range(1, lags + 1)]
    pool = [*base, *noise]
    first_noise = len(base)
    names = []
    for d in range(1, degree + 1):
        for combo in combinations_with_replacement(range(len(pool)), d):
            if combo[-1] >= first_noise:  # sorted: the last index is the largest
                names.append(format_term([pool[i] for i in combo]))
    return names


def runs_of(episode: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Start row of each gap-free run (same episode, consecutive ``k``), plus the end: shape (n_runs + 1,).

    Rows are in time order within each episode, as ``narmax.regressors`` writes them.
    """
    if k.size == 0:
        return np.zeros(1, dtype=np.int64)
    new = np.ones(k.size, dtype=bool)
    new[1:] = (episode[1:] != episode[:-1]) | (k[1:] != k[:-1] + 1)
    return np.append(np.flatnonzero(new), k.size).astype(np.int64)


class NoiseColumns:
    """Builds the noise candidate columns of one table from a residual vector.

    The process factor products and the residual lag positions are fixed;
    each :meth:`build` only shifts ``e`` within the gap-free runs and multiplies.
    """

    def __init__(self, df: pl.DataFrame, names: Sequence[str], episode_values: np.ndarray):
        self.names = list(names)
        self._terms = {n: parse_term(n) for n in self.names}
        k = df["k"].to_numpy().astype(np.int64)
        self._runs = runs_of(episode_values, k)
        start = np.repeat(self._runs[:-1], np.diff(self._runs))  # each row's run start
        self._pos = np.arange(k.size) - start  # each row's position in its run
        self._gain: dict[str, np.ndarray | None] = {}
        for n, term in self._terms.items():
            g = None
            for f in term:
                if f.name != NOISE:
                    x = df[format_term([(f.name, f.lag)])].to_numpy().astype(np.float64)
                    x = x if f.power == 1 else x**f.power
                    g = x if g is None else g * x
            self._gain[n] = g

    def lagged(self, e: np.ndarray, lag: int) -> np.ndarray:
        """``e(k - lag)`` per row: 0 before the start of the row's gap-free run."""
        out = np.zeros_like(e)
        out[lag:] = e[:-lag] if lag < e.size else 0.0
        out[self._pos < lag] = 0.0
        return out

    def build(self, e: np.ndarray, names: Sequence[str] | None = None) -> np.ndarray:
        """The columns (all, or those named), shape ``(N, len(names))``, from residuals ``e``."""
        names = self.names if names is None else list(names)
        return noise_columns(e, [self._terms[n] for n in names], [self._gain[n] for n in names], self.lagged)

    def residuals(self, r: np.ndarray, noise: dict[str, float], e: np.ndarray, tol: float) -> np.ndarray:
        """The one-step residuals of a NARMAX model on this table (see :func:`solve_residuals`)."""
        from scipy.signal import lfilter

        def filt(den: np.ndarray, rhs: np.ndarray) -> np.ndarray:
            out = np.empty_like(rhs)
            for a, b in zip(self._runs[:-1], self._runs[1:], strict=True):
                out[a:b] = lfilter([1.0], den, rhs[a:b])
            return out

        terms = {n: self._terms.get(n) or parse_term(n) for n in noise}
        return solve_residuals(r, noise, terms, {n: self._gain.get(n) for n in noise}, self.lagged, filt, e, tol)


def noise_columns(e: np.ndarray, terms: Sequence[Term], gains: Sequence[np.ndarray | None],
                  lagged: Callable[[np.ndarray, int], np.ndarray]) -> np.ndarray:
    """Noise term values: each term's process-factor product (``gain``, None for 1) times its ``e`` lags.

    ``e`` has time along axis 0 (shape ``(N,)`` or ``(T, n)``); the result
    stacks one column per term on a new last axis.
    """
    shifted = {j: lagged(e, j) for j in {f.lag for t in terms for f in t if f.name == NOISE}}
    out = np.empty((*e.shape, len(terms)))
    for i, (term, g) in enumerate(zip(terms, gains, strict=True)):
        col = g
        for f in term:
            if f.name == NOISE:
                x = shifted[f.lag] if f.power == 1 else shifted[f.lag] ** f.power
                col = x if col is None else col * x
        out[..., i] = col
    return out


def solve_residuals(r: np.ndarray, noise: Mapping[str, float], terms: Mapping[str, Term],
                    gains: Mapping[str, np.ndarray | None], lagged: Callable[[np.ndarray, int], np.ndarray],
                    filt: Callable[[np.ndarray, np.ndarray], np.ndarray], e: np.ndarray, tol: float) -> np.ndarray:
    """The residuals ``e = r - sum_i c_i g_i e(k-j_i)...`` of a noise model (``r``: y minus the process part).

    The linear moving-average terms ``c_j e(k-j)`` make an IIR filter
    (``filt(den, rhs)``, ``scipy.signal.lfilter`` per gap-free run), solved
    exactly; the other noise terms (products with process factors, or with
    ``e`` again) are moved to the right-hand side and iterated from ``e``:
    the recursion is causal, so the sweeps converge, at the rate of those
    terms alone. They stop when the largest change is below ``tol / 100`` of
    the residuals' scale, after ``SWEEPS``, or at a non-finite value (a
    non-invertible noise model, whose residuals grow without bound).
    """
    linear: dict[int, float] = {}
    rest: list[str] = []
    for n, c in noise.items():
        t = terms[n]
        if len(t) == 1 and t[0].power == 1:
            linear[t[0].lag] = linear.get(t[0].lag, 0.0) + c
        else:
            rest.append(n)
    den = np.zeros(max(linear, default=0) + 1)
    den[0] = 1.0
    for j, c in linear.items():
        den[j] = c
    solve = (lambda rhs: filt(den, rhs)) if linear else (lambda rhs: rhs)
    if not rest:
        return solve(r)
    coef = np.array([noise[n] for n in rest])
    rest_terms, rest_gains = [terms[n] for n in rest], [gains[n] for n in rest]
    scale = max(float(np.max(np.abs(r))), 1e-300) if r.size else 1.0
    for _ in range(SWEEPS):
        new = solve(r - noise_columns(e, rest_terms, rest_gains, lagged) @ coef)
        step = float(np.max(np.abs(new - e))) if new.size else 0.0
        e = new
        if not np.isfinite(step) or step <= tol * 1e-2 * scale:
            break
    return e


def one_step_noise(noise: Model, y: np.ndarray, process: np.ndarray, data: Mapping[str, np.ndarray], start: int,
                   tol: float = 1e-10) -> np.ndarray:
    """One-step predictions of a NARMAX model on segments: ``y - e`` with ``e`` its recursive residual.

    Arrays are ``(T, n)``: time along axis 0, one gap-free segment per column
    (NaN beyond a segment's end), as :class:`plugins.narmax.simulation.prediction.Segments`
    holds them. ``process`` is the process part's one-step prediction; the
    residual is 0 before ``start`` (the warm-up), as in identification, and
    a noise term's process factor that reaches before the segment start
    reads 0.
    """
    from scipy.signal import lfilter

    pad = ~np.isfinite(process)
    r = np.where(pad, 0.0, y - process)
    r[:start] = 0.0

    def lagged(a: np.ndarray, lag: int) -> np.ndarray:
        out = np.zeros_like(a)
        out[lag:] = a[:-lag] if lag < a.shape[0] else 0.0
        return out

    gains: dict[str, np.ndarray | None] = {}
    for name, term in zip(noise.terms, noise.factors, strict=True):
        g = None
        for f in term:
            if f.name != NOISE:
                x = lagged(np.nan_to_num(data[f.name]), f.lag) ** f.power
                g = x if g is None else g * x
        gains[name] = g
    coef = dict(zip(noise.terms, noise.coefficients.tolist(), strict=True))
    terms = dict(zip(noise.terms, noise.factors, strict=True))
    e = solve_residuals(r, coef, terms, gains, lagged, lambda den, rhs: lfilter([1.0], den, rhs, axis=0),
                        np.zeros_like(r), tol)
    out = y - e
    out[pad] = np.nan
    return out


INNER = 0.1  # re-estimate until the step is this fraction of the last selection's change (see els_iterations)
SWEEPS = 500  # cap on the fixed-point sweeps of one residual computation (see NoiseColumns.residuals)


def extend_r(Q: np.ndarray, R: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """An R factor of ``[W Z]`` from ``W = Q R`` (thin QR): ``[[R, Q^T Z], [0, R_2]]``.

    ``R_2`` is the R of ``Z - Q Q^T Z``, projected out twice (classical
    Gram-Schmidt needs the second pass when ``Z`` is nearly in the span of
    ``Q``, as lagged residuals are of lagged outputs). Its inner products
    are those of ``[W Z]``, which is all forward selection reads.
    """
    C = Q.T @ Z
    Zp = Z - Q @ C
    C2 = Q.T @ Zp
    C += C2
    Zp -= Q @ C2
    R2 = np.linalg.qr(Zp, mode="r")
    top = np.hstack([R, C])
    bottom = np.hstack([np.zeros((R2.shape[0], R.shape[1])), R2])
    return np.vstack([top, bottom])


def els_iterations(start: Selection, y: np.ndarray, X: np.ndarray, candidates: Sequence[str], columns: NoiseColumns,
         select: Callable[[np.ndarray], Selection], noise: NoiseSettings) -> tuple[Selection, NoiseFit]:
    """The ELS loop of one output (see the module docstring), from its NARX selection."""
    index = {c: i for i, c in enumerate(candidates)}

    def design(terms: Sequence[str], e: np.ndarray) -> tuple[np.ndarray, list[str]]:
        proc = [t for t in terms if t in index]
        rest = [t for t in terms if t not in index]
        return np.hstack([X[:, [index[t] for t in proc]], columns.build(e, rest)]), [*proc, *rest]

    def residual(theta: dict[str, float], e: np.ndarray) -> np.ndarray:
        proc = [t for t in theta if t in index]
        r = y - X[:, [index[t] for t in proc]] @ np.array([theta[t] for t in proc])
        return columns.residuals(r, {t: c for t, c in theta.items() if t not in index}, e, noise.tol)

    current = dict(zip(start.terms, start.coefficients, strict=True))
    e = residual(current, np.zeros(y.size))
    iterations = selections = 0
    change, converged, last, cycle = np.inf, False, start, None
    seen: list[tuple[frozenset, Selection]] = []
    while iterations < noise.max_iter and np.all(np.isfinite(e)):
        last = select(columns.build(e))
        iterations, selections = iterations + 1, selections + 1
        theta = dict(zip(last.terms, last.coefficients, strict=True))
        same, change = set(theta) == set(current), _change(theta, current)
        structure = frozenset(theta)
        earlier = [i for i, (s, _) in enumerate(seen) if s == structure]
        if not same and earlier:  # the selections alternate between structures: keep the best of the cycle
            cycle = [sel for _, sel in seen[earlier[0]:]]
            last = min(cycle, key=_score)
            break
        seen.append((structure, last))
        e, current = residual(theta, e), theta
        if not np.all(np.isfinite(e)):
            break  # a non-invertible noise model: its residuals grow without bound (warned below)
        if same and change <= noise.tol:
            converged = True
            break
        # hold the structure: plain ELS re-estimation, until the steps are well below the selection's change
        # (no point settling a structure the next selection may change; the goal tightens as selections settle)
        goal = max(noise.tol, INNER * change)
        while iterations < noise.max_iter:
            A, names = design(list(current), e)
            theta = dict(zip(names, np.linalg.lstsq(A, y, rcond=None)[0], strict=True))
            iterations += 1
            step = _change(theta, current)
            e, current = residual(theta, e), theta
            if step <= goal or not np.all(np.isfinite(e)):
                break
    warnings = _loop_warnings(last, bool(np.all(np.isfinite(e))), cycle, converged, change, noise)
    fit = NoiseFit(iterations, selections, float(change), converged, len(columns.names))
    return replace(last, warnings=warnings), fit


def _loop_warnings(last: Selection, finite: bool, cycle: list[Selection] | None, converged: bool, change: float,
                   noise: NoiseSettings) -> list[str]:
    """The returned selection's warnings, with how the ELS loop failed (diverged, cycled, did not converge)."""
    warnings = list(last.warnings)
    if not finite:
        warnings.append(
            f"output {last.output!r}: the noise model's residuals diverge (a non-invertible noise part); "
            "the last selection is returned unconverged: lower noise_lags or noise_degree"
        )
    elif cycle is not None:
        sets = [set(c.terms) for c in cycle]
        differ = ", ".join(sorted(set.union(*sets) - set.intersection(*sets)))
        warnings.append(
            f"output {last.output!r}: the noise model's selections alternate between {len(cycle)} structures "
            f"(differing in {differ}); kept the one with the lowest criterion, unconverged"
        )
    elif not converged:
        warnings.append(
            f"output {last.output!r}: the noise model did not converge in {noise.max_iter} iterations "
            f"(last relative change {change:.3g} > tol {noise.tol}); raise noise_max_iter or check the data"
        )
    return warnings


def _score(sel: Selection) -> float:
    """A selection's criterion value (lower is better), its residual sum of squares without one."""
    return sel.criterion_value if sel.criterion_value is not None else sel.rss


def _change(new: dict[str, float], old: dict[str, float]) -> float:
    """Relative change of a coefficient vector over the union of terms (absent terms count 0)."""
    keys = set(new) | set(old)
    diff = np.array([new.get(t, 0.0) - old.get(t, 0.0) for t in keys])
    norm = np.linalg.norm([new.get(t, 0.0) for t in keys])
    d = float(np.linalg.norm(diff))
    return d / norm if norm > 0 else (0.0 if d == 0 else np.inf)
