"""narmax.regressors + narmax.ope on systems with known structure."""

import numpy as np
import polars as pl
import pytest

from pipeline import SimpleContext, Table
from plugins.narmax.model import Model, models_from_table
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors


def identify(df, tmp_path, reg: dict, ope: dict):
    ctx = SimpleContext(files_dir=tmp_path)
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg), ctx)
    out = narmax_ope({"regressors": regs}, OpeParams(**{"selection": "one_step", **ope}), ctx)
    return out, ctx, regs


NARX = {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2}


@pytest.mark.parametrize(
    "ope",
    [
        {"criterion": "err_tol", "err_tol": 1e-12},
        {"criterion": "n_terms", "n_terms": 4},
        {"criterion": "aic"},
        {"criterion": "bic"},
        {"criterion": "fpe"},
        {"criterion": "lilc"},
        {"criterion": "bic", "prune": "backward"},
    ],
)
def test_recovers_narx_from_rest_with_every_rule(narx, true_narx, tmp_path, ope):
    out, ctx, _ = identify(narx, tmp_path, NARX, ope)
    m = Model.from_table(out["model"])
    assert set(m.terms) == set(true_narx)
    for t, c in true_narx.items():
        assert m.coefficient(t) == pytest.approx(c, abs=1e-12)
    assert m.terms[0] == "y(k-1)"  # largest ERR first
    assert np.all(np.diff(out["path"].df.filter(pl.col("pass") == "forward")["cumulative_err"]) >= -1e-15)
    assert out["path"].df["selected"].sum() == 1


def test_err_tol_stops_at_the_term_that_reaches_it(narx, tmp_path):
    out, _, _ = identify(narx, tmp_path, NARX, {"criterion": "err_tol", "err_tol": 0.05})
    path = out["path"].df
    m = Model.from_table(out["model"])
    # the last term is the one whose ERR brought 1 - sum(ERR) under the tolerance, the path agrees
    assert 1 - m.errs.sum() <= 0.05 < 1 - m.errs[:-1].sum()
    assert path["term"].to_list()[: len(m.terms)] == list(m.terms)


def test_door_controller_mimo(door, tmp_path):
    out, ctx, regs = identify(
        door, tmp_path, {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 2}, {"criterion": "bic"}
    )
    assert len(regs.meta["candidates"]) == 10
    models = models_from_table(out["model"])
    v, om = models["v"], models["omega"]
    assert set(v.terms) == {"d(k)", "1"} and set(om.terms) == {"beta(k)", "alpha(k)"}
    assert v.coefficient("d(k)") == pytest.approx(1 / 40, abs=1e-12)
    assert v.coefficient("1") == pytest.approx(0.1, abs=1e-12)
    assert om.coefficient("beta(k)") == pytest.approx(0.5, abs=1e-12)
    assert om.coefficient("alpha(k)") == pytest.approx(-0.25, abs=1e-12)
    assert out["model"].meta["outputs"] == ["v", "omega"]
    assert "v(n) = " in om.equation() or om.equation().startswith("omega(n) = 0.500*beta(n) - 0.250*alpha(n)")


def test_paper_size_candidates(tmp_path):
    rng = np.random.default_rng(3)
    df = pl.DataFrame({f"u{i}": rng.uniform(0.1, 4, 50) for i in range(1, 12)}).with_columns(w=pl.col("u1"))
    regs = narmax_regressors(
        {"data": Table(df)}, RegressorsParams(inputs=[f"u{i}" for i in range(1, 12)], output="w"), SimpleContext()
    )
    assert len(regs.meta["candidates"]) == 78
    assert "u3(k)*u11(k)" in regs.df.columns and "u2(k)^2" in regs.df.columns


