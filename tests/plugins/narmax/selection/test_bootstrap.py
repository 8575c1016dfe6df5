"""Issue 21: per-term confidence by a block bootstrap (inclusion frequency, coefficient intervals)."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline import SimpleContext, Table
from plugins.narmax.model import Model, format_models, models_from_table
from plugins.narmax.selection.bootstrap import confidence, resampling_units
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors
from plugins.narmax.types import Rules

TRUE = ["y(k-1)", "u(k-1)", "u(k-1)^2", "y(k-2)"]


def regressors(n: int = 1000, seed: int = 0) -> Table:
    rng = np.random.default_rng(seed)
    u, w, y = rng.uniform(-1, 1, n), rng.normal(0, 0.05, n), np.zeros(n)
    for k in range(2, n):
        y[k] = 0.5 * y[k - 1] + u[k - 1] + 0.3 * u[k - 1] ** 2 - 0.2 * y[k - 2] + w[k]
    spec = RegressorsParams(inputs=["u"], output="y", degree=2, input_lags=[1, 2], output_lags=2)
    return narmax_regressors({"data": Table(pl.DataFrame({"u": u, "y": y}))}, spec, SimpleContext())


@pytest.mark.slow
def test_true_terms_are_kept_in_nearly_every_resample_and_spurious_ones_rarely():
    regs = regressors()
    spurious = ["u(k-2)", "y(k-1)*u(k-1)", "u(k-2)^2"]
    conf = confidence(regs.df, regs.meta["candidates"], {"y": TRUE + spurious},
                      Rules(criterion="bic", max_terms=15), resamples=100)["y"]
    assert (conf["inclusion"][:4] >= 0.9).all()
    assert (conf["inclusion"][4:] <= 0.3).all()
    low, high = conf["ci_low"][:4], conf["ci_high"][:4]
    assert (low < np.array([0.5, 1.0, 0.3, -0.2])).all() and (np.array([0.5, 1.0, 0.3, -0.2]) < high).all()


def test_the_stage_writes_the_confidence_columns_and_marks_weak_terms():
    out = narmax_ope({"regressors": regressors(300, 1)}, OpeParams(bootstrap=40, criterion="aic"), SimpleContext())
    df = out["model"].df
    assert {"inclusion", "ci_low", "ci_high"} <= set(df.columns)
    m = Model.from_table(out["model"])
    assert m.inclusion is not None and np.all((m.inclusion >= 0) & (m.inclusion <= 1))
    text = format_models(out["model"])
    assert ("[?]" in text) == bool((m.inclusion < 0.5).any())


def test_tables_without_confidence_columns_still_read():
    out = narmax_ope({"regressors": regressors(300, 2)}, OpeParams(), SimpleContext())
    assert "inclusion" not in out["model"].df.columns
    m = models_from_table(out["model"])["y"]
    assert m.inclusion is None and "[?]" not in m.equation()


def test_one_recording_is_cut_into_contiguous_blocks():
    units = resampling_units(pl.DataFrame({"x": np.arange(100)}))
    assert np.unique(units).size == 20 and np.all(np.diff(units) >= 0)
