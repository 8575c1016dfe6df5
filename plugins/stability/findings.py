"""What the check finds on the paper's own equations, and the readings that give "K >= 10".

Measured by this package (101^3 grid over 0 <= d <= 4 m, |alpha|, |beta| <= 90 deg,
K = 0.5, 1, ..., 20; reproduced by tests/plugins/stability/test_findings.py and
bench/bench_lyapunov.py):

1. The algebra. With the paper's closed loop (eqs. 5-7: d' = -d cos(alpha)/K,
   alpha' = beta/2 - alpha/4, beta' = -sin(alpha)/K) and V of eq. 8, the printed
   eqs. 13-15 are exactly the three terms dV/dx_i * x_i' of the correct V-dot.
   Eq. 9 has a spurious factor 1/2, and eq. 10 has the wrong sign on its
   (d^2 - 1) sin(2 alpha)/K^2 term (the correct dV/dalpha has (1 - d^2));
   eqs. 11-12 are right. Taking eqs. 9-12 literally gives another function,
   which also violates for every K (max 0.0013 at K = 10).
2. The exact V-dot (tol = 0) is positive somewhere on the box for every K in
   0.5..20: on 30% of the grid at K = 2, 7.9% at K = 10, 3.6% at K = 20, with
   the maximum at d = 4 m, alpha ~ -60 deg (0.0097 at K = 10). Counterexamples
   are confirmed in ball arithmetic.
3. Near the origin: V-dot's quadratic part is -(alpha - 2 beta)^2/64
   + (K - 2) alpha (alpha - 2 beta)/(8 K^2) - d^2/K^3, indefinite for every
   K != 2, so V-dot > 0 at points arbitrarily close to the equilibrium; at K = 2
   it is only semidefinite and the cubic term sin(alpha)(1 - cos(alpha)) still
   makes V-dot > 0 near the line alpha = 2 beta. So V of eq. 8 is not a
   Lyapunov function for any K, and no exclusion ball of radius <= 2 helps
   (the worst points lie at d = 4).
4. "K >= 10" is reproduced only by an absolute tolerance: the largest V-dot
   on the box decreases with K (0.0137 at K = 9, 0.01149 at K = 9.5, 0.00972
   at K = 10, by local search from the grid's worst points), so a point
   "violates" only when V-dot > tol with tol in [0.00972, 0.01149) picks
   exactly K >= 10 on a half-unit K grid (tol in [0.00972, 0.0137) on an
   integer grid); tol = 0.01 is such a value.
5. The paper's closed loop itself is fine: alpha'' + alpha'/4 + sin(alpha)/(2K) = 0
   is a damped pendulum and d decays; with the linearisation's x^T P x
   (Q = I), V-dot < 0 is certified by branch-and-bound on the whole box for
   every K checked from 1 to 20 (K = 0.5 has a counterexample).
6. On the exact unicycle (alpha' = omega + v sin(alpha)/d) the linearisation
   A = [[-1/K, 0, 0], [0, 1/K - 1/4, 1/2], [0, -1/K, 0]] is Hurwitz only for
   K > 4; x^T P x is certified on the whole box for K >= 6 (K = 5.5 has a
   counterexample at d ~ 4, alpha, beta ~ 88 deg), so the exact kinematics
   give "K >= 6" with a proof, not "K >= 10".
"""

from __future__ import annotations

import numpy as np
import polars as pl


def tol_interval(sweep: pl.DataFrame, name: str, target: float) -> tuple[float, float] | None:
    """The tolerances for which ``target`` is the smallest swept value with max V-dot <= tol.

    Returns ``[lo, hi)``: lo is the largest max V-dot at values >= target, hi
    the smallest max V-dot at values below it; None when no tolerance does it.
    """
    x = sweep[name].to_numpy()
    m = sweep["max_vdot"].to_numpy()
    above, below = m[x >= target], m[x < target]
    if above.size == 0:
        return None
    lo = float(above.max())
    hi = float(below.min()) if below.size else np.inf
    return (lo, hi) if hi > lo else None


def reading_text(
    sweep: pl.DataFrame,
    name: str,
    tol: float,
    exclude_radius: float,
    plant: str,
    candidate: str,
    chosen: float | None,
    paper_value: float = 10.0,
) -> str:
    """A plain account of what this sweep shows, for the selection table."""
    parts = [f"plant {plant!r}, candidate {candidate!r}, tol {tol:g}, exclusion radius {exclude_radius:g}."]
    x = sweep[name].to_numpy()
    status = sweep["status"].to_list()
    n_cx = sum(st == "counterexample found" for st in status)
    if chosen is None:
        parts.append(
            f"No {name} passes: V-dot > tol somewhere for every value ({n_cx} of {len(x)} with a confirmed "
            f"counterexample; max V-dot from {sweep['max_vdot'].min():.4g} to {sweep['max_vdot'].max():.4g})."
        )
    else:
        parts.append(f"Smallest passing {name} under this reading: {chosen:g}.")
    if sweep["near_origin"].eq("indefinite").all():
        parts.append(
            "V-dot's Hessian at the origin is indefinite for every value: V-dot > 0 arbitrarily near the "
            "equilibrium, so V is not a Lyapunov function there for any value."
        )
    cert = x[np.array([st == "certified" for st in status])]
    if cert.size:
        parts.append(f"Certified (branch-and-bound) for {name} in [{cert.min():g}, {cert.max():g}] ({cert.size} values).")
    if name == "K" and (x == paper_value).any():
        iv = tol_interval(sweep, name, paper_value)
        if iv is not None and tol < iv[0]:
            parts.append(
                f"The paper's K >= {paper_value:g} is reproduced on this grid only with tol in [{iv[0]:.4g}, {iv[1]:.4g})."
            )
        elif iv is not None and iv[0] <= tol < iv[1]:
            parts.append(f"This tolerance reproduces the paper's K >= {paper_value:g}.")
    return " ".join(parts)
