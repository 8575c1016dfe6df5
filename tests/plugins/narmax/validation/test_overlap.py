"""Issue 21: the model records the rows it was trained on; narmax.validate warns when it validates on them."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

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


@pytest.mark.slow
def test_a_time_block_after_the_training_block_does_not_warn():
    rec = recording(400, 2, "r")
    model = fitted(rec.head(200))
    assert not any("overlap" in w for w in validate(model, rec, episodes={"fraction": 0.5, "part": "last", "by": "rows"}))
    assert any("overlap" in w for w in validate(model, rec, episodes={"fraction": 0.5, "part": "first", "by": "rows"}))


def stamped(n: int, seed: int, name: str) -> pl.DataFrame:
    """A recording at 20 Hz with a time column, as ingest and table.resample give it."""
    return recording(n, seed, name).with_columns(t=1_720_000_000.0 + 0.05 * pl.int_range(pl.len()).cast(pl.Float64))


def split_in_time(rec: pl.DataFrame) -> tuple[pl.DataFrame, pl.DataFrame]:
    from plugins.table.stages import SplitParams, table_split

    parts = table_split({"table": Table(rec)}, SplitParams(how="time", fraction=0.3), SimpleContext())
    return parts["train"].df, parts["valid"].df


def test_the_model_records_the_time_span_it_was_trained_on():
    train, _ = split_in_time(stamped(400, 3, "r"))
    (entry,) = fitted(train).meta["trained_on"]
    assert entry["t_min"] == train["t"][1] and entry["t_max"] == train["t"][-1] and entry["time"] == "t"


def test_a_disjoint_time_split_does_not_warn_though_both_halves_number_their_steps_from_0():
    """Issue 31: both halves of table.split how: time count their steps from 0; the check is by time."""
    train, valid = split_in_time(stamped(400, 3, "r"))
    assert not any("overlap" in w for w in validate(fitted(train), valid))


def test_validating_on_the_training_half_of_a_time_split_warns_by_time():
    train, _ = split_in_time(stamped(400, 3, "r"))
    warned = [w for w in validate(fitted(train), train) if "overlap" in w]
    assert len(warned) == 1 and f"r (279 rows in t {train['t'][1]:.3f}..{train['t'][-1]:.3f})" in warned[0]


def test_rrse_and_fit_are_reported_as_metrics_for_the_history_and_shown_in_compare():
    """Issue 31: the run history stored MAE, r2 and Spearman, not RRSE; there was no fit %."""
    from plugins.narmax.stages import CompareParams, narmax_compare

    train, valid = split_in_time(stamped(400, 3, "r"))
    model = fitted(train)
    ctx = SimpleContext()
    out = narmax_validate({"models": model, "data": Table(valid)}, ValidateParams(mode="free_run", plot=False), ctx)
    row = out["metrics"].df.row(0, named=True)
    assert ctx.metrics["y.free_run.rrse"] == row["rrse"] and 0 < row["rrse"] < 0.2
    assert ctx.metrics["y.free_run.fit"] == pytest.approx(100 * (1 - row["rrse"]))
    table = narmax_compare({"models": [model], "metrics": [out["metrics"]]}, CompareParams(), SimpleContext()).df
    assert table["free_run.fit"][0] == pytest.approx(ctx.metrics["y.free_run.fit"])
    assert table["free_run.rrse"][0] == row["rrse"]
