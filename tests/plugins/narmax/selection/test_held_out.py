"""Issue 21: model choice by held-out simulation, a simulation search that cannot collapse, refinement by shooting."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline import SimpleContext, Table
from plugins.errors import InputError
from plugins.narmax.estimation import shooting
from plugins.narmax.model import Model
from plugins.narmax.selection.held_out import ENVELOPE, fold_errors, held_out_search, make_folds
from plugins.narmax.simulation.prediction import Segments
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors

F16 = Path(__file__).resolve().parents[4] / "bench" / "data" / "f16.parquet"
SISO = {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2}


def narx(n: int, seed: int, episodes: int = 1) -> pl.DataFrame:
    """y = 0.5 y(k-1) + u(k-1) + 0.3 u(k-1)^2 - 0.2 y(k-2) + w, white input and noise."""
    rng = np.random.default_rng(seed)
    u, w, y = rng.uniform(-1, 1, n), rng.normal(0, 0.02, n), np.zeros(n)
    for k in range(2, n):
        y[k] = 0.5 * y[k - 1] + u[k - 1] + 0.3 * u[k - 1] ** 2 - 0.2 * y[k - 2] + w[k]
    return pl.DataFrame({"episode": np.repeat([f"e{i}" for i in range(episodes)], -(-n // episodes))[:n], "u": u, "y": y})


def regressors(df: pl.DataFrame, spec: dict = SISO) -> Table:
    return narmax_regressors({"data": Table(df)}, RegressorsParams(**spec), SimpleContext())


def ope(regs: Table, **params):
    ctx = SimpleContext()
    out = narmax_ope({"regressors": regs}, OpeParams(**params), ctx)
    return Model.from_table(out["model"]), out, ctx


def test_held_out_recovers_a_known_structure_and_records_its_choice():
    m, out, ctx = ope(regressors(narx(800, 0)), selection="held_out", generators=["one_step", "pruned", "simulation"])
    assert set(m.terms) == {"y(k-1)", "u(k-1)", "u(k-1)^2", "y(k-2)"}
    np.testing.assert_allclose(m.coefficient("u(k-1)^2"), 0.3, atol=0.02)
    assert m.meta["selection"] == "held_out"
    assert m.meta["held_out_generator"] in {"one_step", "pruned", "simulation"}
    assert m.meta["held_out_n_terms"] == 4 and m.meta["held_out_holdout"] == "blocks"
    rows = out["path"].df.filter(pl.col("pass").str.starts_with("held_out"))
    assert rows["selected"].sum() == 1
    chosen = rows.filter(pl.col("selected"))
    assert chosen["held_out_error"][0] == pytest.approx(m.meta["held_out_held_out_error"])
    assert ctx.metrics["held_out.n_terms"] == 4


@pytest.mark.slow
def test_held_out_deals_episodes_to_folds_when_there_are_enough():
    m, _, _ = ope(regressors(narx(900, 1, episodes=3)), selection="held_out", generators=["one_step"])
    assert m.meta["held_out_holdout"] == "episodes"
    assert {p["episode"] for r in m.meta["held_out_fold_ranges"] for p in r["parts"]} == {"e0", "e1", "e2"}


def test_more_folds_than_episodes_is_an_error_saying_what_to_change():
    regs = regressors(narx(600, 2, episodes=2))
    with pytest.raises(Exception, match="lower folds to 2, or set holdout: blocks"):
        ope(regs, selection="held_out", holdout="episodes", holdout_folds=3)


def test_blocks_too_short_for_the_lags_are_an_error_naming_the_largest_usable_folds():
    df = regressors(narx(60, 3)).df
    with pytest.raises(InputError, match=r"lower folds \(at most"):
        make_folds(df, folds=10, mode="blocks", lag=4)
    with pytest.raises(InputError, match="no training rows"):
        make_folds(df.head(0), folds=3, mode="blocks", lag=2)


def test_block_folds_fit_without_their_own_rows_nor_the_rows_whose_lags_read_them():
    df = regressors(narx(300, 4)).df
    folds, _ = make_folds(df, folds=3, mode="blocks", lag=2)
    for f in range(3):
        own = folds.row_fold == f
        assert not (folds.fit_rows[f] & own).any()
        first_next = np.flatnonzero(folds.row_fold == (f + 1))[:2] if f < 2 else []
        assert not folds.fit_rows[f][first_next].any()  # lags of these rows reach into fold f


def test_a_diverging_run_has_a_finite_score_and_a_later_divergence_scores_better():
    df = regressors(narx(600, 5)).df
    meta = {"candidates": [c for c in df.columns if c not in ("episode", "k", "y")], "outputs": ["y"]}
    search, _ = held_out_search(df, meta, ["y"], 3)
    good = {"y": ["y(k-1)", "u(k-1)", "u(k-1)^2", "y(k-2)"]}
    scores = fold_errors(search, [good, {"y": ["y(k-1)^2", "u(k-1)"]}], lag=2)
    assert np.isfinite(scores.pooled).all() and scores.pooled[0] < 0.05
    assert scores.pooled[1] <= ENVELOPE**2 * 2 + 1
    np.testing.assert_allclose(scores.batches.sum(axis=1), scores.pooled)


@pytest.mark.slow
def test_the_simulation_search_cannot_collapse_on_the_aircraft_data():
    """Issue 21: on the F-16 data the search from one term ended at y(n) = 0.97 y(n-1) (free-run error ~1)."""
    df = pl.read_parquet(F16).head(1200).select("x1", "x2", "y")
    spec = {"inputs": ["x1", "x2"], "output": "y", "degree": 1, "input_lags": list(range(1, 10)), "output_lags": 20}
    regs = regressors(df, spec)
    old, _, ctx_old = ope(regs, max_terms=39, selection="free_run", search_start="first_term")
    assert any("ended worse than the one-step choice" in w for w in ctx_old.warnings)
    assert ctx_old.metrics["simulation.free_run_error"] == ctx_old.metrics["simulation.one_step_error"] < 0.2
    new, _, ctx = ope(regs, max_terms=39, selection="free_run")
    assert ctx.metrics["simulation.free_run_error"] <= ctx.metrics["simulation.one_step_error"]
    assert len(new.terms) > 5


def test_linear_shooting_path_equals_the_general_free_run():
    rng = np.random.default_rng(6)
    u, y = rng.normal(size=300), rng.normal(size=300)
    seg = Segments.from_arrays([{"u": u[:200], "y": y[:200]}, {"u": u[200:], "y": y[200:]}])
    m = {"y": Model("y", ("1", "y(k-1)", "y(k-3)", "u(k-1)", "u(k-2)"), np.array([0.1, 0.5, -0.2, 1.0, 0.3]))}
    cut = shooting.windows(seg, 16, 3)
    X = np.vstack([m["y"].coefficients, 1.1 * m["y"].coefficients])
    general = shooting._batched_residuals(m, cut, 3, {"y": 1.0})(X)
    linear = shooting._linear_residuals(m, cut, 3, {"y": 1.0}, shooting._linear_form(m))(X)
    np.testing.assert_allclose(linear, general, atol=1e-12)


def test_shooting_removes_the_output_error_bias_of_least_squares():
    """Output error: y = x + v with x(k) = 0.8 x(k-1) + u(k-1); least squares on y biases the AR coefficient."""
    rng = np.random.default_rng(7)
    n = 2000
    u, x = rng.normal(size=n), np.zeros(n)
    for k in range(1, n):
        x[k] = 0.8 * x[k - 1] + u[k - 1]
    y = x + rng.normal(0, 1.0, n)
    seg = Segments.from_arrays([{"u": u, "y": y}])
    A = np.column_stack([y[:-1], u[:-1]])
    theta = np.linalg.lstsq(A, y[1:], rcond=None)[0]
    assert theta[0] < 0.75  # biased towards zero
    start = {"y": Model("y", ("y(k-1)", "u(k-1)"), theta)}
    refined = shooting.refine_by_shooting(start, seg)["y"]
    np.testing.assert_allclose(refined.coefficients, [0.8, 1.0], atol=0.03)
