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

from plugins.stability.grid import (
    ROA_ORIGIN_RADIUS,
    BlockBuffers,
    Grid,
    SweepResult,
    one_blas_thread,
)
from plugins.stability.vdot import Separable


@dataclass
class RoaResult:
    """Per swept value: the level c*, what limits it, and the share of the box's grid points inside."""

    level: np.ndarray
    limited_by: list[str]
    share: np.ndarray


@one_blas_thread
def estimate_roa(
    vdot: Separable,
    v: Separable,
    values: Sequence[Mapping[sp.Symbol, float]],
    grid: Grid,
    origin_radius: float = ROA_ORIGIN_RADIUS,
    max_points: int = 50_000,
    first_pass: SweepResult | None = None,
) -> RoaResult:
    """Largest grid-consistent sublevel level c* and its share of the box, for each value.

    Points with |x| <= origin_radius are ignored (V-dot = 0 at the origin).
    Two passes over the grid: one for c*, one for the share. The first is
    taken from ``first_pass`` when the grid sweep already made it
    (:func:`plugins.stability.grid.sweep_grid` computes it on the same values
    with the default radius), and the second evaluates V only.
    """
    n = len(values)
    s_vd, s_v = vdot.scalars(values) if vdot.split else None, v.scalars(values) if v.split else None

    buf = BlockBuffers()

    def v_only(d, a, b):  # broadcastable axes of a grid block (Grid.blocks); valid until the next call
        if s_v is not None:
            return buf.product("v", s_v, v, d, a, b)
        return v.evaluate(values, *(np.broadcast_to(x, np.broadcast_shapes(d.shape, a.shape, b.shape)).reshape(-1)
                                    for x in (d, a, b)))

    if first_pass is not None and first_pass.roa_vdot_level is not None and origin_radius == ROA_ORIGIN_RADIUS:
        lvl_vdot, lvl_face = first_pass.roa_vdot_level, first_pass.roa_face_level
    else:
        lvl_vdot, lvl_face = _first_pass(vdot, s_vd, v_only, values, grid, origin_radius, max_points)
    level = np.minimum(lvl_vdot, lvl_face)
    limited = ["V-dot >= 0" if lv < lf else "box boundary" for lv, lf in zip(lvl_vdot, lvl_face, strict=True)]
    inside = np.zeros(n, dtype=np.int64)
    for d, a, b in grid.blocks(max_points):
        vv = v_only(d, a, b)
        inside += np.count_nonzero(np.less(vv, level[:, None], out=buf("inside", vv.shape, bool)), axis=1)
    return RoaResult(level, limited, inside / grid.size)


def _first_pass(vdot, s_vd, v_only, values, grid: Grid, origin_radius: float, max_points: int):
    n = len(values)
    lo, hi = grid.box.bounds[:, 0], grid.box.bounds[:, 1]
    lvl_vdot, lvl_face = np.full(n, np.inf), np.full(n, np.inf)
    for d3, a3, b3 in grid.blocks(max_points):
        vv = v_only(d3, a3, b3)
        shape = np.broadcast_shapes(d3.shape, a3.shape, b3.shape)
        d, a, b = (np.broadcast_to(x, shape).reshape(-1) for x in (d3, a3, b3))
        vd = s_vd @ vdot.coefficients(d, a, b) if s_vd is not None else vdot.evaluate(values, d, a, b)
        away = d * d + a * a + b * b > origin_radius**2
        lvl_vdot = np.minimum(lvl_vdot, np.where((vd >= 0) & away, vv, np.inf).min(axis=1))
        face = (d == hi[0]) | (a == lo[1]) | (a == hi[1]) | (b == lo[2]) | (b == hi[2])
        if face.any():
            lvl_face = np.minimum(lvl_face, vv[:, face].min(axis=1))
    return lvl_vdot, lvl_face
