"""Symbolic work bounded by the formula's shape, never by a clock (issue 29, broken 3).

The issue's three short formulas passed every size limit and then stalled the stage:
``sympy.simplify`` of the closed loop ran past 120 s (``sin`` of ten monomials) and 400 s
(``sin((d+alpha+beta)^3)``), and 99 nested ``sin(`` past 60 s. Simplification now runs only
where its cost is bounded by the expression's shape (:func:`plugins.stability.plants.simplify_is_bounded`),
and calls nest at most :data:`plugins.stability.formulas.MAX_CALL_DEPTH` deep.
"""

from __future__ import annotations

import pytest
import sympy as sp

from pipeline import SimpleContext
from plugins.stability.plants import closed_loop, plant_from_spec, simplify_is_bounded, symbol
from plugins.stability.stages import LyapunovParams, stability_lyapunov
from tests.plugins.stability.test_formulas import load

TEN = ("beta/2 - alpha/4 + sin(d + alpha + beta + d*alpha + alpha*beta + d*beta + d^2 + alpha^2 + beta^2"
       " + d*alpha*beta)/1000")
CUBE = "beta/2 - alpha/4 + sin((d+alpha+beta)^3)"
NESTED_99 = "beta/2 - alpha/4 + " + "sin(" * 99 + "d" + ")" * 99


@pytest.fixture
def no_simplify(monkeypatch):
    """sympy.simplify fails on a function of a sum (where it stalled); the other equations still reach it."""
    simplify = sp.simplify

    def refuse(expr, *args, **kwargs):
        if any(isinstance(a, sp.Add) for call in expr.atoms(sp.Function) for a in call.args):
            raise AssertionError(f"sympy.simplify called on {str(expr)[:80]}")
        return simplify(expr, *args, **kwargs)

    monkeypatch.setattr(sp, "simplify", refuse)


@pytest.mark.parametrize("omega", [TEN, CUBE], ids=["ten monomials", "cube"])
def test_the_issues_formulas_skip_simplify_and_keep_their_value(no_simplify, omega):
    loop = closed_loop(plant_from_spec("paper"), {"v": "d/K", "omega": omega})
    d, alpha, beta, k = (symbol(n) for n in ("d", "alpha", "beta", "K"))
    point = {d: 0.7, alpha: -0.3, beta: 0.4, k: 10.0}
    raw = sp.sympify(omega.replace("^", "**"), locals={"d": d, "alpha": alpha, "beta": beta})
    assert float(loop.f[1].subs(point)) == pytest.approx(float(raw.subs(point)), rel=1e-12)
    assert loop.is_equilibrium_at_origin() and loop.params == (k,)
    assert all(not e.has(sp.nan) for e in loop.jacobian_at_origin())


def test_the_paper_loops_are_still_simplified_as_before():
    """The main job's expressions are small and their calls take single terms: simplify still runs."""
    exact = closed_loop(plant_from_spec("unicycle"), {"v": "d/K", "omega": "beta/2 - alpha/4"})
    alpha, beta, k = symbol("alpha"), symbol("beta"), symbol("K")
    assert exact.f[1] == -alpha / 4 + beta / 2 + sp.sin(alpha) / k  # cancel alone gives one fraction
    assert exact.jacobian_at_origin()[1, 1] == (4 - k) / (4 * k)
    assert all(simplify_is_bounded(e) for e in exact.f)


@pytest.mark.parametrize(("expr", "bounded"), [
    ("sin(alpha)/K + beta/2", True), ("cos(d*beta)^3 + sqrt(d)", True),
    ("sin(alpha + beta)", False), ("sin(sin(d))", False), ("sqrt(d + 1)", False),
    ("+".join(f"sin({i}*d)*cos(alpha)" for i in range(1, 40)), False),  # beyond MAX_SIMPLIFY_OPS
])
def test_the_bound_is_decided_by_the_shape(expr, bounded):
    from plugins.stability.plants import parse_formula

    assert simplify_is_bounded(parse_formula(expr, "test")) is bounded


@pytest.mark.slow
def test_the_ten_monomial_formula_runs_through_the_stage(tmp_path, no_simplify):
    params = LyapunovParams(controller={"v": "d/K", "omega": TEN}, candidate="quadratic", grid=11,
                            sweep={"K": {"values": [10.0]}}, certify=False, search=False, simulate=False, plot=False)
    out = stability_lyapunov({}, params, SimpleContext(files_dir=tmp_path))
    assert out["sweep"].df.height == 1
    shown = dict(zip(out["derivation"].df["quantity"], out["derivation"].df["expression"], strict=True))
    assert shown["alpha'"].startswith("-alpha/4 + beta/2 + sin(")


def test_99_nested_calls_are_a_positioned_config_error(tmp_path):
    err = str(load(tmp_path, f'      controller: {{v: d/K, omega: "{NESTED_99}"}}\n'))
    assert "s.yaml:6:35: [stage 'lyap'] parameter 'controller.omega'" in err, err
    assert "function calls nest 99 deep (at most 10)" in err


def test_calls_nested_through_the_plant_count_in_the_closed_loop(tmp_path):
    ten = "sin(" * 10 + "d" + ")" * 10
    LyapunovParams(controller={"v": "d/K", "omega": ten})  # 10 deep: accepted
    err = str(load(tmp_path, f"      plant: {{d: -v*cos(alpha), alpha: sin(omega), beta: -v*sin(alpha)/d}}\n"
                             f"      controller: {{v: d/K, omega: '{ten}'}}\n"))
    assert "parameter 'controller.omega'" in err and "nest 11 deep in the closed loop" in err, err
