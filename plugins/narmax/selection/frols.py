"""Forward regression with the error reduction ratio (FROLS), on any factor with the data's inner products.

FROLS (Billings, Chen, Korenberg 1989) picks, at every step, the candidate
whose component orthogonal to the terms already chosen explains most of the
output's energy, ``ERR_i = (w_i . y)^2 / (|w_i|^2 |y|^2)``, then
orthogonalises the remaining candidates against it. Every quantity involved
is an inner product of columns of ``[X y]``, so the algorithm gives the same
selections on any ``[A b]`` with ``A^T A = X^T X``, ``A^T b = X^T y`` and
``b^T b = y^T y``: on the data themselves, or on the R factor of a QR of
``[X y]`` (a ``(M+1) x M`` problem instead of ``N x M``); ``narmax.ope``
does whichever is cheaper.

The implementation is left-looking: it never rewrites the candidate matrix
(a textbook FROLS orthogonalises every remaining column at every step,
reading and writing ``N x M`` numbers ``k`` times); each step reads the
matrix once, ``A^T q``, and downdates the remaining candidates' norms and
residual correlations from it.

Robustness, unlike a textbook implementation:

* each chosen direction is orthogonalised by Gram-Schmidt twice, so an
  exactly zero pivot (data that starts at rest) is harmless: there is no
  Householder sign to take;
* downdated quantities are recomputed from the data before they lose more
  than six digits to cancellation;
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

from plugins.narmax.estimation.least_squares import LeastSquares, triangular_fit
from plugins.narmax.types import ALIAS_TOL

_TIE = 1e-12
_RECOMPUTE = 1e-6  # downdated squared norms below this fraction of their exact value are recomputed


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
    r: np.ndarray  # (k, k) R of the chosen columns, in order
    qy: np.ndarray  # (k,) the output along each chosen direction

    def least_squares(self, k: int, n_samples: int) -> LeastSquares:
        """Coefficients and standard errors of the first ``k`` terms: FROLS's back-substitution.

        The pass's directions are a QR of the chosen columns (``R`` exact
        inner products, ``Q`` orthonormal to round-off), so this is the
        least-squares fit without another factorisation.
        """
        import scipy.linalg  # imported when used: keeps start-up light

        theta = scipy.linalg.solve_triangular(self.r[:k, :k], self.qy[:k]) if k else np.zeros(0)
        return triangular_fit(self.r[:k, :k], theta, float(self.rss[k - 1]) if k else self.yy, n_samples)


def forward_select(
    A: np.ndarray,
    b: np.ndarray,
    max_terms: int,
    *,
    err_tol: float | None = None,
    allowed: Sequence[int] | None = None,
    alias_tol: float = ALIAS_TOL,
    norms2: np.ndarray | None = None,
) -> ForwardPath:
    """Select up to ``max_terms`` candidates by ERR.

    Left-looking: the candidate columns are never modified. Each step forms
    the chosen candidate's orthonormal direction ``q`` (classical
    Gram-Schmidt, twice) and makes one read-only pass ``A^T q`` over the
    data, from which every remaining candidate's orthogonal norm and its
    inner product with the residual follow by downdating. A ``k``-term
    selection therefore costs ``k + 2`` matrix-vector products, whatever
    the number of rows, instead of rewriting the whole matrix every step.
    Downdated squared norms lose digits as they shrink; once one falls below
    ``1e-6`` of its last exact value it is recomputed from the column (the
    safeguard LAPACK's column-pivoted QR uses), and the residual's inner
    products are recomputed when the residual energy falls by ``1e-6``, so
    an alias decision or an ERR is never read off cancelled digits.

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
    norms2 : ndarray, shape (M,), optional
        The columns' squared norms when the caller has them (saves a pass over ``A``).

    Returns
    -------
    ForwardPath
    """
    A = np.asarray(A, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64).reshape(-1)
    ref2 = np.einsum("ij,ij->j", A, A) if norms2 is None else np.asarray(norms2, dtype=np.float64)
    yy = float(b @ b)
    _check_finite(A, b, ref2, yy)
    st = _Pass.start(A, b, ref2, yy, allowed, alias_tol, max_terms)
    stop = _run_pass(st, yy, max_terms, err_tol)
    return _forward_path(st, yy, stop)


def _run_pass(st: _Pass, yy: float, max_terms: int, err_tol: float | None) -> str:
    """Add terms to ``st`` until a rule stops the pass; the reason it stopped."""
    stop = "max_terms"
    if yy == 0.0:
        stop, st.kmax = "zero_output", 0
    for step in range(st.kmax):
        st.drop_dependent(step)
        j = st.pick()
        if j is None:
            stop = "exhausted"
            break
        st.add(j, step)
        if err_tol is not None and st.rss[-1] <= err_tol * yy:
            stop = "err_tol"
            break
    else:
        if st.kmax < max_terms and stop != "zero_output":
            stop = "exhausted"
    return stop


def _forward_path(st: _Pass, yy: float, stop: str) -> ForwardPath:
    """The finished pass as a :class:`ForwardPath` (``r``: the chosen columns' triangle)."""
    sel = np.asarray(st.selected, dtype=np.intp)
    return ForwardPath(
        selected=sel,
        err=np.asarray(st.errs),
        rss=np.asarray(st.rss),
        yy=yy,
        aliases=st.aliases,
        stop=stop,
        r=np.triu(st.C[: sel.size][:, sel]),
        qy=np.asarray(st.qy),
    )


def _check_finite(A: np.ndarray, b: np.ndarray, ref2: np.ndarray, yy: float) -> None:
    """Finite data whose squared norms do not overflow (the caller scales extreme units first)."""
    if not (np.isfinite(ref2).all() and np.isfinite(yy)):
        if np.isfinite(A).all() and np.isfinite(b).all():
            raise ValueError("forward_select: squared column norms overflow; scale the columns first")
        raise ValueError("forward_select: A and b must be finite")


@dataclass
class _Pass:
    """The state of one left-looking forward pass (see :func:`forward_select`).

    Per candidate: ``w2``, the squared norm of its part orthogonal to the chosen terms (+inf
    once chosen, skipped or not allowed, so its score is 0), and ``num``, its inner product with
    the residual. Both are downdated each step; ``stale`` is where ``w2`` has lost six digits.
    """

    A: np.ndarray  # (p, M)
    ref2: np.ndarray  # (M,) exact squared column norms
    alias2: np.ndarray  # (M,) squared norm below which an orthogonal remainder is zero
    active: np.ndarray  # (M,) bool: still selectable
    w2: np.ndarray  # (M,)
    stale: np.ndarray  # (M,)
    num: np.ndarray  # (M,)
    r: np.ndarray  # (p,) the residual
    r_exact: float  # the residual energy when num was last computed exactly
    Q: np.ndarray  # (p, kmax) the chosen orthonormal directions
    C: np.ndarray  # (kmax, M) row l: every candidate's component along direction l
    score: np.ndarray  # (M,) work array
    kmax: int
    yy: float
    aliases: list[Alias]
    selected: list[int] = field(default_factory=list)
    errs: list[float] = field(default_factory=list)
    rss: list[float] = field(default_factory=list)
    qy: list[float] = field(default_factory=list)

    @classmethod
    def start(cls, A: np.ndarray, b: np.ndarray, ref2: np.ndarray, yy: float, allowed: Sequence[int] | None,
              alias_tol: float, max_terms: int) -> _Pass:
        """Before the first step: zero columns are aliases, the rest of ``allowed`` is active."""
        p, m = A.shape
        active = np.zeros(m, dtype=bool)
        active[np.arange(m) if allowed is None else np.asarray(allowed, dtype=np.intp)] = True
        zero = active & (ref2 == 0.0)
        aliases = [Alias(int(i), None) for i in np.flatnonzero(zero)]
        active &= ~zero
        kmax = max(0, min(int(max_terms), int(active.sum())))
        w2 = np.where(active, ref2, np.inf)
        return cls(A=A, ref2=ref2, alias2=(alias_tol * alias_tol) * ref2, active=active, w2=w2,
                   stale=_RECOMPUTE * w2, num=A.T @ b, r=b.copy(), r_exact=yy, Q=np.zeros((p, kmax), order="F"),
                   C=np.zeros((kmax, m)), score=np.empty(m), kmax=kmax, yy=yy, aliases=aliases)

    def drop_dependent(self, step: int) -> None:
        """Recompute the norms that lost six digits; only then can a candidate be found dependent (an alias)."""
        lost = np.flatnonzero(self.w2 < self.stale)
        if not lost.size:
            return
        Qs = self.Q[:, :step]
        for j in lost:
            w = _orthogonal_part(self.A[:, j], Qs)
            self.w2[j] = float(w @ w)
            self.stale[j] = _RECOMPUTE * self.w2[j]
            self.num[j] = float(w @ self.r)
        dep = lost[self.w2[lost] <= self.alias2[lost]]
        if dep.size:
            self.aliases += [_alias(self.A, int(i), self.selected, step) for i in dep]
            self.w2[dep] = self.stale[dep] = np.inf
            self.active[dep] = False

    def pick(self) -> int | None:
        """The candidate of largest ERR (near ties to the earlier one); None when none is left."""
        score = self.score
        np.multiply(self.num, self.num, out=score)
        score /= self.w2  # ERR * y'y; 0 where inactive
        best = score.max()
        if best > 0:
            return int(np.argmax(score >= best * (1.0 - _TIE)))
        if self.active.any():  # the residual is orthogonal to every candidate left: the first one
            return int(np.argmax(self.active))
        return None

    def add(self, j: int, step: int) -> None:
        """Choose candidate ``j``: its direction, the one pass over the data, and the downdates."""
        A, Qs = self.A, self.Q[:, :step]
        # Gram-Schmidt of the chosen column: its components C[:step, j] are known already; a second
        # pass only when the first cancelled more than half of the norm (Kahan-Parlett "twice is enough")
        w = A[:, j] - Qs @ self.C[:step, j] if step else A[:, j].copy()
        nw2 = float(w @ w)
        if step and nw2 < 0.5 * self.ref2[j]:
            w -= Qs @ (Qs.T @ w)
            nw2 = float(w @ w)
        q = self.Q[:, step]
        np.multiply(w, 1.0 / np.sqrt(nw2), out=q)
        c = self.C[step]
        np.matmul(q, A, out=c)  # the one pass over the data this step: every candidate's component along q
        g = float(q @ self.r)
        self.r -= g * q
        self.w2 -= c * c
        self.num -= g * c
        self.w2[j] = self.stale[j] = np.inf
        self.active[j] = False
        self.selected.append(j)
        self.qy.append(g)
        self.errs.append(g * g / self.yy)
        self.rss.append(float(self.r @ self.r))
        if self.rss[-1] < _RECOMPUTE * self.r_exact:  # the residual shrank: its inner products, afresh
            self.num = A.T @ self.r
            self.r_exact = self.rss[-1]


def _orthogonal_part(x: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``x`` minus its projection on the orthonormal columns ``Q`` (Gram-Schmidt twice: "twice is enough")."""
    if Q.shape[1] == 0:
        return x.copy()
    w = x - Q @ (Q.T @ x)
    return w - Q @ (Q.T @ w)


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
