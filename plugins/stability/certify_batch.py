"""The certificates of :mod:`plugins.stability.certify`, over arrays of boxes at once.

Same claim, same method, same decisions per box as
:func:`plugins.stability.certify.certify_negative` (the reference path, kept for
comparison: ``Settings(reference=True)``), but breadth first: the whole frontier
of undecided boxes is one batch, bounded in numpy interval arithmetic
(:mod:`plugins.stability.intervals`: outward rounded, thousands of boxes per
call) instead of one python-flint call per box. A box is discharged or split
by its own bounds only, so the tree of boxes, and the box count of a proof,
do not depend on the order: a certificate is the same certificate.

Where exact ball arithmetic still decides: a box centre where the interval
bound says V-dot > tol is a counterexample only when python-flint confirms
V-dot(c) > tol at that exact point (and V(c) < level for a sublevel claim);
of several in one batch, the first in the reference's depth-first order is
taken. The local cube's Hessian test (``lambda_max(mid) + ||rad||_F < 0``, a
floating point test with a margin, as in the reference) takes the Hessian's
enclosure from numpy intervals.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import flint
import numpy as np
import sympy as sp

from plugins.stability.arbfn import compile_arb
from plugins.stability.certify import Certificate
from plugins.stability.derivatives import HESSIAN_ENTRIES, derivatives
from plugins.stability.intervals import IntervalFn, compile_intervals, point
from plugins.stability.plants import STATES

_HESSIAN = list(HESSIAN_ENTRIES)


@dataclass(frozen=True)
class BatchCheck:
    """g with its gradient and Hessian (intervals), V (intervals and balls), parameters bound."""

    g: IntervalFn
    hessian: IntervalFn
    v: IntervalFn | None
    g_exact: object  # arb g at a point, for confirming counterexamples
    v_exact: object | None
    params: tuple[float, ...]

    def bound(self, fn: IntervalFn, lo: np.ndarray, hi: np.ndarray,
              params: np.ndarray | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
        """Enclosures of ``fn``'s outputs on boxes ``[lo, hi]`` (rows, 3 columns).

        ``params``: one row of parameter values per box (default: this check's, for every box).
        """
        if params is None:
            ps = [point(np.float64(p)) for p in self.params]
        else:
            ps = [point(np.ascontiguousarray(params[:, j])) for j in range(params.shape[1])]
        return fn(*[(lo[:, i], hi[:, i]) for i in range(3)], *ps)

    def exact(self, fn, x: Sequence[float]) -> flint.arb:
        return fn(*[flint.arb(float(c)) for c in x], *[flint.arb(p) for p in self.params])[0]


@dataclass(frozen=True)
class BatchFamily:
    """Compiled once per analysis; :meth:`bind` fixes the parameters (floats, taken exactly)."""

    symbols: tuple[sp.Symbol, ...]
    g: IntervalFn
    hessian: IntervalFn
    v: IntervalFn | None
    g_exact: object
    v_exact: object | None

    def bind(self, values: Mapping[sp.Symbol, float]) -> BatchCheck:
        params = tuple(float(values[s]) for s in self.symbols)
        return BatchCheck(self.g, self.hessian, self.v, self.g_exact, self.v_exact, params)


def compile_batch_family(g: sp.Expr, v: sp.Expr | None, symbols: Sequence[sp.Symbol]) -> BatchFamily:
    """g, grad g, Hessian of g (and V) as numpy interval functions; g and V also in ball arithmetic.

    Raises :class:`plugins.stability.intervals.Unsupported` for a function
    numpy intervals do not enclose (the caller then uses the reference path).
    """
    grad, hess = (list(x) for x in derivatives(g))
    args = (*STATES, *symbols)
    return BatchFamily(
        tuple(symbols),
        compile_intervals([g, *grad], args),
        compile_intervals(hess, args),
        compile_intervals([v], args) if v is not None else None,
        compile_arb([g], args),
        compile_arb([v], args) if v is not None else None,
    )


def local_radius(check: BatchCheck, r0_start: float = 0.25, r0_min: float = 1e-3) -> float | None:
    """The largest r0 = r0_start / 2^k >= r0_min where the local Hessian test holds (all k at once)."""
    radii = []
    r0 = r0_start
    while r0 >= r0_min:
        radii.append(r0)
        r0 /= 2
    if not radii:
        return None
    r = np.array(radii)
    lo, hi = np.column_stack([np.zeros_like(r), -r, -r]), np.column_stack([r, r, r])
    entries = check.bound(check.hessian, lo, hi)
    for k, r0 in enumerate(radii):
        mid, rad = np.zeros((3, 3)), np.zeros((3, 3))
        finite = True
        for (i, j), (elo, ehi) in zip(_HESSIAN, entries, strict=True):
            a, b = float(elo[k]), float(ehi[k])
            finite &= np.isfinite(a) and np.isfinite(b)
            mid[i, j] = mid[j, i] = (a + b) / 2
            rad[i, j] = rad[j, i] = (b - a) / 2 * (1 + 1e-15) + 1e-300
        if not finite:
            continue
        lam = float(np.linalg.eigvalsh(mid)[-1])
        margin = 1e-12 * max(1.0, float(np.abs(mid).max()))  # round-off of the float eigenvalue solver
        if lam + margin + float(np.linalg.norm(rad)) < 0:
            return r0
    return None


def _discharged(check: BatchCheck, lo, hi, params, r0, exclude_radius, level, tol):
    """Per box: discharged (True), its centre and the lower bound of g there.

    ``params`` (boxes x parameters), ``r0`` and ``level`` (NaN: none) are per
    box: boxes of several swept values are bounded in one call.
    """
    out = (lo[:, 0] >= 0) & (hi[:, 0] <= r0) & np.all(lo[:, 1:] >= -r0[:, None], axis=1) & np.all(
        hi[:, 1:] <= r0[:, None], axis=1)  # inside the local cube (NaN r0: none)
    if exclude_radius > 0:
        far = np.maximum(np.abs(lo), np.abs(hi))
        sq = np.nextafter(np.einsum("ij,ij->i", far, far) * (1 + 4e-16), np.inf)
        out |= sq < np.nextafter(exclude_radius**2, -np.inf)
    if check.v is not None and not np.isnan(level).all():
        ((vlo, _),) = check.bound(check.v, lo, hi, params)
        out |= vlo > level
    c = (lo + hi) / 2
    n = lo.shape[0]
    both = check.bound(check.g, np.vstack([lo, c]), np.vstack([hi, c]), np.vstack([params, params]))
    vals = [(a[:n], b[:n]) for a, b in both]  # boxes and their centres, one call
    clo, chi = both[0][0][n:], both[0][1][n:]
    out |= vals[0][1] < tol
    mv = chi.copy()
    with np.errstate(invalid="ignore", over="ignore"):
        for i in range(3):
            dlo, dhi = np.nextafter(lo[:, i] - c[:, i], -np.inf), np.nextafter(hi[:, i] - c[:, i], np.inf)
            glo, ghi = vals[i + 1]
            term = np.nextafter(np.max(np.stack([glo * dlo, glo * dhi, ghi * dlo, ghi * dhi]), axis=0), np.inf)
            mv = np.nextafter(mv + np.where(np.isnan(term), np.inf, term), np.inf)
    out |= mv < tol
    return out, c, clo


def _dfs_order(paths: np.ndarray) -> np.ndarray:
    """Indices of boxes in the reference's depth-first order (upper halves first), from their split paths."""
    if not paths.shape[1]:
        return np.arange(paths.shape[0])
    return np.lexsort(tuple(-paths[:, k] for k in range(paths.shape[1] - 1, -1, -1)))


def certify_many(
    checks: Sequence[BatchCheck],
    bounds: np.ndarray,
    exclude_radius: float = 0.0,
    levels: Sequence[float | None] | None = None,
    max_boxes: int = 20_000,
    min_width: float = 1e-7,
    r0_start: float = 0.25,
    r0_min: float = 1e-3,
    tol: float = 0.0,
) -> list[Certificate]:
    """Prove g < tol on the region minus the origin for each check (swept value), all in one batch.

    ``checks`` are bindings of one family; ``levels`` the sublevel claim of
    each (None: the box). Parameters and outcomes as
    :func:`plugins.stability.certify.certify_negative`, one per check.
    """
    m = len(checks)
    if not m:
        return []
    levels = list(levels) if levels is not None else [None] * m
    undecided = [""] * m
    r0 = np.full(m, np.nan)
    for i, ch in enumerate(checks):
        if exclude_radius <= 0 and tol <= 0:
            r = local_radius(ch, r0_start, r0_min)
            if r is None:  # keep searching for a counterexample outside the smallest cube
                undecided[i], r = "no local cube where the Hessian test holds", r0_min
            r0[i] = r
    level = np.array([np.nan if lv is None else lv for lv in levels])
    params = np.array([ch.params for ch in checks], dtype=float).reshape(m, -1)
    lo, hi = np.tile(bounds[:, 0].astype(float), (m, 1)), np.tile(bounds[:, 1].astype(float), (m, 1))
    own, paths = np.arange(m), np.zeros((m, 0), dtype=np.int8)
    boxes = np.zeros(m, dtype=np.int64)
    results: list[Certificate | None] = [None] * m
    while lo.shape[0]:
        lo, hi, own, paths, over = _within_budget(lo, hi, own, paths, boxes, max_boxes, m)
        boxes += np.bincount(own, minlength=m)
        done, c, clo = _discharged(checks[0], lo, hi, params[own], r0[own], exclude_radius, level[own], tol)
        for i in np.unique(own[~done]):
            sel = np.flatnonzero((own == i) & ~done)
            found = _counterexample(checks[i], c[sel], clo[sel], paths[sel], exclude_radius, levels[i], tol)
            if found is not None:
                results[i] = Certificate("counterexample found", int(boxes[i]), _r(r0[i]), found)
        for i in np.flatnonzero(over):
            if results[i] is None:
                results[i] = Certificate("inconclusive", max_boxes + 1, _r(r0[i]), reason=f"box budget {max_boxes} spent")
        alive = np.array([r is None for r in results])
        fail = ~done & alive[own]
        lo, hi, c, own, paths = lo[fail], hi[fail], c[fail], own[fail], paths[fail]
        width = hi - lo
        k = np.argmax(width, axis=1) if lo.shape[0] else np.zeros(0, dtype=np.int64)
        narrow = width[np.arange(len(k)), k] < min_width
        for i in np.unique(own[narrow]):
            sel = np.flatnonzero(narrow & (own == i))
            first = sel[_dfs_order(paths[sel])[0]]
            undecided[i] = undecided[i] or f"a box narrower than {min_width} still fails at {c[first].tolist()}"
        keep = ~narrow
        lo, hi, own, paths = _split(lo[keep], hi[keep], own[keep], paths[keep], k[keep])
    out = []
    for i in range(m):
        if results[i] is not None:
            out.append(results[i])
        elif undecided[i]:
            local = None if undecided[i].startswith("no local") else _r(r0[i])
            out.append(Certificate("inconclusive", int(boxes[i]), local, reason=undecided[i]))
        else:
            out.append(Certificate("certified", int(boxes[i]), _r(r0[i])))
    return out


def _r(r0: float) -> float | None:
    return None if np.isnan(r0) else float(r0)


def _within_budget(lo, hi, own, paths, boxes, max_boxes, m):
    """The boxes each check may still evaluate (its first ones), and which checks this batch exhausts."""
    counts = np.bincount(own, minlength=m)
    over = boxes + counts > max_boxes
    if not over.any():
        return lo, hi, own, paths, over
    rank = np.zeros(len(own), dtype=np.int64)
    for i in np.flatnonzero(over):
        sel = np.flatnonzero(own == i)
        rank[sel] = np.arange(len(sel))
    keep = ~over[own] | (rank < (max_boxes - boxes)[own])
    return lo[keep], hi[keep], own[keep], paths[keep], over


def _split(lo, hi, own, paths, k):
    """Bisect each box along side ``k``: lower halves and upper halves, with their owners and paths."""
    rows = np.arange(len(k))
    mid = (lo[rows, k] + hi[rows, k]) / 2
    hi1, lo2 = hi.copy(), lo.copy()
    hi1[rows, k], lo2[rows, k] = mid, mid
    p1 = np.column_stack([paths, np.zeros(len(k), dtype=np.int8)])
    p2 = np.column_stack([paths, np.ones(len(k), dtype=np.int8)])
    return np.vstack([lo, lo2]), np.vstack([hi1, hi]), np.concatenate([own, own]), np.vstack([p1, p2])


def _counterexample(check: BatchCheck, c, clo, paths, exclude_radius, level, tol):
    """The first failing box centre (depth-first order) where V-dot > tol holds in ball arithmetic."""
    cc = np.einsum("ij,ij->i", c, c)
    cand = (clo > tol) & (cc > 0)
    if exclude_radius > 0:
        cand &= cc >= exclude_radius**2
    idx = np.flatnonzero(cand)
    if not idx.size:
        return None
    top = flint.arb(tol)
    for i in idx[_dfs_order(paths[idx])]:
        x = c[i]
        if level is not None and check.v_exact is not None and not check.exact(check.v_exact, x) < flint.arb(level):
            continue
        if check.exact(check.g_exact, x) > top:
            return tuple(float(v) for v in x)
    return None
