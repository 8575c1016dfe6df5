"""NARMAX noise models: extended least squares in narmax.ope, the kind column, validation with noise."""

import numpy as np
import polars as pl
import pytest

from pipeline import ConfigError, DataError, SimpleContext, Table
from plugins.narmax.estimation.extended_least_squares import (
    NoiseColumns,
    noise_candidates,
    one_step_noise,
    runs_of,
)
from plugins.narmax.model import Model, models_from_table, models_to_frame
from plugins.narmax.simulation.prediction import Segments, free_run
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors
from plugins.narmax.terms import canonical, format_term, parse_term
from plugins.narmax.validation.validate import ValidationSettings, validate

REG = {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2}


def literature(n: int = 3000, seed: int = 0, sigma: float = 0.2) -> pl.DataFrame:
    """y(k) = 0.5 y(k-1) + u(k-2) + 0.1 u(k-1)^2 + 0.5 e(k-1) + 0.2 u(k-1) e(k-2) + e(k) (Billings 2013)."""
    rng = np.random.default_rng(seed)
    u, e, y = rng.uniform(-1, 1, n), rng.normal(0, sigma, n), np.zeros(n)
    for k in range(2, n):
        y[k] = 0.5 * y[k - 1] + u[k - 2] + 0.1 * u[k - 1] ** 2 + 0.5 * e[k - 1] + 0.2 * u[k - 1] * e[k - 2] + e[k]
    return pl.DataFrame({"u": u, "y": y})


def quickstart(n: int = 3000, seed: int = 0, sigma: float = 0.2) -> pl.DataFrame:
    """SysIdentPy's get_siso_data(colored_noise=True): y = 0.2 y(k-1) + 0.1 y(k-1) x(k-1) + 0.9 x(k-2) + e,
    e(k) = 0.8 nu(k-1) + nu(k)."""
    rng = np.random.default_rng(seed)
    nu, x, e, y = rng.normal(0, sigma, n), rng.uniform(-1, 1, n), np.zeros(n), np.zeros(n)
    e[2:] = 0.8 * nu[1:-1] + nu[2:]
    for k in range(2, n):
        y[k] = 0.2 * y[k - 1] + 0.1 * y[k - 1] * x[k - 1] + 0.9 * x[k - 2] + e[k]
    return pl.DataFrame({"u": x, "y": y})


QUICKSTART = {"y(k-1)": 0.2, "y(k-1)*u(k-1)": 0.1, "u(k-2)": 0.9}


def key(term: str) -> str:
    return format_term(canonical(parse_term(term)))


def identify(df: pl.DataFrame, ctx=None, **ope) -> tuple[Model, SimpleContext]:
    ctx = ctx or SimpleContext()
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**REG), ctx)
    out = narmax_ope({"regressors": regs}, OpeParams(criterion="bic", **{"selection": "one_step", **ope}), ctx)
    return Model.from_table(out["model"]), ctx


def within(model: Model, truth: dict[str, float], k: float = 3.0) -> dict[str, float]:
    """Per true term, how many standard errors the estimate is from the truth."""
    index = {key(t): i for i, t in enumerate(model.terms)}
    return {t: abs(model.coefficients[index[key(t)]] - c) / model.std_errors[index[key(t)]] for t, c in truth.items()}


@pytest.mark.slow
def test_literature_system_recovered_with_its_noise_terms():
    model, ctx = identify(literature(), noise_lags=2, noise_degree=2)
    proc, noise = model.process(), model.noise()
    assert {key(t) for t in proc.terms} == {key(t) for t in ("y(k-1)", "u(k-2)", "u(k-1)^2")}
    assert {key(t) for t in noise.terms} == {key(t) for t in ("e(k-1)", "u(k-1)*e(k-2)")}
    truth = {"y(k-1)": 0.5, "u(k-2)": 1.0, "u(k-1)^2": 0.1, "e(k-1)": 0.5, "u(k-1)*e(k-2)": 0.2}
    assert max(within(model, truth).values()) < 3.0
    assert model.meta["noise_converged"] is True and ctx.metrics["y.noise_converged"] is True
    assert ctx.metrics["y.noise_iterations"] == model.meta["noise_iterations"] <= 20