def test_candidate_names_are_format_term_of_each_monomial():
    from plugins.narmax.basis.regressors import CandidateSpec
    from plugins.narmax.terms import format_term

    spec = CandidateSpec.build(["u1", "u2"], ["y", "z"], degree=4, input_lags=2, output_lags=[1, 3])
    assert spec.names == [format_term([spec.base[i] for i in mono]) for mono in spec.monomials]
    assert "y(k-1)^2*u2(k-2)^2" in spec.names and spec.names[0] == "1"


def test_chunked_equals_in_memory(make_narx, tmp_path):
    df = make_narx(900, seed=5)
    rng = np.random.default_rng(9)
    df = df.with_columns(y=pl.col("y") + 0.01 * rng.standard_normal(df.height))  # noisy: many terms matter
    base = dict(criterion="n_terms", n_terms=10)
    full, _, _ = identify(df, tmp_path, NARX, {**base, "chunk_rows": 10_000})
    small, _, _ = identify(df, tmp_path, NARX, {**base, "chunk_rows": 37})
    a, b = Model.from_table(full["model"]), Model.from_table(small["model"])
    assert a.terms == b.terms
    np.testing.assert_allclose(b.coefficients, a.coefficients, rtol=1e-10, atol=0)
    np.testing.assert_allclose(b.std_errors, a.std_errors, rtol=1e-8)


def test_episode_boundaries_are_respected(make_narx, true_narx, tmp_path):
    one, two = make_narx(300, seed=1), make_narx(300, seed=2)
    df = pl.concat([one.with_columns(episode=pl.lit(0)), two.with_columns(episode=pl.lit(1))])
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**NARX), SimpleContext())
    assert regs.df.height == 2 * 298
    first = regs.df.filter((pl.col("episode") == 1) & (pl.col("k") == 2)).row(0, named=True)
    assert first["y(k-1)"] == two["y"][1] and first["y(k-2)"] == two["y"][0]
    out, _, _ = identify(df, tmp_path, NARX, {"criterion": "err_tol", "err_tol": 1e-12})
    m = Model.from_table(out["model"])
    assert set(m.terms) == set(true_narx)  # chaining episodes would have broken the exact fit
    # a single table without the episode column treats the chain as one recording: wrong rows appear
    chained = narmax_regressors({"data": Table(df.drop("episode"))}, RegressorsParams(**NARX), SimpleContext())
    assert chained.df.height == 598


def test_interleaved_episodes_lag_within_their_own_rows(make_narx):
    """Rows of two recordings shuffled together: each row's lags come from its own episode, in order."""
    one, two = make_narx(40, seed=1), make_narx(40, seed=2)
    df = pl.concat([one.with_columns(episode=pl.lit("a"), t=pl.int_range(40)),
                    two.with_columns(episode=pl.lit("b"), t=pl.int_range(40))])
    rng = np.random.default_rng(0)
    pick = rng.permutation(np.r_[np.zeros(40, int), np.ones(40, int)])  # interleave, keeping time order
    order = np.empty(80, int)
    order[pick == 0], order[pick == 1] = np.arange(40), 40 + np.arange(40)
    mixed = df[order.tolist()].with_columns(
        u=pl.when((pl.col("episode") == "b") & (pl.col("t") == 10)).then(None).otherwise(pl.col("u")))
    regs = narmax_regressors({"data": Table(mixed)}, RegressorsParams(**NARX), ctx := SimpleContext())
    assert regs.df.height == 2 * 38 - 2 and any("dropped 2 row(s)" in w and "b: 2" in w for w in ctx.warnings)
    expected = mixed.with_row_index("row").filter(pl.col("t") >= 2)["episode"].to_list()
    got = regs.df["episode"].to_list()
    assert got == [e for e, t in zip(expected, mixed.filter(pl.col("t") >= 2)["t"], strict=True)
                   if not (e == "b" and t in (11, 12))]  # input order kept, the two rows reading u_b(10) gone
    for ep, src in (("a", one), ("b", two)):
        rows = regs.df.filter(pl.col("episode") == ep)
        k = rows["k"].to_numpy()
        np.testing.assert_array_equal(rows["y(k-1)"].to_numpy(), src["y"].to_numpy()[k - 1])
        np.testing.assert_array_equal(rows["u(k-2)"].to_numpy(), src["u"].to_numpy()[k - 2])
        np.testing.assert_array_equal(rows["y(k-1)*u(k-2)"].to_numpy(), src["y"].to_numpy()[k - 1] * src["u"].to_numpy()[k - 2])


