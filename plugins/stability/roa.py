"""Region-of-attraction estimates: the largest sublevel set of V on which V-dot < 0.

For a positive definite V, ``Omega_c = {V <= c}`` (the connected part around
the origin) is an estimate of the region of attraction when it lies inside the
box, away from the faces the flow can cross, and V-dot < 0 on it except at the
origin. On the grid,

    c* = min( min{V(x): V-dot(x) >= -tol_roa, x != 0},  min{V(x): x on an outer face} )

where the outer faces are all faces of the box except d = 0 (d = 0 is invariant
when v = d/K). The share is the fraction of grid points with V < c*. The sweep
stage can then certify ``V-dot < 0`` on ``{V <= c*}`` with
:func:`plugins.stability.certify.certify_negative` (``level=c*``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from plugins.stability.grid import Grid
from plugins.stability.vdot import Separable


@dataclass
class RoaResult:
    """Per swept value: the level c*, what limits it, and the share of the box's grid points inside."""

    level: np.ndarray
    limited_by: list[str]
    share: np.ndarray


def estimate_roa(
    vdot: Separable,
    v: Separable,
    values: Sequence[Mapping[sp.Symbol, float]],
    grid: Grid,
    origin_radius: float = 1e-9,
    max_points: int = 200_000,
) -> RoaResult:
    """Largest grid-consistent sublevel level c* and its share of the box, for each value.

    Points with |x| <= origin_radius are ignored (V-dot = 0 at the origin).
    Two passes over the grid: one for c*, one for the share.
    """
    n = len(values)
    lo, hi = grid.box.bounds[:, 0], grid.box.bounds[:, 1]
    lvl_vdot = np.full(n, np.inf)
    lvl_face = np.full(n, np.inf)
    s_vd, s_v = vdot.scalars(values) if vdot.split else None, v.scalars(values) if v.split else None

    def evaluate(d, a, b):
        vd = s_vd @ vdot.coefficients(d, a, b) if s_vd is not None else vdot.evaluate(values, d, a, b)
        vv = s_v @ v.coefficients(d, a, b) if s_v is not None else v.evaluate(values, d, a, b)
        return vd, vv

    for d, a, b in grid.chunks(max_points):
        vd, vv = evaluate(d, a, b)
        away = d * d + a * a + b * b > origin_radius**2
        bad = (vd >= 0) & away
        lvl_vdot = np.minimum(lvl_vdot, np.where(bad, vv, np.inf).min(axis=1))
        face = (d == hi[0]) | (a == lo[1]) | (a == hi[1]) | (b == lo[2]) | (b == hi[2])
        if face.any():
            lvl_face = np.minimum(lvl_face, vv[:, face].min(axis=1))
    level = np.minimum(lvl_vdot, lvl_face)
    limited = ["V-dot >= 0" if lv < lf else "box boundary" for lv, lf in zip(lvl_vdot, lvl_face, strict=True)]
    inside = np.zeros(n, dtype=np.int64)
    for d, a, b in grid.chunks(max_points):
        _, vv = evaluate(d, a, b)
        inside += np.count_nonzero(vv < level[:, None], axis=1)
    return RoaResult(level, limited, inside / grid.size)
