"""Against the anchor, SysIdentPy 0.9 FROLS: equal where it is right, and right where it is not."""

import warnings

import numpy as np
import polars as pl
import pytest

from pipeline import SimpleContext, Table
from plugins.narmax.estimation.least_squares import least_squares
from plugins.narmax.model import Model
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors
from plugins.narmax.terms import format_term

sysidentpy = pytest.importorskip("sysidentpy")
from sysidentpy.basis_function import Polynomial  # noqa: E402
from sysidentpy.model_structure_selection import FROLS  # noqa: E402
from sysidentpy.parameter_estimation import LeastSquares  # noqa: E402

NARX = {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2}


def sid_fit(df: pl.DataFrame, **kw) -> tuple[list[str], np.ndarray, np.ndarray]:
    """SysIdentPy FROLS with its least-squares estimator; terms in our grammar."""
    model = FROLS(ylag=2, xlag=2, basis_function=Polynomial(degree=2), estimator=LeastSquares(), **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(X=df["u"].to_numpy().reshape(-1, 1), y=df["y"].to_numpy().reshape(-1, 1))
    names = {1: "y", 2: "u"}
    terms = [format_term([(names[int(c) // 1000], int(c) % 1000) for c in sorted(row) if c]) for row in model.final_model]
    return terms, model.theta.ravel(), model.err[: len(terms)]


def ours(df, tmp_path, **ope) -> tuple[Model, Table]:
    ctx = SimpleContext(files_dir=tmp_path)
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**NARX), ctx)
    return Model.from_table(narmax_ope({"regressors": regs}, OpeParams(**{"selection": "one_step", **ope}), ctx)["model"]), regs


@pytest.mark.parametrize("n_terms,noise", [(4, 0.0), (9, 0.02)])
def test_same_terms_order_and_coefficients(make_narx, tmp_path, n_terms, noise):
    df = make_narx(700, seed=11, start_at_rest=False)
    rng = np.random.default_rng(2)
    df = df.with_columns(y=pl.col("y") + noise * rng.standard_normal(df.height))
    terms, theta, err = sid_fit(df, order_selection=False, n_terms=n_terms)
    m, _ = ours(df, tmp_path, criterion="n_terms", n_terms=n_terms)
    assert list(m.terms) == terms
    np.testing.assert_allclose(m.coefficients, theta, rtol=0, atol=1e-8)
    np.testing.assert_allclose(m.errs, err, rtol=0, atol=1e-8)


def test_zero_pivot_at_rest_we_recover_the_system(make_narx, true_narx, tmp_path):
    df = make_narx(700, seed=11, start_at_rest=True)  # y(1) = u(0) = u(1) = 0: exact zero pivots
    m, _ = ours(df, tmp_path, criterion="n_terms", n_terms=4)
    assert set(m.terms) == set(true_narx)
    assert m.errs.sum() == pytest.approx(1.0, abs=1e-12)
    terms, _, err = sid_fit(df, order_selection=False, n_terms=4)
    if set(terms) != set(true_narx):
        # SysIdentPy's Householder takes sign(0) = 0 at the zero pivot: its ERRs stop being
        # fractions of y'y (they sum past 1), which no correct orthogonalisation can produce
        assert err.sum() > 1.0 + 1e-6


def test_err_tol_last_term_we_return_the_one_whose_err_is_reported(make_narx, tmp_path):
    df = make_narx(700, seed=11, start_at_rest=False)
    terms, _, err = sid_fit(df, order_selection=False, n_terms=10, err_tol=0.97)
    m, regs = ours(df, tmp_path, criterion="err_tol", err_tol=0.03)  # ours: 1 - sum(ERR) <= 0.03
    assert len(m.terms) == len(terms) == 3
    np.testing.assert_allclose(m.errs, err, atol=1e-8)  # same ERRs, step by step
    # the ERR of the last term is the drop in residual it causes: true for our term only
    X = regs.df.select(regs.meta["candidates"]).to_numpy()
    y = regs.df["y"].to_numpy()
    names = regs.meta["candidates"]

    def drop(last: str) -> float:
        first = [names.index(t) for t in m.terms[:2]]
        rss2 = least_squares(X, y, first, len(y)).rss
        rss3 = least_squares(X, y, [*first, names.index(last)], len(y)).rss
        return (rss2 - rss3) / float(y @ y)

    assert drop(m.terms[2]) == pytest.approx(m.errs[2], abs=1e-10)
    if terms[2] != m.terms[2]:
        assert abs(drop(terms[2]) - err[2]) > 1e-4
