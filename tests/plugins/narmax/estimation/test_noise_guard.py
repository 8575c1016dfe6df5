"""Issue 21: a noise model that cannot diverge (repaired moving average; never simulating worse than NARX)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipeline import SimpleContext, Table
from plugins.narmax.estimation.noise_guard import invertible
from plugins.narmax.model import Model
from plugins.narmax.simulation.prediction import Segments, free_run
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors
from plugins.narmax.types import Selection

BUCK = Path(__file__).resolve().parents[4] / "bench" / "data" / "buck.parquet"


def selection(terms: list[str], coefs: list[float]) -> Selection:
    n = len(terms)
    return Selection(output="y", terms=terms, err=np.zeros(n), coefficients=np.array(coefs), std_errors=np.ones(n),
                     rss=1.0, sigma2=1.0, n_samples=100, criterion_value=None, chosen_from="forward", stop="max_terms")


def test_a_non_invertible_moving_average_is_reflected_into_the_unit_circle():
    fixed, warning = invertible(selection(["u(k-1)", "e(k-1)"], [1.0, 2.0]))  # C(z) = 1 + 2 z^-1: root -2
    assert fixed.terms == ["u(k-1)", "e(k-1)"]
    np.testing.assert_allclose(fixed.coefficients, [1.0, 0.5])  # root -1/2, same spectrum shape
    assert "root moduli 2" in warning and "reflected" in warning
    same, none = invertible(selection(["u(k-1)", "e(k-1)", "e(k-2)"], [1.0, 0.5, 0.1]))
    assert none is None and same.coefficients.tolist() == [1.0, 0.5, 0.1]


def test_reflection_of_a_lag_two_moving_average_needs_no_new_lag():
    fixed, warning = invertible(selection(["e(k-2)"], [4.0]))  # 1 + 4 z^-2: roots +-2j
    assert warning is not None and fixed.terms == ["e(k-2)"]
    np.testing.assert_allclose(fixed.coefficients, [0.25])  # 1 + 0.25 z^-2: roots +-0.5j


def test_the_buck_converter_narmax_model_never_simulates_worse_than_its_narx():
    """Issue 21: noise_lags 2 on the (measured) buck converter data returned a model whose free run diverged."""
    df = pl.read_parquet(BUCK).filter(pl.col("part") == "train").select("u", "y")
    spec = RegressorsParams(inputs=["u"], output="y", degree=2, input_lags=[1, 2], output_lags=2)
    regs = narmax_regressors({"data": Table(df)}, spec, SimpleContext())
    narx = Model.from_table(narmax_ope({"regressors": regs}, OpeParams(selection="one_step", max_terms=15), SimpleContext())["model"])
    ctx = SimpleContext()
    model = Model.from_table(narmax_ope({"regressors": regs}, OpeParams(selection="one_step", max_terms=15, noise_lags=2), ctx)["model"])
    seg = Segments.from_arrays([{"u": df["u"].to_numpy(), "y": df["y"].to_numpy()}])
    sim, ref = free_run({"y": model}, seg)["y"][2:, 0], free_run({"y": narx}, seg)["y"][2:, 0]
    y = df["y"].to_numpy()[2:]
    assert np.isfinite(sim).all()
    assert np.mean((sim - y) ** 2) <= np.mean((ref - y) ** 2) * (1 + 1e-9)
    assert any("simulates worse than the NARX model" in w or "reflected" in w for w in ctx.warnings)
