"""Issue 31: per-output candidates in narmax.regressors (`exclude: {odom_w: [imu_gz]}`)."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from pydantic import ValidationError

from pipeline import DataError, SimpleContext, Table
from plugins.narmax.model import models_from_table
from plugins.narmax.stages import (
    IdentifyParams,
    OpeParams,
    RegressorsParams,
    narmax_ope,
    narmax_regressors,
)
from plugins.narmax.terms import parse_term


def base(n: int = 1500, seed: int = 1) -> pl.DataFrame:
    """A base following its commands; an IMU measures the same turn rate as the odometry, less noisily."""
    rng = np.random.default_rng(seed)
    cmd_v, cmd_w = np.repeat(rng.uniform(0, 0.5, n // 20), 20), np.repeat(rng.uniform(-1, 1, n // 20), 20)
    v, w = np.zeros(n), np.zeros(n)
    for k in range(1, n):
        v[k] = 0.85 * v[k - 1] + 0.15 * cmd_v[k - 1]
        w[k] = 0.7 * w[k - 1] + 0.3 * cmd_w[k - 1] + 0.02 * rng.normal()
    return pl.DataFrame({"episode": "a", "cmd_v": cmd_v, "cmd_w": cmd_w, "imu_gz": w + 0.001 * rng.normal(size=n),
                         "odom_v": v + 0.002 * rng.normal(size=n), "odom_w": w + 0.01 * rng.normal(size=n)})


REG = {"inputs": ["cmd_v", "cmd_w", "imu_gz"], "output": ["odom_v", "odom_w"], "degree": 1, "input_lags": [0, 1],
       "output_lags": 1}


def identify(**extra) -> dict:
    regs = narmax_regressors({"data": Table(base())}, RegressorsParams(**REG, **extra), SimpleContext())
    return models_from_table(narmax_ope({"regressors": regs}, OpeParams(criterion="bic"), SimpleContext())["model"])


def reads(model, variable: str) -> bool:
    return any(f.name == variable for t in model.terms for f in parse_term(t))


@pytest.mark.slow
def test_an_excluded_variable_stays_out_of_that_output_only():
    free = identify()
    assert reads(free["odom_w"], "imu_gz")  # the IMU's yaw rate explains odom_w one step ahead best
    kept = identify(exclude={"odom_w": ["imu_gz"]})
    assert not reads(kept["odom_w"], "imu_gz") and reads(kept["odom_w"], "cmd_w")
    assert kept["odom_v"].terms == free["odom_v"].terms  # the other output keeps its candidates


def test_exclude_names_outputs_and_variables_or_says_what_they_are():
    with pytest.raises(ValidationError, match=r"exclude: \['imu'\] are not outputs"):
        RegressorsParams(**REG, exclude={"imu": ["cmd_v"]})
    with pytest.raises(ValidationError, match=r"exclude: \['gz'\] are not variables"):
        RegressorsParams(**REG, exclude={"odom_w": ["gz"]})
    with pytest.raises(ValidationError, match="takes no `exclude`"):
        IdentifyParams(regressors=RegressorsParams(**REG, exclude={"odom_w": ["imu_gz"]}))


@pytest.mark.slow
def test_a_path_that_cannot_honour_it_is_an_error_not_a_silent_model():
    regs = narmax_regressors({"data": Table(base())}, RegressorsParams(**REG, exclude={"odom_w": ["imu_gz"]}),
                             SimpleContext())
    with pytest.raises(DataError, match="excluded for their output"):
        narmax_ope({"regressors": regs}, OpeParams(criterion="bic", noise_lags=1), SimpleContext())