def test_coloured_noise_biases_narx_and_not_narmax():
    df = quickstart()
    narx, _ = identify(df)
    narmax, _ = identify(df, noise_lags=2)
    assert within(narx, {"y(k-1)": 0.2})["y(k-1)"] > 3.0  # e(k) correlates with y(k-1): biased
    assert max(within(narmax, QUICKSTART).values()) < 3.0
    assert [key(t) for t in narmax.noise().terms] == ["e(k-1)"]
    assert abs(narmax.coefficient("e(k-1)") - 0.8) < 3 * narmax.std_errors[list(narmax.terms).index("e(k-1)")]


@pytest.mark.slow
def test_coloured_noise_exact_structure_more_often_with_the_noise_model():
    """The first five seeds (not chosen): exact process structures, NARX vs NARMAX, both by BIC."""
    truth = {key(t) for t in QUICKSTART}
    exact = {0: 0, 2: 0}
    for seed in range(5):
        df = quickstart(seed=seed)
        for lags in exact:
            model, _ = identify(df, noise_lags=lags, max_terms=10)
            exact[lags] += {key(t) for t in model.process().terms} == truth
    assert exact[2] >= 4 and exact[0] <= 1, exact


@pytest.mark.slow
def test_residual_tests_pass_with_the_noise_model_and_fail_without():
    """Billings' tests on fresh data: NARX residuals keep the coloured noise (a spike at lag 1), NARMAX's do not.

    Each test rejects white residuals 5% of the time by design, so the NARMAX side asserts
    no spike at the 1% level (Bonferroni ``p_max``) rather than a clean sheet of five passes.
    """
    train, test = quickstart(seed=1), quickstart(seed=2)
    tests = {}
    for lags in (0, 2):
        model, _ = identify(train, noise_lags=lags)
        result = validate({"y": model}, test, ValidationSettings(modes=("one_step",), max_lag=20), episode=None)
        tests[lags] = {r["test"]: r for r in result.residual_tests.iter_rows(named=True)}
    for name in ("ee", "ue"):
        assert not tests[0][name]["passed"] and tests[0][name]["p_max"] < 1e-6
        assert tests[2][name]["p_max"] > 0.01
    assert tests[0]["ee"]["lag_at_max"] == 1
    assert sum(not r["passed"] for r in tests[2].values()) < sum(not r["passed"] for r in tests[0].values())


def test_default_is_narx_unchanged_and_all_process():
    df = quickstart()
    default, _ = identify(df)
    zero, _ = identify(df, noise_lags=0)
    assert default == zero and not default.has_noise
    assert set(default.kinds) == {"process"} and default.process() is default
    assert "noise_iterations" not in default.meta


@pytest.mark.slow
def test_tsqr_and_direct_agree_on_the_noise_model():
    df = literature(n=1500)
    a, _ = identify(df, noise_lags=2, noise_degree=2, algorithm="tsqr")
    b, _ = identify(df, noise_lags=2, noise_degree=2, algorithm="direct")
    assert a.terms == b.terms and a.kinds == b.kinds
    np.testing.assert_allclose(a.coefficients, b.coefficients, rtol=1e-9, atol=1e-12)


def test_not_converged_is_reported_and_warned():
    model, ctx = identify(quickstart(n=1000), noise_lags=2, noise_max_iter=1)
    assert model.meta["noise_converged"] is False and ctx.metrics["y.noise_iterations"] == 1
    assert any("did not converge in 1 iterations" in w for w in ctx.warnings)


def test_kind_column_round_trip_old_tables_and_equation():
    model, _ = identify(literature(n=1500), noise_lags=2, noise_degree=2)
    table = Table(*models_to_frame(model))
    assert table.df["kind"].to_list() == list(model.kinds)
    back = models_from_table(table)["y"]
    assert back == model and back.noise().terms == model.noise().terms
    old = Table(table.df.drop("kind"), table.meta)
    assert set(models_from_table(old)["y"].kinds) == {"process"}  # written before noise models: all process
    eq = model.equation()
    head, _, tail = eq.partition("; noise: ")
    assert "e(" not in head and "e(n-1)" in tail and tail.endswith("+ e(n)")


