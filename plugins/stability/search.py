"""Counterexample search: points where V-dot > tol that a grid may miss (or confirm).

Local maximisation of V-dot (scipy L-BFGS-B, bounded to the box, a penalty
keeping it out of the exclusion ball and inside a sublevel set when one is
given) from the worst grid points and seeded random starts. A point found is
confirmed with ball arithmetic (:mod:`plugins.stability.arbfn`): it is a
counterexample only when the lower end of V-dot's ball exceeds ``tol``, so
round-off never makes one. With ``grad`` (V-dot's gradient, compiled from the
same expression) L-BFGS-B gets exact gradients instead of finite differences
(four evaluations of V-dot per gradient, and the differencing's own error);
without it (the reference path, or a sublevel-set penalty) it differences.

Near the origin: when the Hessian of V-dot at the equilibrium has a positive
eigenvalue, V-dot > 0 at points arbitrarily close to it (V-dot(t u) ~ t^2 u^T H u / 2);
:func:`near_origin` reports that and returns a confirmed point on that direction.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import flint
import numpy as np
import scipy.optimize
from threadpoolctl import threadpool_limits

ScalarFn = Callable[[float, float, float], float]


@dataclass(frozen=True)
class Counterexample:
    """A confirmed point with V-dot > tol: the point and the ball's lower bound there."""

    x: tuple[float, float, float]
    vdot_lower: float


def confirm(arb_vdot: Callable[..., list[flint.arb]], x: Sequence[float], tol: float) -> Counterexample | None:
    """The point as a counterexample when V-dot(x) > tol holds in ball arithmetic, else None."""
    val = arb_vdot(*[flint.arb(float(c)) for c in x])[0]
    if val > flint.arb(tol):
        return Counterexample(tuple(float(c) for c in x), float(val.lower()))
    return None


def search(
    vdot: ScalarFn,
    arb_vdot: Callable[..., list[flint.arb]],
    bounds: np.ndarray,
    starts: Sequence[Sequence[float]],
    tol: float = 0.0,
    exclude_radius: float = 0.0,
    n_random: int = 8,
    seed: int = 0,
    v: ScalarFn | None = None,
    level: float | None = None,
    grad: Callable[[float, float, float], Sequence[float]] | None = None,
) -> tuple[float, np.ndarray, Counterexample | None]:
    """Maximise V-dot over the box from several starts.

    Parameters
    ----------
    vdot : float function of (d, alpha, beta) at fixed parameters.
    arb_vdot : the same in ball arithmetic, for confirmation.
    bounds : (3, 2) box.
    starts : initial points (the worst grid points).
    tol, exclude_radius : as in the grid sweep.
    v, level : restrict to the sublevel set V <= level (region of attraction checks).
    grad : the gradient of ``vdot`` (exact gradients for the minimiser; unused with ``v``).

    Returns
    -------
    (best value, best point, confirmed counterexample or None)
    """
    rng = np.random.default_rng(seed)
    lo, hi = bounds[:, 0], bounds[:, 1]
    x0s = [np.clip(np.asarray(s, float), lo, hi) for s in starts]
    x0s += list(rng.uniform(lo, hi, size=(n_random, 3)))

    def penalty(x: np.ndarray) -> float:
        p = 0.0
        if exclude_radius > 0:
            p += max(0.0, exclude_radius - float(np.sqrt(x @ x))) ** 2
        if v is not None and level is not None:
            p += max(0.0, v(*x) - level) ** 2
        return 1e4 * p

    def objective(x: np.ndarray) -> float:
        return -vdot(*x) + penalty(x)

    def with_gradient(x: np.ndarray) -> tuple[float, np.ndarray]:
        g = -np.asarray(grad(*x), dtype=float)
        r = float(np.sqrt(x @ x))
        if exclude_radius > 0 and 0 < r < exclude_radius:
            g = g - 2e4 * (exclude_radius - r) * x / r
        return objective(x), g

    exact = grad is not None and (v is None or level is None)

    best_val, best_x = -np.inf, x0s[0]
    box = scipy.optimize.Bounds(lo, hi)  # built once: minimize converts a list of pairs on every call
    # One BLAS thread: L-BFGS-B's vector operations on 3 unknowns gain nothing from threads, and
    # OpenBLAS's waking and spinning of its threads made each minimisation 6x slower (same results).
    with threadpool_limits(1):
        for x0 in x0s:
            res = scipy.optimize.minimize(with_gradient if exact else objective, x0, method="L-BFGS-B",
                                          jac=exact or None, bounds=box)
            if penalty(res.x) > 0:
                continue
            val = vdot(*res.x)
            if val > best_val:
                best_val, best_x = val, res.x
    found = confirm(arb_vdot, best_x, tol) if best_val > tol else None
    if found is None:  # the starts themselves (grid points) may already violate
        for x0 in x0s[: len(starts)]:
            if penalty(x0) == 0 and vdot(*x0) > tol and (found := confirm(arb_vdot, x0, tol)):
                break
    return float(best_val), np.asarray(best_x), found


def near_origin(
    hessian: np.ndarray,
    arb_vdot: Callable[..., list[flint.arb]],
    bounds: np.ndarray,
    tol: float = 0.0,
) -> tuple[str, Counterexample | None]:
    """Classify V-dot's Hessian at the origin and, when indefinite, confirm a nearby counterexample.

    Returns ("negative definite" | "semidefinite" | "indefinite", counterexample or None).
    The counterexample is searched on ``t u`` (u the eigenvector of the largest
    eigenvalue, flipped so that d >= 0) for t = 10^-1 ... 10^-6.
    """
    h = (hessian + hessian.T) / 2
    w, vecs = np.linalg.eigh(h)
    scale = max(1.0, float(np.abs(w).max()))
    if w[-1] < -1e-12 * scale:
        return "negative definite", None
    if w[-1] <= 1e-12 * scale:
        return "semidefinite", None
    u = vecs[:, -1] * (1 if vecs[0, -1] >= 0 else -1)
    for t in 10.0 ** -np.arange(1, 7):
        x = t * u
        if np.all(x >= bounds[:, 0]) and np.all(x <= bounds[:, 1]) and (found := confirm(arb_vdot, x, tol)):
            return "indefinite", found
    return "indefinite", None
