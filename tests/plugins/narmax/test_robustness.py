"""Numerical robustness: zero pivots, dependent candidates, units, pruning on correlated inputs."""

import numpy as np
import polars as pl
import pytest

from pipeline import SimpleContext, Table
from plugins.narmax.model import Model, models_from_table
from plugins.narmax.plugin import pipe_format_table
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors


def run(df, reg: dict, ope: dict):
    ctx = SimpleContext()
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg), ctx)
    out = narmax_ope({"regressors": regs}, OpeParams(**{"selection": "one_step", **ope}), ctx)
    return out, ctx


def sectors(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return {f"u{i}": rng.uniform(0.2, 4.0, n) for i in range(1, 4)}


def test_long_run_at_rest_exact_zero_pivots(make_narx, true_narx):
    df = make_narx(600, seed=4)
    df = pl.concat([pl.DataFrame({"u": np.zeros(80), "y": np.zeros(80)}), df])  # 80 samples at rest first
    out, _ = run(df, {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2},
                 {"criterion": "bic"})
    m = Model.from_table(out["model"])
    assert set(m.terms) == set(true_narx)
    assert np.isfinite(out["path"].df.select("err", "cumulative_err", "rss", "aic", "bic").to_numpy()).all()
    for t, c in true_narx.items():
        assert m.coefficient(t) == pytest.approx(c, abs=1e-12)


def test_duplicated_constant_and_zero_columns_are_aliases():
    s = sectors()
    y = 2.0 * s["u1"] - 0.5 * s["u2"] + 1.0
    df = pl.DataFrame({**s, "dup": s["u1"], "wall": np.full(300, 4.0), "none": np.zeros(300), "y": y})
    out, ctx = run(df, {"inputs": ["u1", "dup", "u2", "u3", "wall", "none"], "output": "y", "degree": 1},
                   {"criterion": "n_terms", "n_terms": 6})
    m = Model.from_table(out["model"])
    assert set(m.terms[:3]) == {"u1(k)", "u2(k)", "1"} and "dup(k)" not in m.terms and "wall(k)" not in m.terms
    assert np.isfinite(m.coefficients).all() and np.isfinite(m.std_errors).all()
    assert m.coefficient("u1(k)") == pytest.approx(2.0, abs=1e-10)
    aliases = {r["term"]: r for r in out["aliases"].df.iter_rows(named=True)}
    assert aliases["none(k)"]["alias_of"] is None
    assert aliases["dup(k)"]["alias_of"] == "u1(k)" and aliases["dup(k)"]["combination"] == "1*u1(k)"
    assert aliases["wall(k)"]["alias_of"] == "1" and aliases["wall(k)"]["combination"] == "4*1"
    assert any("dup(k) skipped" in w for w in ctx.warnings)
    # only u3 remained independent after the exact fit: fewer terms than asked, said so
    assert len(m.terms) == 4 and any("fewer than n_terms=6" in w for w in ctx.warnings)


def test_millimetres_give_the_same_model(door):
    mm = door.with_columns(pl.col("d") * 1000.0)
    reg = {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 2}
    metres = models_from_table(run(door, reg, {"criterion": "aic"})[0]["model"])
    millis = models_from_table(run(mm, reg, {"criterion": "aic"})[0]["model"])
    assert metres["v"].terms == millis["v"].terms and metres["omega"].terms == millis["omega"].terms
    assert millis["v"].coefficient("d(k)") == pytest.approx(1 / 40_000, rel=1e-10)
    assert millis["v"].coefficient("1") == pytest.approx(0.1, rel=1e-10)
    np.testing.assert_allclose(millis["v"].errs, metres["v"].errs, rtol=1e-9)


def test_zero_output_gives_an_empty_model_with_a_warning():
    s = sectors()
    out, ctx = run(pl.DataFrame({**s, "y": np.zeros(300)}), {"inputs": ["u1"], "output": "y", "degree": 1},
                   {"criterion": "aic"})
    assert out["model"].df.height == 0 and any("identically zero" in w for w in ctx.warnings)


def test_criterion_minimum_at_max_terms_is_reported():
    rng = np.random.default_rng(0)
    x = {f"x{i}": rng.standard_normal(400) for i in range(12)}
    y = sum((i + 1) * x[f"x{i}"] for i in range(12)) + 0.01 * rng.standard_normal(400)
    out, ctx = run(pl.DataFrame({**x, "y": y}), {"inputs": list(x), "output": "y", "degree": 1},
                   {"criterion": "aic", "max_terms": 5})
    assert out["model"].df.height == 5
    assert any("still falling at max_terms=5" in w for w in ctx.warnings)


def test_backward_pruning_removes_a_proxy_of_correlated_sectors():
    """Neighbouring sectors: s2 ~ (s1 + s3)/2. Greedy ERR takes s2 first and keeps it."""
    rng = np.random.default_rng(7)
    n = 600
    s1, s3 = rng.uniform(0.5, 4, n), rng.uniform(0.5, 4, n)
    s2 = 0.5 * (s1 + s3) + 0.05 * rng.standard_normal(n)
    y = s1 + s3 + 0.01 * rng.standard_normal(n)
    df = pl.DataFrame({"s1": s1, "s2": s2, "s3": s3, "s4": rng.uniform(0.5, 4, n), "y": y})
    reg = {"inputs": ["s1", "s2", "s3", "s4"], "output": "y", "degree": 1, "constant": False}
    fwd = run(df, reg, {"criterion": "n_terms", "n_terms": 2})[0]
    pruned = run(df, reg, {"criterion": "n_terms", "n_terms": 2, "prune": "backward"})[0]
    f, p = Model.from_table(fwd["model"]), Model.from_table(pruned["model"])
    assert f.terms[0] == "s2(k)"  # the proxy
    assert set(p.terms) == {"s1(k)", "s3(k)"}
    rss = lambda t: t.meta["per_output"]["y"]["rss"] if "per_output" in t.meta else None  # noqa: E731
    gain = rss(fwd["model"]) / rss(pruned["model"])
    print(f"backward pruning: 2-term residual {gain:.1f}x smaller")
    assert gain > 10  # residual of the 2-term model, forward vs pruned (measured ~ 100x)
    assert pruned["model"].meta["per_output"]["y"]["chosen_from"] == "backward"
    assert pruned["path"].df.filter(pl.col("selected"))["pass"].to_list() == ["backward"]


def test_pipe_format_table_prints_the_equations(door):
    out, _ = run(door, {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 1},
                 {"criterion": "bic"})
    text = pipe_format_table(out["model"])
    assert text.splitlines()[0] in ("v(n) = 0.100 + 0.025*d(n)", "v(n) = 0.025*d(n) + 0.100")
    assert text.splitlines()[1] in ("omega(n) = 0.500*beta(n) - 0.250*alpha(n)",
                                    "omega(n) = -0.250*alpha(n) + 0.500*beta(n)")
    assert pipe_format_table(out["path"]) is None