def test_missing_values_dropped_with_warning(narx, tmp_path):
    df = narx.with_columns(u=pl.when(pl.int_range(pl.len()) == 100).then(None).otherwise(pl.col("u")))
    ctx = SimpleContext()
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**NARX), ctx)
    assert regs.df.height == narx.height - 2 - 2  # u(100) is read as u(k-1) at k=101 and u(k-2) at k=102
    assert any("dropped 2 row(s)" in w for w in ctx.warnings)


def test_params_are_checked_up_front():
    with pytest.raises(ValueError, match="needs n_terms"):
        OpeParams(criterion="n_terms")
    with pytest.raises(ValueError, match="output_lags must all be >= 1"):
        RegressorsParams(inputs=["u"], output="y", output_lags=[0])
    with pytest.raises(ValueError, match="both inputs and outputs"):
        RegressorsParams(inputs=["y"], output="y")
    # settings that would expand to billions of candidates are refused before anything is built
    with pytest.raises(ValueError, match=r"C\(1000000001 \+ 2, 2\) = 500,000,002,500,000,003 candidate terms"):
        RegressorsParams(inputs=["u"], output="y", input_lags=10**9)
    with pytest.raises(ValueError, match="more than max_candidates=20,000"):
        RegressorsParams(inputs=[f"u{i}" for i in range(11)], output="y", degree=3, input_lags=200)
    assert len(RegressorsParams(inputs=["u"], output="y", degree=40, max_candidates=50).spec().names) == 41



class PoolContext(SimpleContext):
    """SimpleContext whose map runs on the engine's process executor."""

    def map(self, fn, items, desc=""):
        from pipeline.executors import ProcessExecutor

        ex = ProcessExecutor(2)
        try:
            return ex.map(fn, items)
        finally:
            ex.close()


@pytest.mark.slow
def test_tsqr_chunks_on_the_process_executor(narx, true_narx, tmp_path):
    regs = narmax_regressors({"data": Table(narx)}, RegressorsParams(**NARX), SimpleContext())
    out = narmax_ope({"regressors": regs}, OpeParams(selection="one_step", criterion="bic", chunk_rows=100), PoolContext())
    assert set(Model.from_table(out["model"]).terms) == set(true_narx)


def test_ope_rejects_nan_naming_the_row(narx):
    from pipeline import DataError

    regs = narmax_regressors({"data": Table(narx)}, RegressorsParams(**NARX), SimpleContext())
    bad = regs.df.with_columns(pl.when(pl.col("k") == 50).then(float("nan")).otherwise(pl.col("u(k-1)")).alias("u(k-1)"))
    with pytest.raises(DataError, match="row 48: column 'u\\(k-1\\)' is nan"):
        narmax_ope({"regressors": regs.with_df(bad)}, OpeParams(selection="one_step"), SimpleContext())


@pytest.mark.parametrize("scale", [1e-150, 1e-3, 1e3, 1e150])
def test_selection_is_invariant_to_column_units(door, tmp_path, scale):
    reg = {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 2}
    base, _, _ = identify(door, tmp_path, reg, {"criterion": "bic"})
    scaled, _, _ = identify(door.with_columns(pl.col("d") * scale), tmp_path, reg, {"criterion": "bic"})
    a, b = models_from_table(base["model"]), models_from_table(scaled["model"])
    for out in ("v", "omega"):
        assert a[out].terms == b[out].terms
        np.testing.assert_allclose(a[out].errs, b[out].errs, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(b["v"].coefficient("d(k)") * scale, a["v"].coefficient("d(k)"), rtol=1e-10)
