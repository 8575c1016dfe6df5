"""The stability.lyapunov stage end to end (small grids, few values)."""

from pathlib import Path

import polars as pl
import pytest
from pydantic import ValidationError

from pipeline import DataError, SimpleContext, Table
from plugins.narmax.model import Model, models_from_table, models_to_frame
from plugins.stability.stages import LyapunovParams, stability_lyapunov


@pytest.mark.slow
def test_stage_on_the_exact_unicycle_certifies_and_writes_table4(tmp_path):
    params = LyapunovParams(
        plant="unicycle", candidate="linearised", grid=21, sweep={"K": {"values": [3.0, 5.5, 6.0, 10.0]}},
        sim_per_axis=2,
    )
    ctx = SimpleContext(files_dir=tmp_path)
    out = stability_lyapunov({}, params, ctx)
    sweep = out["sweep"].df
    assert {"K", "points", "violations", "fraction", "max_vdot", "worst_d", "worst_alpha", "worst_beta",
            "status", "positive_definite"} <= set(sweep.columns)  # fmt: skip
    status = dict(zip(sweep["K"], sweep["status"], strict=True))
    assert status[5.5] == "counterexample found" and status[6.0] == "certified" and status[10.0] == "certified"
    assert not sweep.filter(pl.col("K") == 3.0)["positive_definite"][0]  # A not Hurwitz for K < 4
    sel = out["selection"].df.row(0, named=True)
    assert sel["chosen"] == 6.0 and sel["status"] == "certified"
    model = models_from_table(out["model"])
    assert model["v"].terms == ("d(k)",) and model["v"].coefficients[0] == pytest.approx(1 / 6)
    assert model["omega"].coefficient("beta(k)") == 0.5 and model["omega"].coefficient("alpha(k)") == -0.25
    assert out["closed_loop"].df["converged"].all()
    plots = dict(zip(out["plot"].df["figure"], out["plot"].df["path"], strict=True))
    assert set(plots) == {"vdot_slices", "sweep"}
    for path in map(Path, plots.values()):  # PNG files the stage wrote into its files folder
        assert path.parent == tmp_path and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out["plot"].files == ("path",)
    assert "Vdot" in out["derivation"].df["quantity"].to_list()


def test_stage_on_the_paper_reports_no_k_without_a_tolerance_and_k10_with_tol_001(tmp_path):
    base = dict(plant="paper", candidate="paper", grid=41, sweep={"K": [9.0, 11.0, 0.5]}, simulate=False, plot=False)
    strict = stability_lyapunov({}, LyapunovParams(**base), SimpleContext(files_dir=tmp_path))
    assert strict["selection"].df["chosen"][0] is None
    assert (strict["sweep"].df["status"] == "counterexample found").all()
    assert (strict["sweep"].df["near_origin"] == "indefinite").all()
    assert "reproduced on this grid only with tol" in strict["selection"].df["reading"][0]
    loose = stability_lyapunov({}, LyapunovParams(**base, tol=0.01), SimpleContext(files_dir=tmp_path))
    assert loose["selection"].df["chosen"][0] == 10.0


def test_stage_restructures_an_upstream_table2_model(tmp_path):
    v = Model(output="v", terms=("d(k)", "1"), coefficients=[1 / 40, 0.1])
    w = Model(output="omega", terms=("beta(k)", "alpha(k)"), coefficients=[0.5, -0.25])
    params = LyapunovParams(plant="unicycle", candidate="linearised", grid=15, sweep={"K": {"values": [8.0]}},
                            simulate=False, plot=False)  # fmt: skip
    out = stability_lyapunov({"models": [Table(*models_to_frame([v, w]))]}, params, SimpleContext(files_dir=tmp_path))
    assert out["selection"].df["chosen"][0] == 8.0
    assert models_from_table(out["model"])["v"].coefficient("d(k)") == pytest.approx(1 / 8)
    with pytest.raises(DataError, match="no equilibrium"):
        stability_lyapunov({"models": [Table(*models_to_frame([v, w]))]}, params.model_copy(update={"restructure": "none"}),
                     SimpleContext(files_dir=tmp_path))  # fmt: skip


def test_params_are_checked_before_running():
    with pytest.raises(ValidationError, match="unknown plant"):
        LyapunovParams(plant="bicycle")
    with pytest.raises(ValidationError, match="step > 0"):
        LyapunovParams(sweep={"K": [1.0, 5.0, 0.0]})
    with pytest.raises(ValidationError, match="exactly one parameter"):
        LyapunovParams(sweep={"K": [1.0, 5.0, 1.0], "L": [1.0, 2.0, 1.0]})


@pytest.mark.parametrize(("sweep", "says"), [
    ("{K: [0.5, 1e10, 1]}", "the sweep has 10,000,000,000 values, more than 1,000"),
    ("{K: [0.5, 1000.5, 1]}", "the sweep has 1,001 values"),
    ("{K: [0.5, .nan, 1]}", "must be finite numbers"),
    ("{K: {values: [1, .inf]}}", "sweep values must be finite numbers, got inf"),
])
def test_a_sweep_is_bounded_in_the_params(tmp_path, sweep, says):
    """Issue 29 (weak 9): 1e10 values passed validation, then a MemoryError or a run without end."""
    from tests.plugins.stability.test_formulas import load

    text = str(load(tmp_path, f"      sweep: {sweep}\n"))
    assert "s.yaml:6:14: [stage 'lyap'] parameter 'sweep'" in text and says in text, text
    assert len(LyapunovParams(sweep={"K": [0.5, 999.5, 1.0]}).sweep["K"]) == 3  # 1,000 values: accepted
