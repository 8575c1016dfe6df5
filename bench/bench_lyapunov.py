"""Benchmark of stability.lyapunov's numerics.

1. Grid sweep: 101^3 points x 40 values of K (paper plant, eq. 8 V), vectorised
   S @ C, against a per-point Python loop over a lambdified V-dot on a random
   subset, scaled to the full grid (the baseline, measured in the same run).
2. Certification of one K (exact unicycle, x^T P x, K = 10), against the same
   per-point loop's time for the 101^3 grid at that one K (sampling, no proof).

Usage: /work/venv/bin/python bench/bench_lyapunov.py [--quick]
"""

from __future__ import annotations

import sys
import time

import numpy as np
import sympy as sp

from plugins.stability.candidates import make_candidate
from plugins.stability.certify import certify_negative, compile_check
from plugins.stability.grid import Box, Grid, sweep_grid
from plugins.stability.plants import PAPER_CONTROLLER, STATES, closed_loop, plant_from_spec, symbol
from plugins.stability.vdot import compile_separable, derive


def main(quick: bool) -> None:
    n = 51 if quick else 101
    ks = np.arange(0.5, 20.01, 0.5)
    K = symbol("K")
    loop = closed_loop(plant_from_spec("paper"), PAPER_CONTROLLER)
    cand = make_candidate("paper", loop)
    der = derive(loop, cand)
    vd, vv = compile_separable(der.vdot, loop.params, ()), compile_separable(cand.expr, loop.params, ())
    grid = Grid(Box(), n)
    t0 = time.perf_counter()
    res = sweep_grid(vd, vv, [{K: k} for k in ks], grid)
    t_grid = time.perf_counter() - t0

    f = sp.lambdify((*STATES, K), der.vdot, "math")
    rng = np.random.default_rng(0)
    sample = rng.uniform([0, -1.57, -1.57], [4, 1.57, 1.57], size=(2000 if quick else 5000, 3))
    t0 = time.perf_counter()
    for x in sample:
        f(x[0], x[1], x[2], 10.0)
    per_point = (time.perf_counter() - t0) / len(sample)
    t_loop = per_point * grid.size * len(ks)
    print(f"grid sweep {n}^3 x {len(ks)} K: {t_grid:.2f} s vectorised; per-point loop (scaled) {t_loop:.1f} s; "
          f"speed-up {t_loop / t_grid:.0f}x; violations at K=10: {res.violations[19]}")  # fmt: skip

    uni = closed_loop(plant_from_spec("unicycle"), PAPER_CONTROLLER)
    lin = make_candidate("linearised", uni)
    vdot = derive(uni, lin).vdot
    subs = {K: 10.0, **lin.values({K: 10.0})}
    check = compile_check(vdot, lin.expr, subs)
    t0 = time.perf_counter()
    cert = certify_negative(check, Box().bounds)
    t_cert = time.perf_counter() - t0
    t_one = per_point * grid.size
    print(f"certificate unicycle x^T P x, K=10: {cert.outcome} in {t_cert:.3f} s ({cert.boxes} boxes); "
          f"sampling the {n}^3 grid point by point {t_one:.1f} s; ratio {t_one / t_cert:.0f}x")


if __name__ == "__main__":
    main("--quick" in sys.argv)
