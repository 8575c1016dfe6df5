"""Model tables: term grammar, evaluation, equations and exports, table round trips."""

import numpy as np
import pytest
import sympy

from plugins.errors import InputError
from plugins.narmax.model import Model, models_from_table
from plugins.narmax.stages import models_to_table
from plugins.narmax.terms import Factor, format_term, parse_term, reformat


def test_term_grammar_round_trip():
    assert parse_term("1") == ()
    assert parse_term("u3(k)*u11(k)") == (Factor("u3", 0), Factor("u11", 0))
    assert parse_term("y(k-1)^2") == (Factor("y", 1, 2),)
    assert parse_term("y(k-1)*y(k-1)") == (Factor("y", 1, 2),)
    assert format_term([("y", 1), ("y", 1), ("u", 2)]) == "y(k-1)^2*u(k-2)"
    for text in ["1", "beta(k)", "y(k-1)^2", "u3(k)*u11(k)", "d(k-3)^3*v(k-1)"]:
        assert format_term(parse_term(text)) == text
    assert reformat("u1(k)*y(k-2)") == "u1(n)*y(n-2)"
    with pytest.raises(ValueError, match="factor 'u\\(t\\)'"):
        parse_term("u(t)")


def _controller() -> Model:
    return Model("omega", ("beta(k)", "alpha(k)"), np.array([0.5, -0.25]))


def test_evaluate_scalar_and_vectorised():
    m = Model("y", ("y(k-1)", "y(k-2)^2", "u(k-1)", "1"), [-0.605, -0.163, 0.588, 0.1])
    v = {("y", 1): 2.0, ("y", 2): 3.0, ("u", 1): 1.0}
    assert m.evaluate(v) == pytest.approx(-0.605 * 2 - 0.163 * 9 + 0.588 + 0.1)
    arr = {k: np.full(4, x) for k, x in v.items()}
    np.testing.assert_allclose(m.evaluate(arr), np.full(4, m.evaluate(v)))
    assert m.regressors == [("y", 1), ("y", 2), ("u", 1)]
    assert m.max_lag == 2
    with pytest.raises(KeyError, match="needs values"):
        m.evaluate({("y", 1): 1.0})


def test_equation_and_latex_like_the_paper():
    m = Model("omega", ("1", "u1(k)", "u2(k)", "u2(k)^2", "u1(k)*u2(k)"), [-6.698, 0.670, -0.113, 0.014, 0.0004])
    assert m.equation() == (
        "omega(n) = -6.698 + 0.670*u1(n) - 0.113*u2(n) + 0.014*u2(n)^2 + 0.0004*u1(n)*u2(n)"
    )
    assert m.to_latex().startswith("\\omega(n) = -6.698 + 0.670 \\cdot u_{1}(n) - 0.113 \\cdot u_{2}(n)")
    assert "u_{2}^{2}(n)" in m.to_latex()


def test_sympy_and_python_exports():
    m = Model("v", ("d(k)", "1", "y(k-2)*d(k)"), [0.025, 0.1, 2.0])
    d, y2 = sympy.symbols("d y_2", real=True)
    assert sympy.simplify(m.to_sympy(rational=True) - (d / 40 + sympy.Rational(1, 10) + 2 * y2 * d)) == 0
    scope: dict = {}
    exec(m.to_python(), scope)
    assert scope["v"](d=2.0, y_2=3.0) == pytest.approx(m.evaluate({("d", 0): 2.0, ("y", 2): 3.0}))


def test_restructure_v_over_k():
    v = Model("v", ("d(k)", "1"), [0.025, 0.1], std_errors=[1e-3, 1e-3], errs=[0.9, 0.1])
    assert v.without_terms("1").terms == ("d(k)",)
    assert v.without_terms("1").errs.tolist() == [0.9]
    k10 = v.with_coefficients({"d(k)": 1 / 10})
    assert k10.equation() == "v(n) = 0.100*d(n)" and k10.std_errors is None
    assert v.coefficient("1") == 0.1 and v.coefficient("u(k)", 0.0) == 0.0


def test_table_round_trip_mimo():
    om = Model("omega", ("beta(k)", "alpha(k)"), [0.5, -0.25], std_errors=[0.01, 0.02], errs=[0.7, 0.3],
               meta={"n_samples": 10})
    v = Model("v", ("d(k)", "1"), [0.025, 0.1], meta={"n_samples": 10})
    table = models_to_table([om, v], {"inputs": ["d", "alpha", "beta"], "degree": 1})
    assert table.df.columns == ["output", "term", "coefficient", "std_error", "err", "order", "kind"]
    assert table.meta["kind"] == "narmax.model" and table.meta["outputs"] == ["omega", "v"]
    back = models_from_table(table)
    assert back["omega"] == om and back["v"] == v
    assert back["v"].meta == {"inputs": ["d", "alpha", "beta"], "degree": 1, "n_samples": 10}
    assert Model.from_table(table, "v").terms == ("d(k)", "1")
    with pytest.raises(InputError, match="2 outputs"):
        Model.from_table(table)
    with pytest.raises(InputError, match="no output 'x'"):
        Model.from_table(table, "x")
