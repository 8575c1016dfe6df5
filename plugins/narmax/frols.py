"""Forward regression with the error reduction ratio (FROLS), on any factor with the data's inner products.

FROLS (Billings, Chen, Korenberg 1989) picks, at every step, the candidate
whose component orthogonal to the terms already chosen explains most of the
output's energy, ``ERR_i = (w_i . y)^2 / (|w_i|^2 |y|^2)``, then
orthogonalises the remaining candidates against it. Every quantity involved
is an inner product of columns of ``[X y]``, so the algorithm gives the same
selections on any ``[A b]`` with ``A^T A = X^T X``, ``A^T b = X^T y`` and
``b^T b = y^T y``: in particular on the R factor of a QR of ``[X y]`` (a
``(M+1) x M`` problem instead of ``N x M``), which is how ``narmax.ope`` calls it.

Robustness, unlike a textbook implementation:

* orthogonalisation is modified Gram-Schmidt with one re-orthogonalisation
  of each chosen direction, so an exactly zero pivot (data that starts at
  rest) is harmless: there is no Householder sign to take;
* a candidate whose orthogonal remainder is below ``alias_tol`` of its own
  norm is numerically in the span of the chosen terms (a duplicated or
  constant column, a scaled copy): it is skipped, never chosen, and reported
  as an :class:`Alias` of the chosen term that dominates its representation;
* residual sums of squares are computed from the residual vector, not as
  ``(1 - sum ERR) y'y``, so they stay accurate when the fit is exact;
* near ties (within 1e-12 relative) go to the earlier candidate, so
  duplicated columns resolve deterministically.

References
----------
Billings, S. A. (2013). Nonlinear System Identification: NARMAX Methods in
the Time, Frequency, and Spatio-Temporal Domains. Wiley. Chapter 3.
Chen, S., Billings, S. A., Luo, W. (1989). Orthogonal least squares methods
and their application to non-linear system identification. Int. J. Control 50(5).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

ALIAS_TOL = 1e-10
_TIE = 1e-12


@dataclass(frozen=True)
class Alias:
    """A candidate skipped because it is (numerically) a combination of chosen terms."""

    candidate: int
    alias_of: int | None  # the chosen term dominating the combination; None for a zero column
    combination: dict[int, float] = field(default_factory=dict)  # chosen index -> coefficient
    step: int = 0  # terms chosen when the dependency was found


@dataclass(frozen=True)
class ForwardPath:
    """The result of a forward pass, one entry per selected term in selection order."""

    selected: np.ndarray  # (k,) int candidate indices
    err: np.ndarray  # (k,) error reduction ratio of each term
    rss: np.ndarray  # (k,) residual sum of squares after each step
    yy: float  # y'y, the output's energy
    aliases: list[Alias]
    stop: str  # "max_terms" | "err_tol" | "exhausted" | "zero_output"


def forward_select(
    A: np.ndarray,
    b: np.ndarray,
    max_terms: int,
    *,
    err_tol: float | None = None,
    allowed: Sequence[int] | None = None,
    alias_tol: float = ALIAS_TOL,
) -> ForwardPath:
    """Select up to ``max_terms`` candidates by ERR.

    Parameters
    ----------
    A : ndarray, shape (p, M)
        Candidate columns (the data matrix X, or its R factor).
    b : ndarray, shape (p,)
        The output (y, or the matching column of the R factor of [X y]).
    max_terms : int
        Largest number of terms to select.
    err_tol : float, optional
        Stop as soon as the unexplained fraction ``rss / y'y = 1 - sum(ERR)``
        is at most ``err_tol``.
    allowed : sequence of int, optional
        Restrict the selection to these candidates.
    alias_tol : float
        Relative norm below which a candidate's orthogonal remainder counts as zero.

    Returns
    -------
    ForwardPath
    """
    A = np.asarray(A, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64).reshape(-1)
    if not (np.isfinite(A).all() and np.isfinite(b).all()):
        raise ValueError("forward_select: A and b must be finite")
    p, m = A.shape
    yy = float(b @ b)
    idx = np.arange(m) if allowed is None else np.unique(np.asarray(allowed, dtype=np.intp))
    norm2 = np.einsum("ij,ij->j", A[:, idx], A[:, idx])
    aliases = [Alias(int(i), None) for i in idx[norm2 == 0.0]]
    idx, ref2 = idx[norm2 > 0.0], norm2[norm2 > 0.0]
    W = A[:, idx].copy()
    r = b.copy()
    kmax = max(0, min(int(max_terms), idx.size))
    Q = np.zeros((p, kmax))
    selected: list[int] = []
    errs: list[float] = []
    rss: list[float] = []
    stop = "max_terms"
    if yy == 0.0:
        stop = "zero_output"
        kmax = 0
    for step in range(kmax):
        n2 = np.einsum("ij,ij->j", W, W)
        dep = n2 <= (alias_tol * alias_tol) * ref2
        if dep.any():
            aliases += [_alias(A, int(i), selected, step) for i in idx[dep]]
            keep = ~dep
            idx, ref2, W, n2 = idx[keep], ref2[keep], W[:, keep], n2[keep]
        if idx.size == 0:
            stop = "exhausted"
            break
        num = W.T @ r
        err = num * num / (n2 * yy)
        j = int(np.argmax(err >= err.max() * (1.0 - _TIE)))
        q = W[:, j] / np.sqrt(n2[j])
        if step:
            Qs = Q[:, :step]
            q = q - Qs @ (Qs.T @ q)  # re-orthogonalise: "twice is enough"
        q /= np.linalg.norm(q)
        g = float(q @ r)
        r = r - g * q
        Q[:, step] = q
        selected.append(int(idx[j]))
        errs.append(g * g / yy)
        rss.append(float(r @ r))
        keep = np.ones(idx.size, dtype=bool)
        keep[j] = False
        idx, ref2, W = idx[keep], ref2[keep], W[:, keep]
        W -= np.outer(q, q @ W)
        if err_tol is not None and rss[-1] <= err_tol * yy:
            stop = "err_tol"
            break
    else:
        if kmax < max_terms and stop != "zero_output":
            stop = "exhausted"
    return ForwardPath(
        selected=np.asarray(selected, dtype=np.intp),
        err=np.asarray(errs),
        rss=np.asarray(rss),
        yy=yy,
        aliases=aliases,
        stop=stop,
    )


def _alias(A: np.ndarray, i: int, selected: list[int], step: int) -> Alias:
    """Express candidate ``i`` in the chosen columns and name the dominant one."""
    if not selected:
        return Alias(i, None, {}, step)
    S = A[:, selected]
    c, *_ = np.linalg.lstsq(S, A[:, i], rcond=None)
    weight = np.abs(c) * np.linalg.norm(S, axis=0)
    big = weight >= 1e-8 * weight.max()
    combo = {selected[j]: float(c[j]) for j in np.flatnonzero(big)}
    return Alias(i, selected[int(np.argmax(weight))], combo, step)


@dataclass(frozen=True)
class LeastSquares:
    """Least-squares coefficients of chosen columns, with standard errors."""

    theta: np.ndarray  # (k,)
    std_errors: np.ndarray  # (k,), NaN when there are no residual degrees of freedom
    rss: float
    sigma2: float  # residual variance rss / (n - k)


def least_squares(A: np.ndarray, b: np.ndarray, cols: Sequence[int], n_samples: int) -> LeastSquares:
    """Coefficients of the original (not orthogonalised) terms ``cols`` and their standard errors.

    Solves ``min |b - A[:, cols] theta|`` by a QR of the column-scaled
    submatrix (units such as millimetres do not change the conditioning),
    which is the back-substitution of FROLS done once, stably. The standard
    errors are ``sqrt(sigma2 * diag((X_S^T X_S)^-1))`` with
    ``sigma2 = rss / (n_samples - k)``.

    Parameters
    ----------
    A : ndarray, shape (p, M)
    b : ndarray, shape (p,)
    cols : sequence of int, the chosen candidates
    n_samples : int, rows of the original data (for the degrees of freedom)
    """
    import scipy.linalg  # imported when used: keeps start-up light

    cols = list(cols)
    k = len(cols)
    b = np.asarray(b, dtype=np.float64).reshape(-1)
    if k == 0:
        rss = float(b @ b)
        return LeastSquares(np.zeros(0), np.zeros(0), rss, rss / max(n_samples, 1))
    S = np.asarray(A, dtype=np.float64)[:, cols]
    scale = np.linalg.norm(S, axis=0)
    scale[scale == 0] = 1.0
    Qs, Rs = np.linalg.qr(S / scale)
    ts = scipy.linalg.solve_triangular(Rs, Qs.T @ b)
    resid = b - (S / scale) @ ts
    rss = float(resid @ resid)
    dof = n_samples - k
    sigma2 = rss / dof if dof > 0 else float("nan")
    rinv = scipy.linalg.solve_triangular(Rs, np.eye(k))
    se = np.sqrt(sigma2 * np.einsum("ij,ij->i", rinv, rinv)) / scale
    return LeastSquares(ts / scale, se, rss, sigma2)
