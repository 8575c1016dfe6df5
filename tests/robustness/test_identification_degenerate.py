"""Identification (narmax.regressors -> narmax.ope) on degenerate data: never NaN coefficients.

Random tables mix constant columns, duplicated columns, exact linear combinations, NaN and inf
cells, tiny and huge magnitudes, and fewer rows than candidate terms. Promised: a ``DataError``
with a message (no usable rows), or model tables whose coefficients, standard errors and ERR
values are all finite (a standard error is null, as documented, only when no residual degrees of
freedom are left), with every skipped candidate or dropped row reported in a warning.
tests/plugins/narmax/test_robustness.py covers the hand-picked cases (zero pivots, aliases,
units); this file searches the space around them.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline import DataError, SimpleContext, Table
from tests.robustness.helpers import fuzz_settings, has_stages

pytestmark = pytest.mark.skipif(not has_stages("narmax.regressors", "narmax.ope"),
                                reason="the narmax stages are not registered yet")

KINDS = ("random", "constant", "zero", "copy", "combination", "nan_cells", "inf_cells", "tiny", "near_copy")
COUNT = {"identification": 0, "errors": 0}


def column(kind: str, n: int, rng: np.random.Generator, others: list[np.ndarray]) -> np.ndarray:
    base = rng.uniform(0.5, 2.0, n)
    if kind == "constant":
        return np.full(n, 3.25)
    if kind == "zero":
        return np.zeros(n)
    if kind == "copy" and others:
        return others[0].copy()
    if kind == "near_copy" and others:
        return others[0] + 1e-14 * rng.standard_normal(n)
    if kind == "combination" and len(others) >= 2:
        return 2.0 * others[0] - 0.5 * others[1]
    if kind == "nan_cells":
        base[rng.random(n) < 0.3] = np.nan
    if kind == "inf_cells":
        base[rng.random(n) < 0.2] = rng.choice([np.inf, -np.inf])
    if kind == "tiny":
        return base * 1e-170  # its square underflows to 0
    return base


@st.composite
def degenerate_case(draw):
    n = draw(st.integers(1, 60))
    n_inputs = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    cols: list[np.ndarray] = []
    kinds = [draw(st.sampled_from(KINDS)) for _ in range(n_inputs)]
    for k in kinds:
        cols.append(column(k, n, rng, cols))
    out_kind = draw(st.sampled_from(("linear", "constant", "zero", "random", "nan_cells")))
    u = cols[0]
    y = {"linear": 1.5 * u + 0.25, "constant": np.full(n, 0.7), "zero": np.zeros(n),
         "random": rng.standard_normal(n), "nan_cells": np.where(rng.random(n) < 0.3, np.nan, u)}[out_kind]
    data = {f"u{i + 1}": c for i, c in enumerate(cols)} | {"y": y}
    if draw(st.booleans()):
        data["episode"] = np.repeat(np.arange(max(1, n // 7 + 1)), 7)[:n]
    reg = {"inputs": [f"u{i + 1}" for i in range(n_inputs)], "output": "y", "degree": draw(st.integers(1, 3)),
           "input_lags": draw(st.sampled_from([0, 1, [1, 2]])), "output_lags": draw(st.sampled_from([0, 1, 2]))}
    ope = draw(st.sampled_from([{"criterion": "aic"}, {"criterion": "bic"}, {"criterion": "err_tol", "err_tol": 1e-6},
                                {"criterion": "n_terms", "n_terms": 8}, {"criterion": "aic", "prune": "backward"}]))
    return (kinds, out_kind, n), pl.DataFrame(data), reg, ope


def identify(df: pl.DataFrame, reg: dict, ope: dict):
    from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors

    ctx = SimpleContext()
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg), ctx)
    return narmax_ope({"regressors": regs}, OpeParams(**{"selection": "one_step", **ope}), ctx), regs, ctx


@pytest.mark.slow
@fuzz_settings(80)
@given(degenerate_case())
def test_degenerate_data_never_gives_nan_coefficients(case):
    label, df, reg, ope = case
    COUNT["identification"] += 1
    try:
        out, regs, ctx = identify(df, reg, ope)
    except DataError as exc:
        COUNT["errors"] += 1
        assert exc.detail and exc.source, str(exc)
        return
    model = out["model"].df
    for name in ("coefficient", "err"):
        values = model[name].to_numpy()
        assert np.isfinite(values).all(), f"{label}: non-finite {name}: {model}"
    # standard errors: finite, or null (documented) when no residual degrees of freedom are left
    se = model["std_error"]
    assert np.isfinite(se.drop_nulls().to_numpy()).all(), f"{label}: {model}"
    if se.null_count():
        assert regs.df.height <= model.height, f"{label}: null std_error with dof > 0: {model}"
    assert (model["err"] >= 0).all() and model["err"].sum() <= 1 + 1e-9
    dropped = regs.meta["dropped_rows"]
    if dropped:
        assert any("dropped" in w for w in ctx.warnings)
    if out["aliases"].df.height:
        assert any("numerically dependent" in w for w in ctx.warnings)


@pytest.mark.parametrize("n", [1, 2, 5])
def test_fewer_samples_than_candidates(n):
    """3 inputs, degree 2: 10 candidates. Fewer rows give at most n terms, finite, or a clear error."""
    rng = np.random.default_rng(n)
    df = pl.DataFrame({"u1": rng.uniform(size=n), "u2": rng.uniform(size=n), "u3": rng.uniform(size=n),
                       "y": rng.uniform(size=n)})
    try:
        out, _, ctx = identify(df, {"inputs": ["u1", "u2", "u3"], "output": "y", "degree": 2},
                               {"criterion": "n_terms", "n_terms": 10})
    except DataError as exc:
        assert "rows" in str(exc) or "samples" in str(exc), str(exc)
        return
    model = out["model"].df
    assert model.height <= n
    assert np.isfinite(model.select("coefficient", "err").to_numpy()).all()
    assert np.isfinite(model["std_error"].drop_nulls().to_numpy()).all()


def test_all_rows_nan_is_a_clear_error():
    df = pl.DataFrame({"u1": [np.nan] * 10, "y": np.arange(10.0)})
    with pytest.raises(DataError, match="no usable rows"):
        identify(df, {"inputs": ["u1"], "output": "y", "degree": 1}, {"criterion": "aic"})


def test_huge_magnitudes_give_finite_err():
    rng = np.random.default_rng(0)
    u = rng.uniform(0.5, 2.0, 50) * 1e155
    df = pl.DataFrame({"u1": u, "u2": rng.uniform(0.5, 2.0, 50), "y": 1.5 * u + 0.25e155})
    out, _, _ = identify(df, {"inputs": ["u1", "u2"], "output": "y", "degree": 1}, {"criterion": "aic"})
    model = out["model"].df
    assert model.height >= 1
    assert np.isfinite(model.select("coefficient", "err").to_numpy()).all(), model
    # the same model as at unit scale: power-of-two column scaling inside OPE keeps y'y finite
    coef = dict(zip(model["term"], model["coefficient"], strict=True))
    assert set(coef) == {"u1(k)", "1"}, coef
    assert coef["u1(k)"] == pytest.approx(1.5, rel=1e-10)
    assert coef["1"] == pytest.approx(0.25e155, rel=1e-10)
