"""Issue 21: the model records the rows it was trained on; narmax.validate warns when it validates on them."""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import SimpleContext, Table
from plugins.narmax.stages import (
    OpeParams,
    RegressorsParams,
    ValidateParams,
    narmax_ope,
    narmax_regressors,
    narmax_validate,
)


def recording(n: int, seed: int, name: str) -> pl.DataFrame:
    rng = np.random.default_rng(seed)
    u, y = rng.uniform(-1, 1, n), np.zeros(n)
    for k in range(1, n):
        y[k] = 0.6 * y[k - 1] + u[k - 1] + 0.01 * rng.normal()
    return pl.DataFrame({"episode": [name] * n, "u": u, "y": y})


def fitted(train: pl.DataFrame) -> Table:
    regs = narmax_regressors({"data": Table(train)}, RegressorsParams(inputs=["u"], output="y", degree=1, input_lags=[1],
                                                                    output_lags=1), SimpleContext())
    return narmax_ope({"regressors": regs}, OpeParams(selection="one_step"), SimpleContext())["model"]


def validate(model: Table, data: pl.DataFrame, **params) -> list[str]:
    ctx = SimpleContext()
    narmax_validate({"models": model, "data": Table(data)}, ValidateParams(mode="free_run", **params), ctx)
    return ctx.warnings


def test_the_model_records_its_training_episodes_and_steps():
    model = fitted(pl.concat([recording(200, 0, "a"), recording(150, 1, "b")]))
    assert model.meta["trained_on"] == [{"episode": "a", "k_min": 1, "k_max": 199, "rows": 199},
                                        {"episode": "b", "k_min": 1, "k_max": 149, "rows": 149}]


def test_validating_on_training_rows_warns_and_on_other_episodes_does_not():
    a, b = recording(200, 0, "a"), recording(200, 1, "b")
    model = fitted(a)
    data = pl.concat([a, b])
    warned = validate(model, data, episodes=["a"])
    assert any("overlap the data the model of 'y' was trained on: a (199 rows in steps 1..199)" in w for w in warned)
    assert not any("overlap" in w for w in validate(model, data, episodes=["b"]))


def test_a_time_block_after_the_training_block_does_not_warn():
    rec = recording(400, 2, "r")
    model = fitted(rec.head(200))
    assert not any("overlap" in w for w in validate(model, rec, episodes={"fraction": 0.5, "part": "last", "by": "rows"}))
    assert any("overlap" in w for w in validate(model, rec, episodes={"fraction": 0.5, "part": "first", "by": "rows"}))
