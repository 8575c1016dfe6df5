"""Vectorised evaluation of V and V-dot on a box grid for a whole parameter sweep.

The box is ``d in [d_lo, d_hi]`` (m) and ``alpha, beta`` in degrees (default
``0 <= d <= 4``, ``-90 <= alpha, beta <= 90``, as in the paper), evaluated in
radians. The grid is processed in chunks of d-slices; in each chunk the
coefficient matrix C of :class:`~plugins.stability.vdot.Separable` is built once
and ``S @ C`` gives V-dot for every swept value at once, so there is no Python
loop over points and none over values. The coefficient functions are evaluated on the
grid's axes by broadcasting (:meth:`~plugins.stability.vdot.Separable.coefficients_on`),
so a function of alpha alone is computed once per alpha, with identical values.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import sympy as sp
from threadpoolctl import threadpool_limits

from plugins.stability.vdot import Separable

ROA_ORIGIN_RADIUS = 1e-9  # grid points this close to the origin do not limit the region of attraction


@dataclass(frozen=True)
class Box:
    """The analysis domain; angles in radians."""

    d: tuple[float, float] = (0.0, 4.0)
    alpha: tuple[float, float] = (-np.pi / 2, np.pi / 2)
    beta: tuple[float, float] = (-np.pi / 2, np.pi / 2)

    @classmethod
    def from_degrees(cls, d: Sequence[float], alpha_deg: Sequence[float], beta_deg: Sequence[float]) -> Box:
        return cls(
            (float(d[0]), float(d[1])),
            (float(np.radians(alpha_deg[0])), float(np.radians(alpha_deg[1]))),
            (float(np.radians(beta_deg[0])), float(np.radians(beta_deg[1]))),
        )

    @property
    def bounds(self) -> np.ndarray:
        """(3, 2) array of [lo, hi] per state."""
        return np.array([self.d, self.alpha, self.beta], dtype=float)


@dataclass(frozen=True)
class Grid:
    """``n`` points per axis over ``box`` (endpoints included)."""

    box: Box
    n: int

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tuple(np.linspace(lo, hi, self.n) for lo, hi in self.box.bounds)  # type: ignore[return-value]

    @property
    def size(self) -> int:
        return self.n**3

    def chunks(self, max_points: int = 200_000) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Flat (d, alpha, beta) arrays, a block of whole d-slices at a time."""
        ds, al, be = self.axes()
        a2, b2 = np.meshgrid(al, be, indexing="ij")
        a2, b2 = a2.ravel(), b2.ravel()
        per = max(1, max_points // a2.size)
        for start in range(0, ds.size, per):
            block = ds[start : start + per]
            yield (np.repeat(block, a2.size), np.tile(a2, block.size), np.tile(b2, block.size))

    def blocks(self, max_points: int = 200_000) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The points of :meth:`chunks`, block by block, as broadcastable axes (nd, 1, 1), (1, n, 1), (1, 1, n).

        Flattened in C order they are exactly the flat arrays of :meth:`chunks`.
        """
        ds, al, be = self.axes()
        per = max(1, max_points // (al.size * be.size))
        for start in range(0, ds.size, per):
            yield ds[start : start + per, None, None], al[None, :, None], be[None, None, :]


@dataclass
class SweepResult:
    """Per swept value (arrays of length n_values)."""

    points: np.ndarray
    violations: np.ndarray
    max_vdot: np.ndarray
    worst: np.ndarray  # (n_values, 3): d, alpha, beta of max V-dot
    min_v: np.ndarray  # min of V over grid points other than the origin
    v_at_origin: np.ndarray
    roa_vdot_level: np.ndarray | None = None  # min V where V-dot >= 0 (away from the origin), for roa.py
    roa_face_level: np.ndarray | None = None  # min V on the outer faces, for roa.py

    @property
    def fraction(self) -> np.ndarray:
        return np.where(self.points > 0, self.violations / np.maximum(self.points, 1), 0.0)

    @property
    def positive_definite(self) -> np.ndarray:
        return (np.abs(self.v_at_origin) <= 1e-12) & (self.min_v > 0)


class BlockBuffers:
    """Output arrays reused from one grid block to the next, by name and shape.

    A sweep's (values x points) products and masks are megabytes per block; a fresh array for
    each is fresh pages from the system for each block (measured on the 2-core machine: the
    product into a new array 2 to 7 ms, into a reused one 1.3 ms). Every element is computed
    by the same operation as without ``out=``, so the values are identical.
    """

    def __init__(self) -> None:
        self._arrays: dict[tuple, np.ndarray] = {}

    def __call__(self, name: str, shape: tuple[int, ...], dtype: type = float) -> np.ndarray:
        key = (name, shape, dtype)
        if key not in self._arrays:
            self._arrays[key] = np.empty(shape, dtype=dtype)
        return self._arrays[key]

    def product(self, name: str, s: np.ndarray, sep: Separable, d3, a3, b3) -> np.ndarray:
        """``s @ sep.coefficients_on(d3, a3, b3)`` with both arrays from the buffers."""
        points = int(np.prod(np.broadcast_shapes(d3.shape, a3.shape, b3.shape)))
        coeffs = sep.coefficients_on(d3, a3, b3, out=self(f"{name}:c", (len(sep.coeff_fns), points)))
        return np.matmul(s, coeffs, out=self(name, (s.shape[0], points)))


def one_blas_thread(fn):
    """Run ``fn`` with one BLAS thread: the sweep's products are (values x terms) @ (terms x points)
    with 2 to 9 terms, memory bound; OpenBLAS's threads only add their waking and spinning
    (measured: 3x slower at 2 threads on the 2-core machine, 30x with 20,000-point blocks;
    the same values, each element is the same dot product)."""
    import functools

    @functools.wraps(fn)
    def run(*args, **kwargs):
        with threadpool_limits(1):
            return fn(*args, **kwargs)

    return run


@one_blas_thread
def sweep_grid(
    vdot: Separable,
    v: Separable,
    values: Sequence[Mapping[sp.Symbol, float]],
    grid: Grid,
    tol: float = 0.0,
    exclude_radius: float = 0.0,
    max_points: int = 50_000,
) -> SweepResult:
    """Count the grid points where V-dot > ``tol`` for every assignment in ``values``.

    Parameters
    ----------
    vdot, v : compiled V-dot and V.
    values : one mapping symbol -> value per swept value (parameters and aux).
    grid : the points.
    tol : a point violates when V-dot > tol.
    exclude_radius : points with |x| < exclude_radius (Euclidean, m and rad)
        are left out of the count and of the maximum.

    Returns
    -------
    SweepResult with arrays of length ``len(values)``.
    """
    n = len(values)
    points = np.zeros(n, dtype=np.int64)
    violations = np.zeros(n, dtype=np.int64)
    max_vdot = np.full(n, -np.inf)
    worst = np.full((n, 3), np.nan)
    min_v = np.full(n, np.inf)
    lvl_vdot, lvl_face = np.full(n, np.inf), np.full(n, np.inf)
    lo, hi = grid.box.bounds[:, 0], grid.box.bounds[:, 1]
    s_vdot = vdot.scalars(values) if vdot.split else None
    s_v = v.scalars(values) if v.split else None
    buf = BlockBuffers()
    for d3, a3, b3 in grid.blocks(max_points):
        shape = np.broadcast_shapes(d3.shape, a3.shape, b3.shape)
        r2 = (d3 * d3 + a3 * a3 + b3 * b3).reshape(-1)  # the same sums as on flat arrays
        keep = r2 >= exclude_radius**2
        vd = buf.product("vd", s_vdot, vdot, d3, a3, b3) if s_vdot is not None else vdot.evaluate(values, *_flat(d3, a3, b3))
        vv = buf.product("v", s_v, v, d3, a3, b3) if s_v is not None else v.evaluate(values, *_flat(d3, a3, b3))
        # reductions with where= rather than masked copies of the (values x points) arrays
        nonzero = r2 > 0
        if nonzero.all():  # every block but the origin's: a plain minimum, 3x faster than where=
            min_v = np.minimum(min_v, vv.min(axis=1))
        elif nonzero.any():
            min_v = np.minimum(min_v, np.min(vv, axis=1, where=nonzero, initial=np.inf))
        # the region of attraction's first pass (plugins/stability/roa.py), on the same values
        away = r2 > ROA_ORIGIN_RADIUS**2
        mask = np.greater_equal(vd, 0, out=buf("mask", vd.shape, bool))
        if not away.all():
            mask &= away
        lvl_vdot = np.minimum(lvl_vdot, np.min(vv, axis=1, where=mask, initial=np.inf))
        face = ((d3 == hi[0]) | (a3 == lo[1]) | (a3 == hi[1]) | (b3 == lo[2]) | (b3 == hi[2]))
        face = np.broadcast_to(face, shape).reshape(-1)
        if face.any():
            lvl_face = np.minimum(lvl_face, vv[:, face].min(axis=1))
        if not keep.any():
            continue
        whole = bool(keep.all())
        if not whole:
            vd = vd[:, keep]
        points += vd.shape[1]
        violations += np.count_nonzero(np.greater(vd, tol, out=buf("above", vd.shape, bool)), axis=1)
        idx = np.argmax(vd, axis=1)
        best = vd[np.arange(n), idx]
        better = best > max_vdot
        flat = idx if whole else np.flatnonzero(keep)[idx]
        i, j, k = np.unravel_index(flat, shape)
        max_vdot = np.where(better, best, max_vdot)
        worst[better] = np.column_stack([d3[i, 0, 0], a3[0, j, 0], b3[0, 0, k]])[better]
    zero = np.zeros(1)
    v0 = v.evaluate(values, zero, zero, zero)[:, 0]
    return SweepResult(points, violations, max_vdot, worst, min_v, v0, lvl_vdot, lvl_face)


def recount(
    res: SweepResult,
    vdot: Separable,
    values: Sequence[Mapping[sp.Symbol, float]],
    grid: Grid,
    tol: float,
    exclude_radius: float = 0.0,
    max_points: int = 50_000,
) -> SweepResult:
    """``res`` (a :func:`sweep_grid` of the same V-dot, values, grid and radius) at another ``tol``.

    Only ``violations`` depends on ``tol``. A value whose grid maximum is at most ``tol`` has none;
    the others are counted again on V-dot alone (the same blocks and the same products, so the
    same numbers), without V, the region of attraction's levels or the maximum. The main job sweeps
    the paper's plant twice, with and without a tolerance: the second pass costs about half the first.
    """
    rows = np.flatnonzero(res.max_vdot > tol)
    violations = np.zeros_like(res.violations)
    if rows.size:
        with threadpool_limits(1):
            s_vdot = vdot.scalars(values) if vdot.split else None
            buf = BlockBuffers()
            for d3, a3, b3 in grid.blocks(max_points):
                r2 = (d3 * d3 + a3 * a3 + b3 * b3).reshape(-1)
                keep = r2 >= exclude_radius**2
                if not keep.any():
                    continue
                vd = (buf.product("vd", s_vdot, vdot, d3, a3, b3) if s_vdot is not None
                      else vdot.evaluate(values, *_flat(d3, a3, b3)))[rows]
                violations[rows] += np.count_nonzero((vd if keep.all() else vd[:, keep]) > tol, axis=1)
    return replace(res, violations=violations)


def _flat(d3: np.ndarray, a3: np.ndarray, b3: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Broadcastable axes -> the flat coordinate arrays of every point (C order)."""
    shape = np.broadcast_shapes(d3.shape, a3.shape, b3.shape)
    return tuple(np.broadcast_to(x, shape).reshape(-1) for x in (d3, a3, b3))  # type: ignore[return-value]
