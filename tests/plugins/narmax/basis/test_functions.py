"""Candidate functions: parsed formulas as new variables, carried by the model and recomputed in free runs."""

import numpy as np
import polars as pl
import pytest
from pydantic import ValidationError

from plugins.narmax.basis.functions import CandidateFunctions
from plugins.narmax.basis.regressors import CandidateSpec, build_regressors
from plugins.narmax.model import Model, models_from_table, models_to_frame
from plugins.narmax.selection.outputs import select_from_table
from plugins.narmax.simulation.prediction import free_run, k_step, one_step, segments_from_frame
from plugins.narmax.stages import RegressorsParams
from plugins.narmax.types import Rules
from plugins.narmax.validation.validate import ValidationSettings, validate


def rational_series(n: int = 400, episodes: int = 3, seed: int = 0) -> pl.DataFrame:
    """Billings' rational model y(k) = (0.6 y(k-1) + u(k-1)) / (1 + y(k-1)^2), noise free."""
    rng = np.random.default_rng(seed)
    parts = []
    for ep in range(episodes):
        u = rng.uniform(-1, 1, n)
        y = np.zeros(n)
        for k in range(1, n):
            y[k] = (0.6 * y[k - 1] + u[k - 1]) / (1 + y[k - 1] ** 2)
        parts.append(pl.DataFrame({"episode": ep, "u": u, "y": y}))
    return pl.concat(parts)


def test_bad_formula_is_a_config_error_with_its_column():
    with pytest.raises(ValidationError, match=r"function 's'.*column 10"):
        RegressorsParams(output="y", inputs=["u"], functions={"s": "v*sin(a)+"})
    with pytest.raises(ValidationError, match="column"):
        RegressorsParams(output="y", inputs=["u"], functions={"s": "__import__('os')"})
    with pytest.raises(ValidationError, match="identifier"):
        RegressorsParams(output="y", inputs=["u"], functions={"1s": "u"})
    with pytest.raises(ValidationError, match="lag 0"):
        RegressorsParams(output="y", inputs=["u"], functions={"s": "y^2"}, function_lags=[0, 1])


def test_a_constant_function_is_a_config_error_not_a_run_time_crash():
    """Issue 26: ``f: "1"`` used to pass validation and fail at run time with an IndexError."""
    with pytest.raises(ValidationError, match="function 'f' reads no column: '1' is a constant"):
        RegressorsParams(output="y", inputs=["u"], functions={"f": "1"})
    with pytest.raises(ValidationError, match="reads no column"):
        RegressorsParams(output="y", inputs=["u"], functions={"f": "sin(pi/2)"})


def test_function_columns_are_the_formula_lagged():
    df = pl.DataFrame({"u": [0.5, 1.0, 2.0, 4.0], "y": [1.0, 2.0, 3.0, 5.0]})
    spec = CandidateSpec.build(["u"], "y", 1, input_lags=[1], output_lags=1, functions={"r": "u/y", "s": "sin(y)"})
    rm = build_regressors(df, spec)
    assert spec.meta()["function_lags"] == {"r": [1], "s": [1]}  # s reads the output: output lags
    assert rm.df["r(k-1)"].to_list() == [0.5, 0.5, 2.0 / 3.0]
    np.testing.assert_allclose(rm.df["s(k-1)"].to_numpy(), np.sin([1.0, 2.0, 3.0]))


def test_rational_model_identified_and_simulated_with_functions():
    df = rational_series()
    fns = {"g": "1/(1 + y^2)", "yg": "y/(1 + y^2)", "ug": "u/(1 + y^2)"}
    spec = CandidateSpec.build(["u"], "y", 2, input_lags=[1], output_lags=1, functions=fns)
    rm = build_regressors(df, spec)
    (sel,) = select_from_table(rm.df, rm.candidates, ["y"], Rules(criterion="bic", max_terms=10))
    assert sorted(sel.terms) == ["ug(k-1)", "yg(k-1)"]
    np.testing.assert_allclose(sorted(sel.coefficients), [0.6, 1.0], atol=1e-9)
    # the model table carries the formulas; a free run recomputes them from the simulated y
    frame, meta = models_to_frame(Model("y", tuple(sel.terms), sel.coefficients), {"functions": spec.meta()["functions"]})
    table = type("T", (), {"df": frame, "meta": meta})()
    models = models_from_table(table)
    seg, _ = segments_from_frame(df, ["u", "y"])
    sim = free_run(models, seg)
    ref = free_run(models, seg, method="evaluate")
    valid = seg.valid()
    np.testing.assert_allclose(sim["y"][valid], seg.data["y"][valid], atol=1e-9)
    np.testing.assert_allclose(sim["y"][valid], ref["y"][valid], atol=1e-12)
    scalar = free_run(models, seg, vectorise=False)
    np.testing.assert_allclose(scalar["y"][valid], sim["y"][valid], atol=1e-12)
    result = validate(models, df, ValidationSettings(modes=("free_run",), correlation_tests=False))
    assert result.metrics["r2"][0] > 0.999999


def test_k_step_between_one_step_and_free_run():
    df = rational_series(n=120, episodes=2)
    fns = {"yg": "y/(1 + y^2)", "ug": "u/(1 + y^2)"}
    m = Model("y", ("yg(k-1)", "ug(k-1)"), [0.5, 1.0], meta={"functions": fns})  # deliberately off: 0.5, not 0.6
    seg, _ = segments_from_frame(df, ["u", "y"])
    valid = seg.valid()
    valid[0] = False
    one, free = one_step({"y": m}, seg)["y"], free_run({"y": m}, seg)["y"]
    np.testing.assert_allclose(k_step({"y": m}, seg, 1)["y"][valid], one[valid], atol=1e-12)
    np.testing.assert_allclose(k_step({"y": m}, seg, 500)["y"][valid], free[valid], atol=1e-12)
    # sample 5 with k = 3: a free run started at sample 2 (reset from the data at sample 1)
    direct = seg.data["y"][1, 0]
    for j in range(2, 6):
        direct = 0.5 * direct / (1 + direct**2) + seg.data["u"][j - 1, 0] / (1 + direct**2)
    assert k_step({"y": m}, seg, 4)["y"][5, 0] == pytest.approx(direct, abs=1e-12)


def test_fill_recomputes_functions_at_each_lag():
    fns = CandidateFunctions.parse({"s": "v*sin(alpha)/d"})
    values = {("v", 1): 0.2, ("alpha", 1): 0.5, ("d", 1): 2.0, ("v", 2): 0.1, ("alpha", 2): 0.0, ("d", 2): 1.0}
    fns.fill(values, [("s", 1), ("s", 2), ("v", 1)])
    assert values[("s", 1)] == pytest.approx(0.2 * np.sin(0.5) / 2.0)
    assert values[("s", 2)] == 0.0
    with pytest.raises(ValueError, match="reads the function"):
        CandidateFunctions.parse({"a": "d", "b": "a*2"})
