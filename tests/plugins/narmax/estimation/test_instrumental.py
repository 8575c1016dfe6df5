"""IV estimates on a simulated closed loop with a known plant: consistent where least squares is biased."""

import numpy as np
import pytest

from plugins.errors import InputError
from plugins.narmax.estimation.instrumental import instrument_matrix, iv_fit, lagged

A, B, C, K = 0.8, 0.5, 0.7, 0.6  # plant y(k) = A y(k-1) + B u(k-1) + e(k), e = w(k) + C w(k-1); u = -K y + r


def closed_loop(n: int, seed: int):
    rng = np.random.default_rng(seed)
    w, r = rng.normal(0, 0.1, n), rng.normal(0, 0.3, n)
    y, u = np.zeros(n), np.zeros(n)
    for k in range(1, n):
        y[k] = A * y[k - 1] + B * u[k - 1] + w[k] + C * w[k - 1]
        u[k] = -K * y[k] + r[k]
    return y, u, r


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_iv_with_the_excitation_is_consistent_where_least_squares_is_biased(seed):
    y, u, r = closed_loop(20_000, seed)
    x = np.column_stack([y[2:-1], u[2:-1]])
    target = y[3:]
    ls = np.linalg.lstsq(x, target, rcond=None)[0]
    fit = iv_fit(x, target, np.column_stack([r[2:-1], r[1:-2]]))
    assert abs(ls[0] - A) > 0.08  # feedback of coloured noise biases LS
    assert fit.coefficients == pytest.approx([A, B], abs=4 * fit.std_errors.max() + 0.01)
    assert 0.3 < fit.strength <= 1.0


def test_with_as_many_instruments_as_terms_it_is_the_basic_iv_estimate():
    rng = np.random.default_rng(4)
    x, z = rng.normal(size=(500, 2)), rng.normal(size=(500, 2))
    x += 0.5 * z
    y = x @ [1.0, -2.0] + rng.normal(size=500)
    assert iv_fit(x, y, z).coefficients == pytest.approx(np.linalg.solve(z.T @ x, z.T @ y))


def test_weak_or_too_few_instruments_are_errors():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(200, 3))
    with pytest.raises(InputError, match="at least as many instruments as terms"):
        iv_fit(x, x[:, 0], x[:, :2])
    with pytest.raises(InputError, match="rank-deficient"):
        iv_fit(x, x[:, 0], np.column_stack([x[:, 0], x[:, 0], x[:, 1]]))


def test_lagged_never_crosses_an_episode_start():
    col = np.arange(6.0)
    starts = np.array([0, 0, 0, 3, 3, 3])
    out = lagged(col, (1, 2), starts)
    assert np.isnan(out[[0, 3], 0]).all() and out[1, 0] == 0 and out[5, 1] == 3
    assert np.isnan(out[[0, 1, 3, 4], 1]).all()


def test_instrument_matrix_has_every_monomial():
    z = instrument_matrix([np.array([1.0, 2.0]), np.array([3.0, 4.0])], degree=2)
    assert z.shape == (2, 6)  # 1, a, b, a^2, ab, b^2
    assert z[1].tolist() == [1.0, 2.0, 4.0, 4.0, 8.0, 16.0]


def _closed_loop_frame(n_episodes: int = 8, n: int = 1500, seed: int = 0):
    import polars as pl

    frames = []
    for ep in range(n_episodes):
        y, u, r = closed_loop(n, seed * 100 + ep)
        frames.append(pl.DataFrame({"episode": ep, "y": y, "u": u, "r": r}))
    return pl.concat(frames)


def test_the_stages_estimate_a_known_closed_loop_plant_with_the_excitation_as_instrument():
    from pipeline import SimpleContext, Table
    from plugins.narmax.model import models_from_table
    from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors

    data = _closed_loop_frame()
    ctx = SimpleContext()
    reg = {"inputs": ["u"], "output": "y", "degree": 1, "input_lags": [1], "output_lags": 1, "constant": False}
    ls_table = narmax_regressors({"data": Table(data)}, RegressorsParams(**reg), ctx)
    iv_table = narmax_regressors({"data": Table(data)}, RegressorsParams(**reg, instruments=["r"]), ctx)
    assert iv_table.meta["instruments"] == ["r(k-1)", "r(k-2)", "r(k-3)"]
    ls = models_from_table(narmax_ope({"regressors": ls_table}, OpeParams(selection="one_step", n_terms=2, criterion="n_terms"), ctx)["model"])["y"]
    iv = models_from_table(narmax_ope({"regressors": iv_table}, OpeParams(selection="one_step", n_terms=2, criterion="n_terms",
                                                                            estimator="iv"), ctx)["model"])["y"]
    assert abs(ls.coefficient("y(k-1)") - A) > 0.08
    assert iv.coefficient("y(k-1)") == pytest.approx(A, abs=0.03)
    assert iv.coefficient("u(k-1)") == pytest.approx(B, abs=0.03)
    assert ctx.metrics["y.iv_strength"] > 0.3


def test_iv_settings_that_cannot_work_say_what_to_change():
    from pydantic import ValidationError

    from pipeline import DataError, SimpleContext, Table
    from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors

    with pytest.raises(ValidationError, match="selection: one_step and no noise"):
        OpeParams(estimator="iv", noise_lags=2)
    data = _closed_loop_frame(2, 200)
    reg = {"inputs": ["u"], "output": "y", "degree": 1, "input_lags": [1], "output_lags": 1}
    with pytest.raises(DataError, match=r"instrument column\(s\) \['excitation'\] not in the data"):
        narmax_regressors({"data": Table(data)}, RegressorsParams(**reg, instruments=["excitation"]), SimpleContext())
    table = narmax_regressors({"data": Table(data)}, RegressorsParams(**reg), SimpleContext())
    with pytest.raises(DataError, match="add `instruments: \\[...\\]`"):
        narmax_ope({"regressors": table}, OpeParams(selection="one_step", estimator="iv"), SimpleContext())
