"""A sweep and its comparison: degree x criterion on a known NARX system, one narmax.compare stage away."""

from __future__ import annotations

import polars as pl
import pytest

import pipeline
from pipeline.plugins import PluginManager
from plugins.narmax.model import Model
from tests.plugins.narmax.conftest import narx_series


def sweep(csv, cache):
    return {
        "name": "sweep",
        "cache": str(cache),
        "stages": [
            {"id": "logs", "uses": "ingest.csv", "with": {"path": str(csv)}},
            {"id": "terms", "uses": "narmax.regressors", "inputs": ["logs"],
             "with": {"inputs": ["u"], "output": "y", "input_lags": [1, 2], "output_lags": 2, "episode": "none"},
             "matrix": {"degree": [1, 2]}},
            {"id": "model", "uses": "narmax.ope", "inputs": ["terms"], "matrix": {"criterion": ["aic", "bic"]}},
            {"id": "check", "uses": "narmax.validate", "inputs": {"models": ["model"], "data": "logs"},
             "with": {"episode": None, "episodes": {"fraction": 0.5, "by": "rows"}, "plot": False,
                      "correlation_tests": False}},
            {"id": "table", "uses": "narmax.compare", "inputs": {"models": ["model"], "metrics": ["check"]},
             "with": {"sort_by": ["degree", "criterion"]}},
        ],
    }


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("compare")
    narx_series(400, seed=4).write_csv(root / "narx.csv")
    pm = PluginManager(load_defaults=False, load_entry_points=False)
    for module in ("plugins.ingest.plugin", "plugins.narmax.plugin"):
        pm.register_module(module)
    return pipeline.run(sweep(root / "narx.csv", root / "cache"), pm=pm)


@pytest.mark.slow
def test_the_sweep_expands_validation_with_the_models(run):
    assert run.pipeline.variants["model"] == ["model[degree=1,criterion=aic]", "model[degree=1,criterion=bic]",
                                              "model[degree=2,criterion=aic]", "model[degree=2,criterion=bic]"]
    assert run.pipeline.variants["check"] == [v.replace("model", "check", 1) for v in run.pipeline.variants["model"]]
    assert "table" in run.pipeline.stages  # gathers: one comparison


def test_one_row_per_variant_with_terms_criterion_and_metrics(run):
    table = run.table("table")
    assert table.select("degree", "criterion").rows() == [(1, "aic"), (1, "bic"), (2, "aic"), (2, "bic")]
    for row in table.iter_rows(named=True):
        stage = f"model[degree={row['degree']},criterion={row['criterion']}]"
        assert row["model"] == f"{stage}.model"
        assert row["metrics"] == stage.replace("model", "check", 1) + ".metrics"
        model_table = run.table(stage)
        assert row["terms"] == model_table["term"].to_list() and row["n_terms"] == model_table.height
        assert row["criterion_value"] == Model.from_table(run.output(stage)).meta["criterion_value"]
        metrics = run.table(stage.replace("model", "check", 1) + ".metrics")
        free = metrics.filter((pl.col("mode") == "free_run") & (pl.col("against") == "y"))
        assert row["free_run.rmse"] == pytest.approx(free["rmse"][0])
    degree2 = table.filter(pl.col("degree") == 2)
    assert all("y(k-2)^2" in terms for terms in degree2["terms"])  # the true system's square term
    assert degree2["free_run.r2"].min() > 0.999
    assert table.filter(pl.col("degree") == 1)["free_run.r2"].max() < degree2["free_run.r2"].min()


def test_compare_refuses_tables_that_are_not_models(run):
    from pipeline import DataError, SimpleContext, Table
    from plugins.narmax.stages import CompareParams, narmax_compare

    logs = Table(run.table("logs"), {}, source="logs.out")
    with pytest.raises(DataError, match="logs.out: not a model table"):
        narmax_compare({"models": [logs]}, CompareParams(), SimpleContext())
    model = run.output("model[degree=2,criterion=aic]")
    with pytest.raises(DataError, match="cannot sort by nope"):
        narmax_compare({"models": [model]}, CompareParams(sort_by=["nope"]), SimpleContext())
