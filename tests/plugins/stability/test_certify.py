"""Certificates and counterexamples on systems whose answer is known."""

import numpy as np
import pytest
import sympy as sp

from plugins.stability.arbfn import compile_arb
from plugins.stability.candidates import make_candidate
from plugins.stability.certify import certify_negative, compile_check, sylvester_positive
from plugins.stability.grid import Box
from plugins.stability.plants import STATES, closed_loop, plant_from_spec
from plugins.stability.search import near_origin
from plugins.stability.vdot import derive

BOX = Box().bounds


def _vdot(plant: dict, cand: str):
    loop = closed_loop(plant_from_spec(plant), {})
    c = make_candidate(cand, loop)
    return derive(loop, c).vdot, c


def test_stable_linear_system_is_certified_with_the_linearised_candidate():
    vdot, c = _vdot({"d": "-d", "alpha": "-alpha + 2*beta", "beta": "-beta"}, "linearised")
    subs = c.values({})
    cert = certify_negative(compile_check(vdot.xreplace(subs), None, {}), BOX)
    assert cert.outcome == "certified"
    p = [[subs[sp.Symbol(f"P_{min(i, j)}{max(i, j)}", real=True)] for j in range(3)] for i in range(3)]
    assert sylvester_positive(p)


def test_unstable_linear_system_gives_a_counterexample_and_an_indefinite_p():
    vdot, _ = _vdot({"d": "-d", "alpha": "alpha", "beta": "-beta"}, "quadratic")
    cert = certify_negative(compile_check(vdot, None, {}), BOX)
    assert cert.outcome == "counterexample found"
    x = np.array(cert.counterexample)
    assert -2 * x[0] ** 2 + 2 * x[1] ** 2 - 2 * x[2] ** 2 > 0
    assert not sylvester_positive([[1, 0, 0], [0, -1, 0], [0, 0, 1]])


def test_semidefinite_vdot_is_not_certified():
    # V-dot = -2 d^2 - 2 (alpha - beta)^2 vanishes on the line alpha = beta.
    vdot, _ = _vdot({"d": "-d", "alpha": "-alpha + 2*beta", "beta": "-beta"}, "quadratic")
    assert certify_negative(compile_check(vdot, None, {}), BOX, max_boxes=2000).outcome != "certified"


def test_cubic_system_certified_exactly_where_it_is_stable():
    # alpha' = -alpha + alpha^3: V-dot = -2 d^2 - 2 alpha^2 (1 - alpha^2) - 2 beta^2 < 0 iff |alpha| < 1.
    vdot, c = _vdot({"d": "-d", "alpha": "-alpha + alpha**3", "beta": "-beta"}, "quadratic")
    chk = compile_check(vdot, c.expr, {})
    assert certify_negative(chk, BOX).outcome == "counterexample found"
    small = Box.from_degrees((0, 4), (-55, 55), (-90, 90)).bounds  # 55 deg = 0.96 rad
    assert certify_negative(chk, small).outcome == "certified"
    assert certify_negative(chk, BOX, level=0.99).outcome == "certified"  # {V <= 0.99} has |alpha| < 1
    assert certify_negative(chk, BOX, level=1.2, max_boxes=5000).outcome != "certified"


def test_near_origin_detects_an_indefinite_vdot_and_confirms_a_point():
    vdot, _ = _vdot({"d": "-d", "alpha": "alpha", "beta": "-beta"}, "quadratic")
    h = np.array(sp.hessian(vdot, STATES).subs(dict.fromkeys(STATES, 0)), dtype=float)
    kind, cx = near_origin(h, compile_arb([vdot], STATES), BOX)
    assert kind == "indefinite" and cx is not None and np.linalg.norm(cx.x) <= 0.1 + 1e-12
    assert cx.vdot_lower > 0


@pytest.mark.parametrize("k, expected", [(5.5, "counterexample found"), (8.0, "certified")])
def test_exact_unicycle_linearised_candidate(k, expected):
    loop = closed_loop(plant_from_spec("unicycle"), {"v": "d/K", "omega": "beta/2 - alpha/4"})
    c = make_candidate("linearised", loop)
    vdot = derive(loop, c).vdot
    (kk,) = loop.params
    subs = {kk: k, **c.values({kk: k})}
    assert certify_negative(compile_check(vdot, c.expr, subs), BOX).outcome == expected