def test_noise_kind_must_read_e_and_e_is_no_column_name():
    with pytest.raises(ValueError, match="does not read the residual 'e'"):
        Model("y", ("u(k-1)",), [1.0], kinds=("noise",))
    data = pl.DataFrame({"e": np.arange(10.0), "y": np.arange(10.0)})
    ctx = SimpleContext()
    with pytest.raises((ValueError, ConfigError, DataError), match="'e' cannot be an input or output"):
        narmax_regressors({"data": Table(data)}, RegressorsParams(inputs=["e"], output="y", degree=1, input_lags=1), ctx)


def test_noise_candidates_and_lags_stay_inside_episodes():
    assert noise_candidates([("u", 1)], 2, 1) == ["e(k-1)", "e(k-2)"]
    assert noise_candidates([("u", 1)], 1, 2) == ["e(k-1)", "u(k-1)*e(k-1)", "e(k-1)^2"]
    df = pl.DataFrame({"episode": [0, 0, 0, 1, 1, 1], "k": [2, 3, 5, 2, 3, 4], "u(k-1)": [1.0] * 6})
    assert runs_of(df["episode"].to_numpy(), df["k"].to_numpy()).tolist() == [0, 2, 3, 6]
    cols = NoiseColumns(df, ["e(k-1)"], df["episode"].to_numpy())
    e = np.arange(1.0, 7.0)
    # k=5 follows a dropped row and episode 1 starts afresh: both read e = 0
    assert cols.build(e)[:, 0].tolist() == [0.0, 1.0, 0.0, 0.0, 4.0, 5.0]


def test_residuals_solve_the_recursion_exactly():
    rng = np.random.default_rng(3)
    n = 400
    r, u = rng.normal(size=n), rng.normal(size=n)
    df = pl.DataFrame({"episode": [0] * n, "k": np.arange(n), "u(k-1)": u})
    cols = NoiseColumns(df, ["e(k-1)", "e(k-2)", "u(k-1)*e(k-2)"], df["episode"].to_numpy())
    coef = {"e(k-1)": 0.6, "e(k-2)": -0.2, "u(k-1)*e(k-2)": 0.3}
    got = cols.residuals(r, coef, np.zeros(n), tol=1e-12)
    want = np.zeros(n)
    for k in range(n):
        e1, e2 = (want[k - 1] if k >= 1 else 0.0), (want[k - 2] if k >= 2 else 0.0)
        want[k] = r[k] - 0.6 * e1 + 0.2 * e2 - 0.3 * u[k] * e2
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_one_step_uses_the_noise_part_and_free_run_ignores_it():
    model = Model("y", ("y(k-1)", "e(k-1)"), [0.5, 0.8])
    rng = np.random.default_rng(4)
    y = rng.normal(size=(50, 2))
    proc = np.full_like(y, np.nan)
    proc[1:] = 0.5 * y[:-1]
    pred = one_step_noise(model.noise(), y, proc, {"y": y}, start=1)
    e = np.zeros_like(y)
    for k in range(1, 50):
        e[k] = y[k] - 0.5 * y[k - 1] - 0.8 * e[k - 1]
    np.testing.assert_allclose(pred[1:], (y - e)[1:], atol=1e-9)
    seg = Segments.from_arrays([{"y": y[:, 0]}, {"y": y[:, 1]}])
    np.testing.assert_array_equal(free_run({"y": model}, seg)["y"], free_run({"y": model.process()}, seg)["y"])


def test_a_diverging_noise_model_stops_with_a_warning():
    """A selection whose noise part is not invertible (|c| > 1): residuals explode, ELS stops and says so."""
    from dataclasses import replace

    from plugins.narmax.estimation.extended_least_squares import NoiseSettings, els_iterations
    from plugins.narmax.selection.select import select_model

    n = 1000
    rng = np.random.default_rng(5)
    u = rng.normal(size=n)
    y = u + 0.1 * rng.normal(size=n)
    df = pl.DataFrame({"episode": [0] * n, "k": np.arange(n), "u(k-1)": u})
    cols = NoiseColumns(df, ["e(k-1)"], df["episode"].to_numpy())
    start = select_model(u[:, None], y, ["u(k-1)"], n)
    bad = replace(start, terms=["u(k-1)", "e(k-1)"], coefficients=np.array([1.0, 3.0]))
    sel, fit = els_iterations(start, y, u[:, None], ["u(k-1)"], cols, lambda Z: bad, NoiseSettings(1))
    assert not fit.converged and fit.selections == 1
    assert any("diverge" in w for w in sel.warnings)


