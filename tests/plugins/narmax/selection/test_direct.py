"""The direct forward pass (left-looking FROLS on the candidate matrix) against the TSQR path.

Both read the same inner products, so on any data they must choose the same
terms in the same order, with coefficients equal to round-off. The cases
are the hard ones: correlated sectors, a system started at rest (exact zero
pivots), millimetre units, dependent candidates, several outputs, and a
near-collinear candidate whose downdated norm cancels almost completely.
"""

import numpy as np
import polars as pl
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline import SimpleContext, Table
from plugins.narmax.model import models_from_table
from plugins.narmax.selection.frols import forward_select
from plugins.narmax.selection.outputs import choose_algorithm
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors
from plugins.narmax.types import Rules

NARX = {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2}
DOOR = {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 2}
SECTORS = {"inputs": [f"u{i}" for i in range(1, 12)], "output": "w", "degree": 2}


def sectors(n=600, seed=4) -> pl.DataFrame:
    """Eleven strongly correlated laser sectors and a noisy polynomial steering command."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(0.5, 4.0, (n, 1))
    u = np.clip(base + 0.2 * rng.standard_normal((n, 11)).cumsum(axis=1), 0.05, 4.0)
    w = -0.7 + 0.67 * u[:, 0] + 0.37 * u[:, 2] - 0.09 * u[:, 3] * u[:, 10] + 0.03 * rng.standard_normal(n)
    return pl.DataFrame({**{f"u{i + 1}": u[:, i] for i in range(11)}, "w": w})


def both(df: pl.DataFrame, reg: dict, ope: dict):
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg), SimpleContext())
    out = {}
    for algorithm in ("tsqr", "direct"):
        ctx = SimpleContext()
        res = narmax_ope({"regressors": regs}, OpeParams(**{"selection": "one_step", **ope}, algorithm=algorithm), ctx)
        out[algorithm] = (res, ctx)
    return out


def assert_same(out):
    (t, t_ctx), (d, d_ctx) = out["tsqr"], out["direct"]
    mt, md = models_from_table(t["model"]), models_from_table(d["model"])
    assert list(mt) == list(md)
    for name in mt:
        a, b = mt[name], md[name]
        assert a.terms == b.terms, name
        assert a.meta["algorithm"] == "tsqr" and b.meta["algorithm"] == "direct"
        scale = np.abs(a.coefficients).max()
        np.testing.assert_allclose(b.coefficients, a.coefficients, rtol=1e-10, atol=1e-12 * scale)
        np.testing.assert_allclose(b.errs, a.errs, rtol=1e-8, atol=1e-14)
        finite = np.isfinite(a.std_errors) & (a.std_errors > 1e-12 * scale)
        np.testing.assert_allclose(b.std_errors[finite], a.std_errors[finite], rtol=1e-6)
    # the path agrees while there is something left to explain; once a noise-free fit is exact,
    # further steps pick among round-off (in either algorithm) and are not compared
    for name in mt:
        pt, pd = (p["path"].df.filter(pl.col("output") == name) for p in (t, d))
        live = (pt["rss"] > 1e-20 * pt["rss"].max()).to_numpy()
        live[: np.argmin(live) + 1 if not live.all() else live.size] = True  # up to the step that made it exact
        assert pt["term"].to_numpy()[live].tolist() == pd["term"].to_numpy()[live].tolist()
        np.testing.assert_allclose(
            pd["cumulative_err"].to_numpy()[live], pt["cumulative_err"].to_numpy()[live], rtol=1e-9, atol=1e-12
        )
    assert t["aliases"].df.drop("combination").equals(d["aliases"].df.drop("combination"))
    assert len(t_ctx.warnings) == len(d_ctx.warnings)


@pytest.mark.parametrize(
    "ope",
    [
        {"criterion": "n_terms", "n_terms": 12},
        {"criterion": "aic"},
        {"criterion": "err_tol", "err_tol": 1e-3},
        {"criterion": "bic", "prune": "backward"},
    ],
)
@pytest.mark.slow
def test_correlated_sectors(ope):
    assert_same(both(sectors(), SECTORS, ope))


def test_narx_from_rest_with_zero_pivots(make_narx):
    df = make_narx(700, seed=3)
    assert_same(both(df, NARX, {"criterion": "bic"}))  # noise free: the exact model, then the floor
    noisy = df.with_columns(y=pl.col("y") + 0.01 * np.random.default_rng(2).standard_normal(df.height))
    assert_same(both(noisy, NARX, {"criterion": "n_terms", "n_terms": 8}))
    assert_same(both(noisy, NARX, {"criterion": "bic"}))


@pytest.mark.parametrize("scale", [1e-3, 1e3, 1e150])
def test_mimo_in_other_units(door, scale):
    assert_same(both(door.with_columns(pl.col("d") * scale), DOOR, {"criterion": "bic"}))


def test_dependent_candidates_are_the_same_aliases():
    rng = np.random.default_rng(0)
    u = {f"u{i}": rng.uniform(0.2, 4.0, 300) for i in range(1, 4)}
    y = 2.0 * u["u1"] - 0.5 * u["u2"] + 1.0 + 0.01 * rng.standard_normal(300)
    df = pl.DataFrame({**u, "dup": u["u1"], "wall": np.full(300, 4.0), "none": np.zeros(300), "y": y})
    reg = {"inputs": ["u1", "dup", "u2", "u3", "wall", "none"], "output": "y", "degree": 2}
    out = both(df, reg, {"criterion": "n_terms", "n_terms": 10})
    assert_same(out)
    aliases = out["direct"][0]["aliases"].df
    assert {"dup(k)", "wall(k)", "none(k)"} <= set(aliases["term"])


def test_near_collinear_candidate_is_ranked_from_exact_norms():
    """x2 = x1 + 1e-9 * z: once x1 is chosen, x2's orthogonal part is 1e-9 of its norm, which
    downdating (|x2|^2 - (q.x2)^2) would lose to cancellation; the recompute keeps every ERR exact."""
    rng = np.random.default_rng(5)
    n = 400
    x1, z, x3 = rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n)
    x2 = x1 + 1e-9 * z
    y = x1 + 0.3 * x3 + 1e-9 * z + 1e-10 * rng.standard_normal(n)
    X = np.column_stack([x1, x2, x3])
    fwd = forward_select(X, y, 3)
    assert sorted(fwd.selected.tolist()[:2]) == [0, 2] or sorted(fwd.selected.tolist()[:2]) == [1, 2]
    for step, j in enumerate(fwd.selected.tolist()):  # each ERR against an explicit projection
        prev = fwd.selected[:step].tolist()
        Q = np.linalg.qr(X[:, prev])[0] if prev else np.zeros((n, 0))
        w, res = X[:, j] - Q @ (Q.T @ X[:, j]), y - Q @ (Q.T @ y)
        w, res = w - Q @ (Q.T @ w), res - Q @ (Q.T @ res)
        assert fwd.err[step] == pytest.approx((w @ res) ** 2 / ((w @ w) * (y @ y)), rel=1e-5)
    # an exact copy up to 1e-13 is below alias_tol = 1e-10: skipped and reported
    dup = forward_select(np.column_stack([x1, x1 + 1e-13 * z, x3]), y, 3)
    assert 1 not in dup.selected.tolist() and [a.candidate for a in dup.aliases] == [1]


def test_auto_takes_the_cheaper_algorithm():
    few_of_many = Rules(criterion="n_terms", n_terms=15)
    assert choose_algorithm(20_000, 325, 1, few_of_many) == "direct"
    assert choose_algorithm(2_000, 78, 1, few_of_many) == "direct"
    assert choose_algorithm(20_000, 325, 1, Rules(criterion="aic", max_terms=30)) == "direct"
    # every term of a small set, three outputs sharing one R factor: TSQR
    assert choose_algorithm(400, 10, 3, Rules(criterion="aic", max_terms=30)) == "tsqr"
    # bounded memory asked for (more rows than a chunk) and pruning stay on TSQR
    assert choose_algorithm(200_000, 325, 1, few_of_many, chunk_rows=50_000) == "tsqr"
    assert choose_algorithm(20_000, 325, 1, Rules(criterion="n_terms", n_terms=15, prune="backward")) == "tsqr"
    assert choose_algorithm(200_000, 325, 1, few_of_many, algorithm="direct", chunk_rows=50_000) == "direct"
    with pytest.raises(ValueError, match="algorithm must be one of"):
        choose_algorithm(10, 3, 1, Rules(), algorithm="qr")


def test_direct_rejects_nan_naming_the_row(narx):
    from pipeline import DataError

    regs = narmax_regressors({"data": Table(narx)}, RegressorsParams(**NARX), SimpleContext())
    bad = regs.df.with_columns(pl.when(pl.col("k") == 50).then(float("inf")).otherwise(pl.col("y(k-1)")).alias("y(k-1)"))
    with pytest.raises(DataError, match="row 48: column 'y\\(k-1\\)' is inf"):
        narmax_ope({"regressors": regs.with_df(bad)}, OpeParams(selection="one_step", algorithm="direct"), SimpleContext())


def reference_forward(X: np.ndarray, y: np.ndarray, k: int):
    """Greedy ERR selection by explicit projections (SVD-based, slow, obviously right)."""
    chosen, errs, margins = [], [], []
    for _ in range(k):
        basis = np.linalg.svd(X[:, chosen], full_matrices=False)[0] if chosen else np.zeros((len(y), 0))
        res = y - basis @ (basis.T @ y)
        scores = {}
        for j in range(X.shape[1]):
            if j in chosen:
                continue
            w = X[:, j] - basis @ (basis.T @ X[:, j])
            if w @ w > 1e-16 * (X[:, j] @ X[:, j]):  # clearly independent of the chosen terms
                scores[j] = (w @ res) ** 2 / ((w @ w) * (y @ y))
        if not scores:
            break
        order = sorted(scores, key=lambda j: -scores[j])
        chosen.append(order[0])
        errs.append(scores[order[0]])
        margins.append(scores[order[0]] - scores[order[1]] if len(order) > 1 else np.inf)
    return chosen, np.array(errs), np.array(margins)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(8, 80),
    m=st.integers(2, 9),
    seed=st.integers(0, 2**31 - 1),
    scales=st.lists(st.sampled_from([1e-6, 1e-3, 1.0, 1e3, 1e6]), min_size=9, max_size=9),
    near=st.sampled_from([0.0, 1e-9, 1e-6, 1e-3]),
)
def test_direct_pass_matches_explicit_projections(n, m, seed, scales, near):
    """Random columns in mixed units, one of them nearly a copy of another: the left-looking
    pass chooses what explicit projections choose wherever the choice is not a near tie."""
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, m))
    if m > 2:
        X[:, -1] = X[:, 0] + near * rng.standard_normal(n)
    X *= np.array(scales[:m])
    y = (X[:, : min(3, m)] / np.array(scales[: min(3, m)])) @ rng.standard_normal(min(3, m)) + 0.1 * rng.standard_normal(n)
    k = min(m, n - 1, 5)
    fwd = forward_select(X, y, k)
    ref, ref_err, margin = reference_forward(X, y, k)
    for step, (j, e, gap) in enumerate(zip(ref, ref_err, margin, strict=False)):
        if gap < 1e-6 * max(e, 1e-12) or step >= fwd.selected.size:
            break  # a near tie: either choice is right, later steps are not comparable
        assert fwd.selected[step] == j
        assert fwd.err[step] == pytest.approx(e, rel=1e-6)
