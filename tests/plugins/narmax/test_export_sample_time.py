"""Issue 31: every export states the model's sample time, which narmax.regressors reads off the time column."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest

from pipeline import SimpleContext, Table
from plugins.narmax.sample_time import sample_time
from plugins.narmax.stages import (
    OpeParams,
    RegressorsParams,
    export_model_table,
    narmax_ope,
    narmax_regressors,
)


def recording(n: int = 300, dt: float = 0.05, t0: float = 1_720_000_000.0) -> pl.DataFrame:
    rng = np.random.default_rng(4)
    u, y = rng.uniform(-1, 1, n), np.zeros(n)
    for k in range(1, n):
        y[k] = 0.8 * y[k - 1] + 0.2 * u[k - 1] + 0.001 * rng.normal()
    return pl.DataFrame({"episode": "a", "t": t0 + dt * np.arange(n), "u": u, "y": y})


def model(data: pl.DataFrame) -> Table:
    regs = narmax_regressors({"data": Table(data)}, RegressorsParams(inputs=["u"], output="y", degree=1,
                                                                    input_lags=[1], output_lags=1), SimpleContext())
    return narmax_ope({"regressors": regs}, OpeParams(criterion="bic"), SimpleContext())["model"]


def test_the_sample_time_is_the_median_step_without_the_round_off_of_epoch_seconds():
    data = recording()
    assert data["t"].diff().drop_nulls().median() != 0.05  # epoch seconds: the raw steps are 0.0499999523...
    assert sample_time(data, "episode", "t") == 0.05
    assert sample_time(recording(dt=0.004, t0=0.0), "episode", "t") == 0.004
    assert sample_time(data.drop("t"), "episode", "t") is None


def test_every_export_states_the_sample_time():
    table = model(recording())
    assert table.meta["sample_time"] == 0.05
    code = export_model_table(table, "python")
    namespace: dict = {}
    exec(code, namespace)  # noqa: S102 - our own export
    assert namespace["SAMPLE_TIME"] == 0.05 and "0.05 s (20 Hz)" in code
    assert json.loads(export_model_table(table, "json"))["sample_time"] == 0.05
    assert export_model_table(table, "latex").startswith("% sample time (one step of k): 0.05 s (20 Hz)\n")
    assert "#define NARMAX_SAMPLE_TIME 0.05 " in export_model_table(table, "c")


@pytest.mark.parametrize("fmt", ["python", "json", "latex", "c"])
def test_without_a_time_column_the_exports_say_the_step_is_unknown(fmt):
    text = export_model_table(model(recording().drop("t")), fmt)
    assert ("unknown" in text) if fmt != "json" else json.loads(text)["sample_time"] is None
