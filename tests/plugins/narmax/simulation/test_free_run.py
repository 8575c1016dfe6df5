"""Free-run simulation and one-step prediction: known systems reproduced exactly,
coupled outputs, episode resets, vectorised equals per-episode."""

import warnings

import numpy as np
import polars as pl
import pytest

from plugins.narmax.model import Model
from plugins.narmax.simulation.prediction import (
    Segments,
    evaluation_order,
    free_run,
    one_step,
    segments_from_frame,
)


def simulate_nonlinear(u, y0=(0.0, 0.0)):
    """y(k) = -0.605 y(k-1) - 0.163 y(k-2)^2 + 0.588 u(k-1) - 0.240 u(k-2) (issue 5)."""
    y = np.zeros(u.size)
    y[:2] = y0
    for k in range(2, u.size):
        y[k] = -0.605 * y[k - 1] - 0.163 * y[k - 2] ** 2 + 0.588 * u[k - 1] - 0.240 * u[k - 2]
    return y


NONLINEAR = Model("y", ("y(k-1)", "y(k-2)^2", "u(k-1)", "u(k-2)"), np.array([-0.605, -0.163, 0.588, -0.240]))


def test_linear_system_reproduced_exactly():
    rng = np.random.default_rng(0)
    u = rng.normal(size=400)
    y = np.zeros(400)
    y[0] = 0.3
    for k in range(1, 400):
        y[k] = 0.2 + 0.9 * y[k - 1] + 0.5 * u[k - 1] + 0.1 * u[k]
    model = Model("y", ("1", "y(k-1)", "u(k-1)", "u(k)"), np.array([0.2, 0.9, 0.5, 0.1]))
    seg = Segments.from_arrays([{"y": y, "u": u}])
    sim = free_run({"y": model}, seg)["y"][:, 0]
    np.testing.assert_allclose(sim, y, rtol=1e-13, atol=1e-13)
    assert sim[0] == y[0]  # the reset: real data before the first prediction


def test_nonlinear_system_reproduced_exactly_and_one_step_too():
    u = np.random.default_rng(1).uniform(-1, 1, 1000)
    y = simulate_nonlinear(u)
    seg = Segments.from_arrays([{"y": y, "u": u}])
    np.testing.assert_allclose(free_run({"y": NONLINEAR}, seg)["y"][:, 0], y, rtol=1e-13, atol=1e-15)
    pred = one_step({"y": NONLINEAR}, seg)["y"][:, 0]
    assert np.isnan(pred[:2]).all()
    np.testing.assert_allclose(pred[2:], y[2:], rtol=1e-13, atol=1e-15)


def test_free_run_feeds_back_its_own_outputs_one_step_does_not():
    u = np.random.default_rng(2).uniform(-1, 1, 300)
    y = simulate_nonlinear(u)
    measured = y + np.random.default_rng(3).normal(0, 0.05, y.size)
    seg = Segments.from_arrays([{"y": measured, "u": u}])
    sim = free_run({"y": NONLINEAR}, seg)["y"][:, 0]
    # from the two real initial values on, the simulation ignores the noisy outputs
    np.testing.assert_allclose(sim[2:], simulate_nonlinear(u, y0=measured[:2])[2:], rtol=1e-12, atol=1e-14)
    pred = one_step({"y": NONLINEAR}, seg)["y"][:, 0]
    k = np.arange(2, y.size)
    want = -0.605 * measured[k - 1] - 0.163 * measured[k - 2] ** 2 + 0.588 * u[k - 1] - 0.240 * u[k - 2]
    np.testing.assert_allclose(pred[2:], want, rtol=1e-13)


def coupled_truth(u, n):
    """y1 reads y2 at lag 1; y2 reads y1 at lag 0 (so y1 must be computed first)."""
    y1, y2 = np.zeros(n), np.zeros(n)
    y1[0], y2[0] = 0.5, -0.2
    for k in range(1, n):
        y1[k] = 0.5 * y1[k - 1] + 0.3 * y2[k - 1] + u[k - 1]
        y2[k] = 0.8 * y2[k - 1] - 0.2 * y1[k] + 0.1 * y1[k] * u[k]
    return y1, y2


COUPLED = {
    # listed in the "wrong" order on purpose: evaluation order must put y1 first
    "y2": Model("y2", ("y2(k-1)", "y1(k)", "y1(k)*u(k)"), np.array([0.8, -0.2, 0.1])),
    "y1": Model("y1", ("y1(k-1)", "y2(k-1)", "u(k-1)"), np.array([0.5, 0.3, 1.0])),
}


