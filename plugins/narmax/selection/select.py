"""One output's selection: from a candidate matrix (or its R factor) to selected terms and coefficients.

The whole identification runs on the R factor of a QR of ``[X Y]`` (all
outputs at once), built chunk by chunk (``estimation/tsqr.py``): for output ``j`` the
pair ``A = R[:, :M]``, ``b = R[:, M + j]`` has exactly the inner products of
``X`` and ``y_j`` (the rows of ``R`` below ``M`` hold the part of ``y_j``
outside the span of ``X``). A forward pass (``frols.py``) up to the largest
size needed gives the ERR of every term and the residual after every step;
a stopping rule (``criteria.py``) picks the size; optional backward
elimination (``pruning.py``) offers a second subset per size; least squares
(``estimation/least_squares.py``) on the chosen original columns gives the coefficients and their standard
errors.

Stopping rules (``criterion``: ``n_terms``, ``err_tol``, ``aic``, ``bic``,
``fpe``, ``lilc``) are defined and documented in ``criteria.py``.

:func:`select_model` runs one output through named steps, each testable
alone: :func:`check_rules`, ``scaling.scale_problem``, :func:`forward_pass`,
:func:`best_subsets` (pruning), ``criteria.choose_size`` (the stopping rule),
:func:`refit` and :func:`unscaled_selection`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import polars as pl

from plugins.narmax.estimation.least_squares import LeastSquares, least_squares
from plugins.narmax.selection.criteria import (
    CRITERIA,
    STOPPING_RULES,
    SizeChoice,
    choose_size,
    criterion_values,
)
from plugins.narmax.selection.frols import ALIAS_TOL, ForwardPath, forward_select
from plugins.narmax.selection.pruning import BackwardStep, backward_eliminate
from plugins.narmax.selection.scaling import Scaled, scale_problem
from plugins.narmax.types import DEFAULT_RULES, Rules, Selection

PRUNING = ("none", "backward")


def select_model(
    A: np.ndarray,
    b: np.ndarray,
    names: Sequence[str],
    n_samples: int,
    *,
    output: str = "y",
    rules: Rules = DEFAULT_RULES,
    norms2: np.ndarray | None = None,
) -> Selection:
    """Select terms and estimate coefficients for one output.

    The steps, each a function of its own: check the rules, scale
    (:func:`~plugins.narmax.selection.scaling.scale_problem`), the forward pass
    (:func:`forward_pass`), pruning (:func:`best_subsets`), the stopping rule
    (:func:`~plugins.narmax.selection.criteria.choose_size`), the refit
    (:func:`refit`) and the results in the data's units (:func:`unscaled_selection`).

    Parameters
    ----------
    A : ndarray, shape (p, M)
        Candidate columns or the R factor's candidate block.
    b : ndarray, shape (p,)
        The output, or its column of the R factor.
    names : the M candidate term names
    n_samples : int, rows of the data behind ``A`` (for criteria and standard errors)
    rules : Rules
        The stopping rule and its parameters, pruning, the alias tolerance (see the module docstring)
    norms2 : ndarray, shape (M,), optional
        ``A``'s squared column norms when the caller has them (saves a pass over ``A``)

    Returns
    -------
    Selection
    """
    check_rules(rules.criterion, rules.prune, rules.n_terms)
    problem = scale_problem(A, b, norms2)
    depth = forward_depth(rules.criterion, rules.n_terms, rules.max_terms, rules.prune, len(names))
    fwd = forward_pass(problem, depth, criterion=rules.criterion, err_tol=rules.err_tol, prune=rules.prune,
                       alias_tol=rules.alias_tol)
    subsets = best_subsets(problem, fwd, rules.prune)
    size = choose_size(rules, subsets.rss, n_samples, fwd.yy, len(names), depth=depth, output=output)
    fit = refit(problem, fwd, subsets, size.k, n_samples, alias_tol=rules.alias_tol)
    return unscaled_selection(problem, names, n_samples, fwd, subsets, size, fit, output=output)


def check_rules(criterion: str, prune: str, n_terms: int | None) -> None:
    """Step 1: the stopping rule and pruning are known, and ``n_terms`` is set when the rule needs it."""
    if criterion not in STOPPING_RULES:
        raise ValueError(f"criterion must be one of {', '.join(STOPPING_RULES)}. Got {criterion!r}")
    if prune not in PRUNING:
        raise ValueError(f"prune must be one of {', '.join(PRUNING)}. Got {prune!r}")
    if criterion == "n_terms" and (n_terms is None or n_terms < 1):
        raise ValueError(f"criterion 'n_terms' needs n_terms >= 1. Got {n_terms}")


def forward_depth(criterion: str, n_terms: int | None, max_terms: int, prune: str, n_candidates: int) -> int:
    """How many terms the forward pass selects: what the rule can choose, and what pruning starts from.

    ``n_terms`` needs only ``n_terms`` steps, unless pruning follows (it prunes down from
    ``max(n_terms, max_terms)``); every other rule looks at sizes up to ``max_terms``.
    """
    if criterion == "n_terms":
        depth = max(n_terms, max_terms) if prune == "backward" else n_terms
    else:
        depth = max_terms
    return min(depth, n_candidates)


def forward_pass(problem: Scaled, depth: int, *, criterion: str, err_tol: float, prune: str,
                 alias_tol: float = ALIAS_TOL) -> ForwardPath:
    """Step 3: FROLS up to ``depth`` terms; ``err_tol`` stops it early only when no pruning needs the rest."""
    early = err_tol if criterion == "err_tol" and prune == "none" else None
    return forward_select(problem.A, problem.b, depth, err_tol=early, alias_tol=alias_tol, norms2=problem.norms2)


@dataclass(frozen=True)
class Subsets:
    """Per model size ``k`` (index ``k - 1``): the best subset found, its residual, and whether pruning found it."""

    rss: np.ndarray  # (k_max,) residual sum of squares of the best subset of each size
    terms: list[tuple[int, ...]]  # the best subset of each size (candidate indices)
    from_backward: np.ndarray  # (k_max,) bool: the subset came from backward elimination
    backward: list[BackwardStep]  # the backward path itself (empty without pruning)


def best_subsets(problem: Scaled, fwd: ForwardPath, prune: str) -> Subsets:
    """Step 4: per size, the forward prefix, or the backward-elimination subset where it fits strictly better.

    "Strictly" is a relative margin of 1e-12, so round-off never swaps an equal subset in.
    """
    k_fwd = fwd.selected.size
    rss = fwd.rss.copy()
    terms: list[tuple[int, ...]] = [tuple(fwd.selected[: k + 1]) for k in range(k_fwd)]
    from_backward = np.zeros(k_fwd, dtype=bool)
    back = backward_eliminate(problem.A, problem.b, fwd.selected, min_terms=1) if prune == "backward" and k_fwd > 1 else []
    for st in back:
        k = len(st.kept) - 1
        if st.rss < rss[k] * (1 - 1e-12):
            rss[k], terms[k], from_backward[k] = st.rss, st.kept, True
    return Subsets(rss, terms, from_backward, back)


@dataclass(frozen=True)
class Refit:
    """The chosen terms in ERR order, their ERR, and their least-squares fit (in the scaled units)."""

    selected: np.ndarray  # (k,) candidate indices
    err: np.ndarray  # (k,)
    fit: LeastSquares
    backward: bool  # the subset came from backward elimination


def refit(problem: Scaled, fwd: ForwardPath, subsets: Subsets, k: int, n_samples: int, *,
          alias_tol: float = ALIAS_TOL) -> Refit:
    """Step 6: least squares on the chosen ``k`` terms.

    A prefix of the forward pass reuses that pass's QR (FROLS's back-substitution); a pruned
    subset is first ordered by ERR among itself (a forward pass restricted to it), then fitted.
    """
    backward = bool(k and subsets.from_backward[k - 1])
    if not backward:
        return Refit(fwd.selected[:k], fwd.err[:k], fwd.least_squares(k, n_samples), False)
    chosen = subsets.terms[k - 1]
    ordered = forward_select(problem.A, problem.b, len(chosen), allowed=chosen, alias_tol=alias_tol)
    return Refit(ordered.selected, ordered.err, least_squares(problem.A, problem.b, ordered.selected, n_samples), True)


def unscaled_selection(problem: Scaled, names: Sequence[str], n_samples: int, fwd: ForwardPath, subsets: Subsets,
                       size: SizeChoice, fit: Refit, *, output: str) -> Selection:
    """Step 7: the :class:`Selection` in the data's units: coefficients, residuals, criterion path, aliases, and
    the warnings (an identically zero output, then the stopping rule's)."""
    zero = [f"output {output!r} is identically zero: the model has no terms"] if fwd.stop == "zero_output" else []
    y2, shift = problem.rss_factor, problem.criterion_shift(n_samples)
    path = _path_rows(output, names, n_samples, fwd, subsets.backward, fwd.yy, size.k, fit.backward)
    for row in path:
        row["rss"] *= y2
        for c in CRITERIA:
            row[c] += shift
    col_scale = problem.col_scale
    aliases = [
        {
            "output": output,
            "term": names[a.candidate],
            "alias_of": None if a.alias_of is None else names[a.alias_of],
            "combination": _combination(
                {i: c * col_scale[a.candidate] / col_scale[i] for i, c in a.combination.items()}, names
            ),
            "step": a.step,
        }
        for a in fwd.aliases
    ]
    return Selection(
        output=output,
        terms=[names[i] for i in fit.selected],
        err=np.asarray(fit.err),
        coefficients=problem.coefficients(fit.fit.theta, fit.selected),
        std_errors=problem.coefficients(fit.fit.std_errors, fit.selected),
        rss=fit.fit.rss * y2,
        sigma2=fit.fit.sigma2 * y2,
        n_samples=n_samples,
        criterion_value=None if size.value is None else size.value + shift,
        chosen_from="backward" if fit.backward else "forward",
        stop=fwd.stop,
        yy=fwd.yy * y2,
        path=path,
        aliases=aliases,
        warnings=[*zero, *size.warnings],
    )


def _combination(combo: dict[int, float], names: Sequence[str]) -> str:
    """``0.1*1 + 0.025*d(k-1) - 0.25*alpha(k)``: an alias as a combination of chosen terms."""
    text = ""
    for j, c in combo.items():
        mag = f"{abs(c):.6g}*{names[j]}"
        text += (("-" if c < 0 else "") + mag) if not text else (f" - {mag}" if c < 0 else f" + {mag}")
    return text or "0"


def _path_rows(output, names, n_samples, fwd, back, yy, k_star, backward_chosen) -> list[dict]:
    """The criterion path: one row per forward step and per backward removal."""
    rows: list[dict] = []
    for k in range(fwd.selected.size):
        rows.append(
            {
                "output": output,
                "pass": "forward",
                "step": k + 1,
                "n_terms": k + 1,
                "term": names[fwd.selected[k]],
                "err": float(fwd.err[k]),
                "cumulative_err": float(1.0 - fwd.rss[k] / yy),
                "rss": float(fwd.rss[k]),
                "selected": bool(k + 1 == k_star and not backward_chosen),
            }
        )
    for i, st in enumerate(back):
        rows.append(
            {
                "output": output,
                "pass": "backward",
                "step": i + 1,
                "n_terms": len(st.kept),
                "term": names[st.removed],
                "err": None,
                "cumulative_err": float(1.0 - st.rss / yy),
                "rss": float(st.rss),
                "selected": bool(len(st.kept) == k_star and backward_chosen),
            }
        )
    if rows:
        rss = np.array([r["rss"] for r in rows])
        k = np.array([r["n_terms"] for r in rows])
        for c in CRITERIA:
            vals = criterion_values(c, rss, n_samples, yy, len(names), k=k)
            for r, v in zip(rows, vals, strict=True):
                r[c] = float(v)
    return rows


PATH_SCHEMA = {
    "output": pl.String,
    "pass": pl.String,
    "step": pl.Int64,
    "n_terms": pl.Int64,
    "term": pl.String,
    "err": pl.Float64,
    "cumulative_err": pl.Float64,
    "rss": pl.Float64,
    "selected": pl.Boolean,
    **{c: pl.Float64 for c in CRITERIA},
}
ALIAS_SCHEMA = {"output": pl.String, "term": pl.String, "alias_of": pl.String, "combination": pl.String, "step": pl.Int64}
