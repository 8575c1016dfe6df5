"""plugins.narmax.NARX: fit/predict on arrays, the stage's model bit for bit, clear errors for bad input."""

from __future__ import annotations

import io

import numpy as np
import polars as pl
import pytest

from pipeline import SimpleContext, Table
from plugins.narmax import NARX
from plugins.narmax.model import models_to_frame
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors
from plugins.narmax.types import (
    FreeRunSearch,
    HeldOut,
    HeldOutPaired,
    NoiseModel,
    NoiseSettings,
    OneStep,
    Rules,
    Structure,
)
from tests.plugins.narmax.conftest import TRUE_NARX, narx_series


def stage_model(df: pl.DataFrame, reg: dict, ope: dict) -> Table:
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg), SimpleContext())
    return narmax_ope({"regressors": regs}, OpeParams(**ope), SimpleContext())["model"]


def ipc(df: pl.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.write_ipc(buf)
    return buf.getvalue()


@pytest.mark.parametrize(("api", "ope"), [
    ({}, {}),
    ({"rules": Rules(criterion="aic", prune="backward")}, {"criterion": "aic", "prune": "backward"}),
    ({"strategy": OneStep()}, {"selection": {"method": "one_step"}}),
    ({"strategy": NoiseModel(NoiseSettings(2))}, {"selection": {"method": "one_step"}, "noise": {"lags": 2}}),
    ({"strategy": HeldOutPaired(noise=NoiseSettings(2))}, {"noise": {"lags": 2}}),
    ({"strategy": Structure()}, {"selection": {"method": "structure"}}),
    ({"strategy": FreeRunSearch(min_improvement=0.02)}, {"selection": {"method": "free_run", "min_improvement": 0.02}}),
    ({"strategy": HeldOut(generators=("one_step", "pruned"))},
     {"selection": {"method": "held_out", "generators": ["one_step", "pruned"]}}),
])
@pytest.mark.slow
def test_the_same_data_give_the_stage_s_model_bit_for_bit(api, ope):
    df = narx_series(400, seed=3)
    model = NARX(degree=2, ylag=2, xlag=2, **api).fit(df["u"].to_numpy(), df["y"].to_numpy())
    table = stage_model(df.rename({"u": "x1"}), {"inputs": ["x1"], "output": "y", "degree": 2, "input_lags": [1, 2],
                                               "output_lags": 2}, ope)
    frame, meta = models_to_frame(list(model.models_.values()), model.meta_)
    assert ipc(frame) == ipc(table.df) and meta == table.meta


def test_fit_returns_self_and_recovers_the_system():
    df = narx_series(600)
    m = NARX(degree=2, ylag=2, xlag=2)
    assert m.fit(df["u"].to_numpy(), df["y"].to_numpy()) is m
    assert set(m.model.terms) == {t.replace("u(", "x1(") for t in TRUE_NARX}
    for term, c in TRUE_NARX.items():
        assert m.model.coefficient(term.replace("u(", "x1(")) == pytest.approx(c, abs=1e-8)


def test_free_run_from_the_first_outputs_and_k_step_predictions():
    df = narx_series(300, seed=1)
    x, y = df["u"].to_numpy(), df["y"].to_numpy()
    m = NARX(degree=2, ylag=2, xlag=2).fit(x, y)
    free = m.predict(x, y[:2])
    assert free.shape == y.shape and np.allclose(free, y, atol=1e-8)  # noise free: the free run is the data
    one = m.predict(x, y, steps=1)
    assert np.allclose(one[2:], y[2:], atol=1e-8) and np.array_equal(one[:2], y[:2])
    assert np.allclose(m.predict(x, y, steps=5), y, atol=1e-8)


def test_data_frames_keep_their_column_names():
    df = narx_series(300)
    m = NARX(ylag=2, xlag=[1, 2]).fit(df.select("u"), df.select("y"))
    assert m.inputs_ == ["u"] and m.outputs_ == ["y"] and "u(k-1)" in m.model.terms


def test_scikit_learn_conventions():
    m = NARX(degree=3, ylag=1)
    assert m.get_params() == {"degree": 3, "ylag": 1, "xlag": 2, "rules": None, "strategy": None,
                              "estimator": None, "constant": True}
    assert m.set_params(degree=1) is m and m.degree == 1
    with pytest.raises(ValueError, match="NARX has no parameter 'degre'"):
        m.set_params(degre=2)
    with pytest.raises(TypeError, match="degre"):
        NARX(degre=2)
    with pytest.raises(TypeError):
        NARX(2)  # keyword-only


@pytest.mark.parametrize(("X", "y", "match"), [
    (np.zeros((10, 1)), np.zeros(9), "X has 10 rows and y has 9"),
    (np.zeros((10, 2, 2)), np.zeros(10), r"X must be 1-D or 2-D .* shape \(10, 2, 2\)"),
    (np.r_[np.zeros(5), np.nan, np.zeros(4)], np.ones(10), "X has 1 NaN or infinite value.*row 5, column 'x1'"),
    (np.zeros(10), np.r_[np.inf, np.zeros(9)], "y has 1 NaN or infinite value.*row 0"),
    (np.zeros(3), np.zeros(3), "y has 3 rows, fewer than the 4 the lags need"),
    (np.array(["a"] * 10), np.zeros(10), "X must be numeric"),
    (np.zeros(10), None, "y is required"),
])
def test_bad_input_is_one_clear_error_naming_the_argument(X, y, match):
    with pytest.raises(ValueError, match=match):
        NARX().fit(X, y)


def test_bad_settings_and_predictions_are_clear_errors():
    x, y = narx_series(200)["u"].to_numpy(), narx_series(200)["y"].to_numpy()
    with pytest.raises(ValueError, match="degree must be an int >= 1. Got 0"):
        NARX(degree=0).fit(x, y)
    with pytest.raises(ValueError, match="ylag must be an int >= 0 or a list of lags. Got -1"):
        NARX(ylag=-1).fit(x, y)
    with pytest.raises(ValueError, match="not fitted yet"):
        NARX().predict(x, y)
    m = NARX().fit(x, y)
    with pytest.raises(ValueError, match="y0 must hold at least the first 2 output"):
        m.predict(x, y[:1])
    with pytest.raises(ValueError, match="steps must be an int >= 1"):
        m.predict(x, y, steps=0)
    with pytest.raises(ValueError, match="X has 2 column"):
        m.predict(np.zeros((200, 2)), y)