def test_coupled_two_output_system():
    u = np.random.default_rng(4).uniform(-1, 1, 500)
    y1, y2 = coupled_truth(u, 500)
    assert evaluation_order(COUPLED) == ["y1", "y2"]
    seg = Segments.from_arrays([{"y1": y1, "y2": y2, "u": u}])
    sim = free_run(COUPLED, seg)
    np.testing.assert_allclose(sim["y1"][:, 0], y1, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sim["y2"][:, 0], y2, rtol=1e-12, atol=1e-14)
    ref = free_run(COUPLED, seg, method="evaluate")
    np.testing.assert_allclose(ref["y2"], sim["y2"], rtol=1e-13, atol=1e-15)


def test_perception_models_of_table5_driven_by_commands():
    """d, alpha, beta from their past and v(k-1), omega(k-1): the paper's Table 5 structure."""
    models = {
        "d": Model("d", ("1", "d(k-1)", "v(k-1)"), np.array([0.21, 1.05, -2.25])),
        "alpha": Model("alpha", ("alpha(k-1)", "omega(k-1)"), np.array([1.03, 0.3])),
        "beta": Model("beta", ("beta(k-1)", "alpha(k-1)"), np.array([0.96, -0.1])),
    }
    rng = np.random.default_rng(5)
    n = 60
    v, omega = rng.uniform(0.1, 0.2, n), rng.uniform(-0.3, 0.3, n)
    d, alpha, beta = np.zeros(n), np.zeros(n), np.zeros(n)
    d[0], alpha[0], beta[0] = 2.0, 0.2, -0.3
    for k in range(1, n):
        d[k] = 0.21 + 1.05 * d[k - 1] - 2.25 * v[k - 1]
        alpha[k] = 1.03 * alpha[k - 1] + 0.3 * omega[k - 1]
        beta[k] = 0.96 * beta[k - 1] - 0.1 * alpha[k - 1]
    noisy = {name: x + rng.normal(0, 0.01, n) for name, x in (("d", d), ("alpha", alpha), ("beta", beta))}
    noisy = {k: np.r_[[t[0]], x[1:]] for (k, x), t in zip(noisy.items(), (d, alpha, beta), strict=True)}
    seg = Segments.from_arrays([{**noisy, "v": v, "omega": omega}])
    sim = free_run(models, seg)
    for name, truth in (("d", d), ("alpha", alpha), ("beta", beta)):
        np.testing.assert_allclose(sim[name][:, 0], truth, rtol=1e-12, atol=1e-12)


def test_each_episode_restarts_from_its_real_data():
    u1, u2 = np.random.default_rng(6).uniform(-1, 1, (2, 200))
    ya, yb = simulate_nonlinear(u1, (0.1, -0.1)), simulate_nonlinear(u2, (0.8, 0.4))
    df = pl.DataFrame({"episode": [1] * 200 + [2] * 200, "y": np.r_[ya, yb], "u": np.r_[u1, u2]})
    seg, dropped = segments_from_frame(df, ["y", "u"])
    assert dropped == 0 and seg.episode == [1, 2]
    sim = free_run({"y": NONLINEAR}, seg)["y"]
    np.testing.assert_allclose(sim[:, 0], ya, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sim[:, 1], yb, rtol=1e-12, atol=1e-14)
    # chained into one episode instead, the second part would continue from the first
    one = segments_from_frame(df.with_columns(pl.lit(0).alias("episode")), ["y", "u"])[0]
    chained = free_run({"y": NONLINEAR}, one)["y"][:, 0]
    assert abs(chained[201] - yb[1]) > 1e-3


@pytest.mark.parametrize("n_episodes", [3, 24])
def test_vectorised_across_episodes_equals_per_episode_loop(n_episodes):
    rng = np.random.default_rng(7)
    series = []
    for _ in range(n_episodes):
        n = int(rng.integers(5, 120))  # uneven lengths: padding must not leak
        u = rng.uniform(-1, 1, n)
        series.append({"y": simulate_nonlinear(u, tuple(rng.normal(0, 0.3, 2))) + rng.normal(0, 0.01, n), "u": u})
    seg = Segments.from_arrays(series)
    vec = free_run({"y": NONLINEAR}, seg, vectorise=True)["y"]
    loop = free_run({"y": NONLINEAR}, seg, vectorise=False)["y"]
    ref = free_run({"y": NONLINEAR}, seg, method="evaluate")["y"]
    np.testing.assert_array_equal(np.isnan(vec), ~seg.valid())
    np.testing.assert_allclose(vec, loop, rtol=1e-14, atol=0)
    np.testing.assert_allclose(vec, ref, rtol=1e-14, atol=0)
    for s in range(seg.n):
        alone = free_run({"y": NONLINEAR}, seg.select([s]))["y"][:, 0]
        np.testing.assert_allclose(vec[: seg.lengths[s], s], alone, rtol=1e-14, atol=0)


