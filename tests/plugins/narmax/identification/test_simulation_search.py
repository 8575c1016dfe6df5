"""Simulation-error selection: a system where one-step selection picks a spurious term and free-run does not."""

import numpy as np
import polars as pl
import pytest

from plugins.narmax.basis.regressors import CandidateSpec, build_regressors
from plugins.narmax.estimation.r_factor import r_factor
from plugins.narmax.identification.simulation_search import simulation_selection
from plugins.narmax.selection.free_run_scorer import FreeRunScorer, training_segments
from plugins.narmax.selection.outputs import select_from_table
from plugins.narmax.types import CandidateTable, FreeRunSearch, Rules

FIRST_TERM = FreeRunSearch(start="first_term")

TRUE = ["y(k-2)", "u(k-1)", "y(k-2)*u(k-1)"]


def output_error_data(episodes: int = 10, n: int = 200, seed: int = 0) -> pl.DataFrame:
    """x(k) = 0.75 x(k-2) + 0.25 u(k-1) - 0.2 x(k-2) u(k-1), measured with white noise (Piroddi-Spinelli style)."""
    rng = np.random.default_rng(seed)
    parts = []
    for ep in range(episodes):
        u = rng.uniform(-1, 1, n)
        x = np.zeros(n)
        for k in range(2, n):
            x[k] = 0.75 * x[k - 2] + 0.25 * u[k - 1] - 0.2 * x[k - 2] * u[k - 1]
        parts.append(pl.DataFrame({"episode": ep, "u": u, "y": x + 0.1 * rng.standard_normal(n)}))
    return pl.concat(parts)


@pytest.fixture(scope="module")
def problem():
    df = output_error_data()
    spec = CandidateSpec.build(["u"], "y", 2, input_lags=2, output_lags=2)
    rm = build_regressors(df, spec)
    meta = {**spec.meta(), "candidates": rm.candidates}
    sel = select_from_table(rm.df, rm.candidates, ["y"], Rules(criterion="bic", max_terms=10))
    return rm, meta, sel


def test_one_step_picks_a_spurious_term_free_run_does_not(problem):
    rm, meta, sel = problem
    assert set(TRUE) < set(sel[0].terms)  # one step: the true terms and a spurious one
    out, summary = simulation_selection(CandidateTable(rm.df, meta, ("y",)), sel, FIRST_TERM)
    assert sorted(out[0].terms) == sorted(TRUE)
    assert out[0].chosen_from == "free_run"
    assert summary["free_run_error"] <= summary["one_step_error"]


def test_refinement_on_the_simulation_error_removes_the_noise_bias(problem):
    rm, meta, sel = problem
    (ls,), _ = simulation_selection(CandidateTable(rm.df, meta, ("y",)), sel, FIRST_TERM)
    (refined,), summary = simulation_selection(CandidateTable(rm.df, meta, ("y",)), sel, FreeRunSearch(start="first_term", refine=True))
    truth = {"y(k-2)": 0.75, "u(k-1)": 0.25, "y(k-2)*u(k-1)": -0.2}
    gap = lambda s: max(abs(c - truth[t]) for t, c in zip(s.terms, s.coefficients, strict=True))  # noqa: E731
    assert summary["refined"] and gap(refined) < 0.03 < gap(ls)  # least squares: 0.63 for 0.75


def test_batched_free_runs_agree_with_one_at_a_time(problem):
    rm, meta, _ = problem
    seg = training_segments(rm.df, rm.candidates, ["y"])
    assert seg.n == 10 and seg.lengths.tolist() == [200] * 10  # every sample, rebuilt from the lagged columns
    R = r_factor(rm.df, [*rm.candidates, "y"], 50_000)
    search = FreeRunScorer(R, rm.candidates, ["y"], rm.df.height, seg, {})
    trials = [{"y": TRUE}, {"y": TRUE[:2]}, {"y": ["y(k-1)", "u(k-2)", "y(k-2)^2"]}]
    batched = search.batch_errors(trials)
    np.testing.assert_allclose(batched, [search.score(t) for t in trials], rtol=1e-10)


def test_loop_models_close_the_loop_in_the_batched_free_run(problem):
    from plugins.narmax.model import Model
    from plugins.narmax.simulation.prediction import free_run

    rm, meta, _ = problem
    seg = training_segments(rm.df, rm.candidates, ["y"])
    R = r_factor(rm.df, [*rm.candidates, "y"], 50_000)
    loop = {"u": Model("u", ("y(k-1)",), [-0.5])}  # a fixed feedback law replaces the logged input
    search = FreeRunScorer(R, rm.candidates, ["y"], rm.df.height, seg, {}, loop=loop)
    models = {**search.fit({"y": TRUE}), **loop}
    sim = free_run(models, seg)["y"]
    mask = seg.valid()
    mask[:2] = False
    expected = np.mean((sim[mask] - seg.data["y"][mask]) ** 2) / np.var(seg.data["y"][mask])
    assert search.score({"y": TRUE}) == pytest.approx(expected, rel=1e-10)


def test_refinement_jacobians_batched_give_scipys_iterations_bit_for_bit(monkeypatch):
    """The finite-difference Jacobian's free runs side by side (scipy's ``workers``) change no bit of the result."""
    from plugins.narmax.selection import free_run_scorer as simulation_error

    df = output_error_data(episodes=20, n=120, seed=3)  # 20 segments: the free run steps numpy rows
    spec = CandidateSpec.build(["u"], "y", 2, input_lags=2, output_lags=2)
    rm = build_regressors(df, spec)
    meta = {**spec.meta(), "candidates": rm.candidates}
    sel = select_from_table(rm.df, rm.candidates, ["y"], Rules(criterion="bic", max_terms=10))
    calls = []
    real = simulation_error._batched_differences

    def counted(*args):
        out = real(*args)
        calls.append(bool(out))
        if out:  # every batch of perturbed vectors against the one-at-a-time residuals
            workers = out["workers"]

            def checked(fun, xs):
                xs = list(xs)
                got = workers(fun, xs)
                assert all(g.tobytes() == fun(x).tobytes() for g, x in zip(got, xs, strict=True))
                return got

            out = {"workers": checked}
        return out

    monkeypatch.setattr(simulation_error, "_batched_differences", counted)
    (batched,), s1 = simulation_selection(CandidateTable(rm.df, meta, ("y",)), sel, FreeRunSearch(start="first_term", refine=True))
    monkeypatch.setattr(simulation_error, "_batched_differences", lambda *a: {})
    (plain,), s2 = simulation_selection(CandidateTable(rm.df, meta, ("y",)), sel, FreeRunSearch(start="first_term", refine=True))
    assert calls == [True] and s1["refined"]
    assert batched.terms == plain.terms
    assert np.asarray(batched.coefficients).tobytes() == np.asarray(plain.coefficients).tobytes()
    assert s1["free_run_error"] == s2["free_run_error"]
