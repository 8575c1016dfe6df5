"""The documented findings on the paper's equations (plugins/stability/findings.py)."""

import numpy as np
import sympy as sp

from plugins.stability.candidates import make_candidate
from plugins.stability.plants import PAPER_CONTROLLER, STATES, closed_loop, plant_from_spec, symbol
from plugins.stability.vdot import derive

d, a, b = STATES
K = symbol("K")


def _paper():
    loop = closed_loop(plant_from_spec("paper"), PAPER_CONTROLLER)
    c = make_candidate("paper", loop)
    return loop, c, derive(loop, c)


def test_printed_eqs_13_to_15_are_the_exact_terms_and_eq_10_has_a_sign_error():
    loop, c, der = _paper()
    e13 = -sp.Rational(1, 64) * (a - 2 * b) ** 2 + sp.Rational(1, 8) * (d**2 - 1) * (a - 2 * b) * sp.sin(2 * a) / K**2
    e14 = -(d**2) * sp.cos(a) ** 3 / K**3
    e15 = (a - 2 * b) * sp.sin(a) / (8 * K)
    for term, printed in zip(der.terms, (e14, e13, e15), strict=True):
        assert sp.simplify(sp.expand_trig(term - printed)) == 0
    e10 = sp.Rational(1, 2) * ((a - 2 * b) / 8 + (d**2 - 1) * sp.sin(2 * a) / K**2)
    assert sp.simplify(sp.expand_trig(e10 - sp.diff(c.expr, a) - (d**2 - 1) * sp.sin(2 * a) / K**2)) == 0


def test_vdot_quadratic_part_is_indefinite_for_every_k_but_2():
    _, _, der = _paper()
    h = sp.hessian(der.vdot, STATES).subs(dict.fromkeys(STATES, 0))
    for k in (0.5, 1.0, 3.0, 10.0, 20.0):
        assert np.linalg.eigvalsh(np.array(h.subs(K, k), dtype=float))[-1] > 0
    assert np.linalg.eigvalsh(np.array(h.subs(K, 2), dtype=float))[-1] <= 1e-15
    # at K = 2 the cubic term still wins near alpha = 2 beta, d = 0
    f = sp.lambdify(STATES, der.vdot.subs(K, 2))
    assert f(0.0, 0.1, 0.05 - 5e-4) > 0