@pytest.mark.slow
def test_mimo_each_output_gets_its_own_noise_model_and_validate_stage_uses_it():
    from plugins.narmax.stages import ValidateParams, narmax_validate

    rng = np.random.default_rng(6)
    n = 3000
    u, nu = rng.uniform(-1, 1, n), rng.normal(0, 0.2, (n, 2))
    ea = np.r_[0.0, 0.8 * nu[:-1, 0]] + nu[:, 0]
    a, b = np.zeros(n), np.zeros(n)
    for k in range(2, n):
        a[k] = 0.5 * a[k - 1] + 0.8 * u[k - 1] + ea[k]
        b[k] = 0.3 * b[k - 1] + 0.4 * a[k - 1] + nu[k, 1]  # white noise: no noise terms
    df = pl.DataFrame({"episode": np.repeat([0, 1, 2], n // 3), "u": u, "a": a, "b": b})
    ctx = SimpleContext()
    reg = {"inputs": ["u"], "output": ["a", "b"], "degree": 2, "input_lags": [1, 2], "output_lags": 2}
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg), ctx)
    r2 = {}
    for lags in (0, 2):
        table = narmax_ope({"regressors": regs}, OpeParams(selection="one_step", noise_lags=lags), ctx)["model"]
        models = models_from_table(table)
        if lags:
            assert [key(t) for t in models["a"].noise().terms] == ["e(k-1)"] and not models["b"].has_noise
            assert abs(models["a"].coefficient("e(k-1)") - 0.8) < 0.05
        out = narmax_validate({"models": table, "data": Table(df)},
                           ValidateParams(mode="one_step", plot=False, correlation_tests=False), ctx)
        r2[lags] = out["metrics"].df.filter(pl.col("output") == "a")["r2"].item()
    assert r2[2] > r2[0]  # the noise part predicts the coloured part of the next sample


def test_noise_model_needs_the_step_column():
    ctx = SimpleContext()
    regs = narmax_regressors({"data": Table(quickstart(n=200))}, RegressorsParams(**REG), ctx)
    with pytest.raises(DataError, match="step column 'k'"):
        narmax_ope({"regressors": regs.with_df(regs.df.drop("k"))}, OpeParams(selection="one_step", noise_lags=1), ctx)


def test_alternating_structures_stop_at_the_best_of_the_cycle():
    from dataclasses import replace

    from plugins.narmax.estimation.extended_least_squares import NoiseSettings, els_iterations
    from plugins.narmax.selection.select import select_model

    n = 500
    rng = np.random.default_rng(7)
    u = rng.normal(size=n)
    y = u + 0.1 * rng.normal(size=n)
    df = pl.DataFrame({"episode": [0] * n, "k": np.arange(n), "u(k-1)": u})
    cols = NoiseColumns(df, ["e(k-1)", "e(k-2)"], df["episode"].to_numpy())
    start = select_model(u[:, None], y, ["u(k-1)"], n)
    one = replace(start, terms=["u(k-1)", "e(k-1)"], coefficients=np.array([1.0, 0.1]), criterion_value=-5.0)
    two = replace(start, terms=["u(k-1)", "e(k-2)"], coefficients=np.array([1.0, 0.1]), criterion_value=-7.0)
    calls = iter([one, two] * 10)
    sel, fit = els_iterations(start, y, u[:, None], ["u(k-1)"], cols, lambda Z: next(calls), NoiseSettings(2))
    assert sel.terms == ["u(k-1)", "e(k-2)"] and not fit.converged and fit.selections == 3
    assert any("alternate between 2 structures (differing in e(k-1), e(k-2))" in w for w in sel.warnings)