def test_segments_split_at_gaps_and_keep_positions():
    df = pl.DataFrame(
        {
            "episode": ["b", "a", "b", "b", "a", "b", "b"],
            "y": [1.0, 10.0, 2.0, None, 11.0, 4.0, 5.0],
            "u": [0.1, 0.2, 0.3, 0.4, np.nan, 0.6, 0.7],
        }
    )
    seg, dropped = segments_from_frame(df, ["y", "u"])
    assert dropped == 2  # b's null y, a's NaN u
    assert seg.episode == ["b", "b", "a"]
    assert seg.lengths.tolist() == [2, 2, 1]
    assert seg.k0.tolist() == [0, 3, 0]
    np.testing.assert_array_equal(seg.data["y"][:, 0], [1.0, 2.0])
    np.testing.assert_array_equal(seg.data["y"][:, 1], [4.0, 5.0])


def test_static_and_constant_models_and_no_episode_column():
    df = pl.DataFrame({"x": [1.0, 2.0, 3.0], "c": [0.0, 0.0, 0.0]})
    seg, _ = segments_from_frame(df, ["x", "c"], episode=None)
    assert seg.episode == [0]
    models = {"c": Model("c", ("1", "x(k)"), np.array([0.5, 2.0]))}
    np.testing.assert_allclose(free_run(models, seg)["c"][:, 0], [2.5, 4.5, 6.5])
    np.testing.assert_allclose(one_step(models, seg)["c"][:, 0], [2.5, 4.5, 6.5])
    const = {"c": Model("c", ("1",), np.array([7.0]))}
    np.testing.assert_allclose(one_step(const, seg)["c"][:, 0], [7.0] * 3)


def test_algebraic_loops_are_rejected():
    loop = {
        "a": Model("a", ("b(k)",), np.array([0.5])),
        "b": Model("b", ("a(k)",), np.array([0.5])),
    }
    with pytest.raises(ValueError, match="algebraic loop"):
        evaluation_order(loop)
    with pytest.raises(ValueError, match="its own current output"):
        evaluation_order({"a": Model("a", ("a(k)",), np.array([0.5]))})


@pytest.mark.parametrize("term", ["y(k-1)^2", "y(k-1)^5"])
def test_divergence_gives_inf_without_warnings_or_overflow_errors(term):
    unstable = {"y": Model("y", (term,), np.array([10.0]))}
    seg = Segments.from_arrays([{"y": np.full(50, 3.0)}] * 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for vectorise in (True, False):
            sim = free_run(unstable, seg, vectorise=vectorise)["y"]
            assert np.isinf(sim[-1]).all()


def test_position_column_keeps_original_steps_and_splits_at_jumps():
    df = pl.DataFrame({"episode": [0, 0, 0, 0, 0], "step": [5, 6, 7, 9, 10], "y": [1.0, 2.0, 3.0, 4.0, 5.0]})
    seg, dropped = segments_from_frame(df, ["y"], position="step")
    assert dropped == 0
    assert seg.k0.tolist() == [5, 9]
    assert seg.lengths.tolist() == [3, 2]


def test_closed_loop_controller_and_perception_models():
    """Figure 17's 'blind' run: the controller reads the perception models' current
    estimates (lag 0), the perception models read the previous commands (lag 1)."""
    models = {
        "d": Model("d", ("1", "d(k-1)", "v(k-1)"), np.array([0.0, 1.0, -0.1])),
        "alpha": Model("alpha", ("alpha(k-1)", "omega(k-1)"), np.array([1.0, 0.1])),
        "beta": Model("beta", ("beta(k-1)", "alpha(k-1)"), np.array([1.0, -0.05])),
        "v": Model("v", ("d(k)", "1"), np.array([1 / 40, 1 / 10])),
        "omega": Model("omega", ("beta(k)", "alpha(k)"), np.array([0.5, -0.25])),
    }
    order = evaluation_order(models)
    assert order.index("v") > order.index("d") and order.index("omega") > max(order.index("alpha"), order.index("beta"))
    n = 80
    d, a, b, v, w = (np.zeros(n) for _ in range(5))
    d[0], a[0], b[0] = 2.0, 0.3, -0.4
    v[0], w[0] = d[0] / 40 + 0.1, b[0] / 2 - a[0] / 4
    for k in range(1, n):
        d[k] = d[k - 1] - 0.1 * v[k - 1]
        a[k] = a[k - 1] + 0.1 * w[k - 1]
        b[k] = b[k - 1] - 0.05 * a[k - 1]
        v[k] = d[k] / 40 + 0.1
        w[k] = b[k] / 2 - a[k] / 4
    # only the first sample is real; the rest of the logged values must not be read
    junk = np.random.default_rng(8).normal(size=n)
    logged = {name: np.r_[[x[0]], junk[1:]] for name, x in (("d", d), ("alpha", a), ("beta", b), ("v", v), ("omega", w))}
    sim = free_run(models, Segments.from_arrays([logged, logged]))
    for name, x in (("d", d), ("alpha", a), ("beta", b), ("v", v), ("omega", w)):
        np.testing.assert_allclose(sim[name][:, 0], x, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(sim[name][:, 0], sim[name][:, 1])
