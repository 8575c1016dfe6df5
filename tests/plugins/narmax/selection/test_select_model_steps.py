"""Each step of ``ope.select_model`` on its own: rules, scaling, forward pass, pruning, stopping rule, refit, units."""

import numpy as np
import pytest

from plugins.narmax.estimation.least_squares import least_squares
from plugins.narmax.selection.criteria import choose_size, criterion_values
from plugins.narmax.selection.scaling import Scaled, scale_problem
from plugins.narmax.selection.select import (
    best_subsets,
    check_rules,
    forward_depth,
    forward_pass,
    refit,
    select_model,
    unscaled_selection,
)
from plugins.narmax.types import Rules


def proxy_problem(n: int = 400, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """y = x1 - x2 exactly, and x3 = y + noise: greedy FROLS takes the proxy x3 first, pruning undoes it."""
    rng = np.random.default_rng(seed)
    x1, x2 = rng.normal(size=n), rng.normal(size=n)
    y = x1 - x2
    x3 = y + 0.3 * rng.normal(size=n)
    return np.column_stack([x1, x2, x3]), y


@pytest.mark.parametrize(("criterion", "prune", "n_terms", "match"), [
    ("aicc", "none", None, "criterion must be one of .*Got 'aicc'"),
    ("aic", "forward", None, "prune must be one of none, backward. Got 'forward'"),
    ("n_terms", "none", None, "needs n_terms >= 1. Got None"),
    ("n_terms", "none", 0, "needs n_terms >= 1. Got 0"),
])
def test_check_rules_names_the_bad_value(criterion, prune, n_terms, match):
    with pytest.raises(ValueError, match=match):
        check_rules(criterion, prune, n_terms)


def test_check_rules_accepts_every_rule():
    for criterion in ("aic", "bic", "fpe", "lilc", "err_tol"):
        check_rules(criterion, "backward", None)
    check_rules("n_terms", "none", 3)


def test_scale_problem_leaves_safe_data_alone_and_scales_extremes_by_powers_of_two():
    X, y = proxy_problem()
    safe = scale_problem(X, y)
    assert safe.A is X and safe.y_scale == 1.0 and np.array_equal(safe.col_scale, np.ones(3))
    np.testing.assert_array_equal(safe.norms2, np.einsum("ij,ij->j", X, X))
    units = np.array([1e160, 1.0, 1e-160])
    big = scale_problem(X * units, y * 1e170)
    exponents = np.log2(big.col_scale)
    assert np.array_equal(exponents, np.round(exponents)) and big.norms2 is None
    np.testing.assert_array_equal(big.A * big.col_scale, X * units)  # exact: powers of two
    assert np.abs(big.A).max(axis=0).min() >= 1.0 and np.abs(big.A).max() < 2.0
    np.testing.assert_allclose(big.b * big.y_scale, y * 1e170, rtol=1e-15)


def test_forward_depth_covers_what_the_rule_and_pruning_need():
    assert forward_depth("n_terms", 4, 30, "none", 100) == 4
    assert forward_depth("n_terms", 4, 30, "backward", 100) == 30
    assert forward_depth("n_terms", 40, 30, "backward", 100) == 40
    assert forward_depth("bic", None, 30, "none", 100) == 30
    assert forward_depth("bic", None, 30, "none", 12) == 12


def test_forward_pass_stops_at_err_tol_only_without_pruning():
    X, y = proxy_problem()
    X = np.column_stack([X, np.random.default_rng(4).normal(size=(y.size, 3))])
    problem = scale_problem(X, y)
    early = forward_pass(problem, 6, criterion="err_tol", err_tol=0.5, prune="none")
    full = forward_pass(problem, 6, criterion="err_tol", err_tol=0.5, prune="backward")
    assert early.stop == "err_tol" and early.selected.tolist() == [2] and early.rss[-1] <= 0.5 * early.yy
    assert full.selected.size == 6 and full.selected[0] == 2
    assert forward_pass(problem, 6, criterion="bic", err_tol=0.5, prune="none").selected.size == 6


def test_best_subsets_takes_the_pruned_subset_only_where_it_fits_better():
    X, y = proxy_problem()
    problem = scale_problem(X, y)
    fwd = forward_pass(problem, 3, criterion="bic", err_tol=0.0, prune="backward")
    assert fwd.selected[0] == 2  # the proxy first
    plain = best_subsets(problem, fwd, "none")
    assert plain.backward == [] and not plain.from_backward.any()
    np.testing.assert_array_equal(plain.rss, fwd.rss)
    pruned = best_subsets(problem, fwd, "backward")
    assert [len(st.kept) for st in pruned.backward] == [2, 1]
    assert pruned.from_backward.tolist() == [False, True, False]
    assert set(pruned.terms[1]) == {0, 1} and pruned.rss[1] < 1e-20 * fwd.yy < fwd.rss[1]


def test_choose_size_applies_each_stopping_rule():
    rss = np.array([50.0, 20.0, 9.0, 8.9, 8.85])
    kw = dict(n_samples=100, yy=100.0, n_candidates=20, depth=5)
    assert choose_size(Rules("n_terms", n_terms=3, max_terms=5), rss, **kw).k == 3
    few = choose_size(Rules("n_terms", n_terms=8, max_terms=5), rss, **kw)
    assert few.k == 5 and "only 5 independent candidates, fewer than n_terms=8" in few.warnings[0]
    assert choose_size(Rules("err_tol", err_tol=0.1, max_terms=5), rss, **kw).k == 3  # 9/100 <= 0.1
    short = choose_size(Rules("err_tol", err_tol=0.01, max_terms=5), rss, output="v", **kw)
    assert short.k == 5 and "output 'v': err_tol=0.01 not reached with 5 terms" in short.warnings[0]
    bic = choose_size(Rules("bic", max_terms=5), rss, **kw)
    values = criterion_values("bic", rss, 100, 100.0, 20)
    assert bic.k == int(np.argmin(values)) + 1 == 3 and bic.value == values[2] and bic.warnings == []
    halving = np.array([50.0, 20.0, 9.0, 4.0, 1.5])  # aic keeps falling to the last size
    falling = choose_size(Rules("aic", max_terms=5), halving, **kw)
    assert falling.k == 5 and "still falling at max_terms=5" in falling.warnings[0]
    assert choose_size(Rules("aic", max_terms=5), halving, **{**kw, "n_candidates": 5}).warnings == []  # every candidate used
    assert choose_size(Rules("aic", max_terms=5), np.zeros(0), **kw).k == 0


def test_refit_reuses_the_forward_qr_or_orders_the_pruned_subset_by_err():
    X, y = proxy_problem()
    problem = scale_problem(X, y)
    fwd = forward_pass(problem, 3, criterion="bic", err_tol=0.0, prune="backward")
    subsets = best_subsets(problem, fwd, "backward")
    prefix = refit(problem, fwd, subsets, 1, len(y))
    assert not prefix.backward and prefix.selected.tolist() == [2]
    np.testing.assert_allclose(prefix.fit.theta, least_squares(X, y, [2], len(y)).theta, rtol=1e-12)
    pruned = refit(problem, fwd, subsets, 2, len(y))
    assert pruned.backward and set(pruned.selected.tolist()) == {0, 1}
    assert pruned.err[0] >= pruned.err[1]  # ERR order among the pair
    np.testing.assert_allclose(pruned.fit.theta, [1.0, -1.0][:: 1 if pruned.selected[0] == 0 else -1], atol=1e-12)


def test_unscaled_selection_returns_the_data_units():
    X, y = proxy_problem()
    col_scale, y_scale = np.array([2.0**-3, 2.0**5, 2.0**10]), 2.0**7
    names = ["x1", "x2", "x3"]
    problem = Scaled(X / col_scale, y / y_scale, None, col_scale, y_scale)
    fwd = forward_pass(problem, 3, criterion="bic", err_tol=0.0, prune="none")
    subsets = best_subsets(problem, fwd, "none")
    size = choose_size(Rules("bic", max_terms=3), subsets.rss, len(y), fwd.yy, 3, depth=3)
    fit = refit(problem, fwd, subsets, size.k, len(y))
    sel = unscaled_selection(problem, names, len(y), fwd, subsets, size, fit, output="y")
    direct = select_model(X, y, names, len(y), rules=Rules("bic", max_terms=3))
    assert sel.terms == direct.terms
    np.testing.assert_allclose(sel.coefficients, direct.coefficients, rtol=1e-12)
    np.testing.assert_allclose(sel.std_errors, direct.std_errors, rtol=1e-9)
    assert sel.yy == pytest.approx(direct.yy, rel=1e-12) and sel.rss == pytest.approx(direct.rss, rel=1e-6, abs=1e-20)
    assert sel.criterion_value == pytest.approx(direct.criterion_value, rel=1e-9)
    assert [r["rss"] for r in sel.path] == pytest.approx([r["rss"] for r in direct.path], rel=1e-6, abs=1e-20)
