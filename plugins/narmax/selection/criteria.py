"""Stopping rules: the model size, from the residuals along one forward (or pruned) path.

:func:`choose_size` applies the rule named by ``criterion``:

* ``n_terms``: exactly ``n_terms`` terms (fewer only when fewer independent
  candidates exist, with a warning).
* ``err_tol``: the smallest model whose unexplained fraction
  ``1 - sum(ERR)`` is at most ``err_tol`` (SysIdentPy's ``err_tol`` is the
  opposite number, ``sum(ERR) >= err_tol``); a warning when ``max_terms``
  terms do not reach it.
* ``aic``, ``bic``, ``fpe``, ``lilc``: the information criterion's global
  minimum over sizes ``1..max_terms``; a warning when the minimum is at
  ``max_terms`` itself (the true minimum may lie beyond it).

The information criteria:

Every criterion is ``n ln(sigma2_k) + penalty(k, n)`` with
``sigma2_k = rss_k / n`` the residual variance after ``k`` terms (the same
formulas as SysIdentPy and Billings 2013, section 3.6):

========  ===========================================
``aic``   ``2 k``
``bic``   ``k ln n``
``fpe``   ``n ln((n + k) / (n - k))``  (infinite for k >= n)
``lilc``  ``2 k ln ln n``
========  ===========================================

Residuals below the round-off level of the computation (relative residual
norm ``sqrt(n) * M * eps``) are indistinguishable, so ``rss`` is floored
there: an exact noise-free fit then stops at the true model instead of
chasing ``ln`` of round-off with spurious terms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plugins.narmax.types import Rules

CRITERIA = ("aic", "bic", "fpe", "lilc")
STOPPING_RULES = ("err_tol", "n_terms", *CRITERIA)


def rss_floor(yy: float, n_samples: int, n_candidates: int) -> float:
    """The residual sum of squares below which differences are round-off."""
    rel = np.sqrt(max(n_samples, 1)) * max(n_candidates, 1) * np.finfo(np.float64).eps
    return float(yy) * rel * rel


def penalty(name: str, k: np.ndarray, n: int) -> np.ndarray:
    """The criterion's model-size penalty for ``k`` terms and ``n`` samples."""
    k = np.asarray(k, dtype=np.float64)
    if name == "aic":
        return 2.0 * k
    if name == "bic":
        return k * np.log(n)
    if name == "lilc":
        with np.errstate(divide="ignore"):  # n = 1: ln ln 1 = -inf, a degenerate but defined penalty
            return 2.0 * k * np.log(np.log(n))
    if name == "fpe":
        with np.errstate(divide="ignore", invalid="ignore"):
            out = n * np.log((n + k) / (n - k))
        return np.where(k < n, out, np.inf)
    raise ValueError(f"criterion must be one of {', '.join(CRITERIA)}. Got {name!r}")


def criterion_values(
    name: str, rss: np.ndarray, n_samples: int, yy: float, n_candidates: int, k: np.ndarray | None = None
) -> np.ndarray:
    """Criterion values for models of ``k`` terms (default ``1..len(rss)``) with residuals ``rss``."""
    rss = np.asarray(rss, dtype=np.float64)
    if k is None:
        k = np.arange(1, rss.size + 1)
    floor = max(rss_floor(yy, n_samples, n_candidates), np.finfo(np.float64).tiny)
    e_var = np.maximum(rss, floor) / n_samples
    return n_samples * np.log(e_var) + penalty(name, k, n_samples)


@dataclass(frozen=True)
class SizeChoice:
    """The model size a stopping rule chose, its criterion value (information criteria only), and warnings."""

    k: int
    value: float | None = None
    warnings: list[str] = field(default_factory=list)


def choose_size(
    rules: Rules,
    rss: np.ndarray,
    n_samples: int,
    yy: float,
    n_candidates: int,
    *,
    depth: int,
    output: str = "y",
) -> SizeChoice:
    """The number of terms the rule ``rules.criterion`` keeps, given the best residual per size.

    Parameters
    ----------
    rules : Rules
        ``criterion`` (one of :data:`STOPPING_RULES`), and ``max_terms``, ``n_terms``, ``err_tol``
        (see the module docstring); the pruning and alias rules are not read here
    rss : ndarray, shape (k_max,), the residual sum of squares of the best model of each size ``1..k_max``
    n_samples : int, rows of the data
    yy : float, the output's energy ``y'y``
    n_candidates : int, the number of candidates (sets the round-off floor of the criteria)
    depth : int, the size the forward pass was asked to reach
    output : the output's name, for the warnings
    """
    criterion, max_terms, n_terms, err_tol = rules.criterion, rules.max_terms, rules.n_terms, rules.err_tol
    k_max = int(np.asarray(rss).size)
    if k_max == 0:
        return SizeChoice(0)
    if criterion == "n_terms":
        if n_terms is None:
            raise ValueError("criterion 'n_terms' needs n_terms >= 1. Got None")
        k = min(n_terms, k_max)
        warnings = [] if k == n_terms else [
            f"output {output!r}: only {k_max} independent candidates, fewer than n_terms={n_terms}"
        ]
        return SizeChoice(k, None, warnings)
    if criterion == "err_tol":
        reached = np.flatnonzero(rss <= err_tol * yy)
        if reached.size:
            return SizeChoice(int(reached[0]) + 1)
        return SizeChoice(k_max, None, [
            f"output {output!r}: err_tol={err_tol} not reached with {k_max} terms "
            f"(unexplained {rss[-1] / yy:.3g}); raise max_terms (now {max_terms}) or err_tol"
        ])
    values = criterion_values(criterion, rss, n_samples, yy, n_candidates)
    k = int(np.argmin(values)) + 1
    warnings = []
    if k == depth and depth < n_candidates and depth == max_terms:
        warnings.append(
            f"output {output!r}: {criterion} is still falling at max_terms={max_terms}; "
            "the minimum may lie beyond it, raise max_terms"
        )
    return SizeChoice(k, float(values[k - 1]), warnings)
