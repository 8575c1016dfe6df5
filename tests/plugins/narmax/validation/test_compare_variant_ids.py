"""Sweep values whose readable ids collide stay two variants, and narmax.compare shows both (issue 29 broken 4).

``{g: 'u^2'}`` and ``{g: 'u*2'}`` both read ``__g___u_2__``; ``./a.csv`` and ``._a.csv`` both read
``._a.csv``. Before, the second variant replaced the first under the shared id: one was never
computed and the comparison showed the other twice.
"""

from __future__ import annotations

import polars as pl
import pytest

import pipeline
from pipeline.plugins import PluginManager
from tests.plugins.narmax.conftest import narx_series


@pytest.fixture(scope="module")
def pm() -> PluginManager:
    manager = PluginManager(load_defaults=False, load_entry_points=False)
    for module in ("plugins.ingest.plugin", "plugins.narmax.plugin"):
        manager.register_module(module)
    return manager


def _config(path, cache, terms_matrix=None, logs_matrix=None):
    logs = {"id": "logs", "uses": "ingest.csv", "with": {} if logs_matrix else {"path": str(path)}}
    terms = {"id": "terms", "uses": "narmax.regressors", "inputs": ["logs"],
             "with": {"inputs": ["u"], "output": "y", "input_lags": [1, 2], "output_lags": 2, "episode": "none",
                      "degree": 2}}
    if logs_matrix:
        logs["matrix"] = logs_matrix
    if terms_matrix:
        terms["matrix"] = terms_matrix
        terms["with"]["function_lags"] = [1]
    return {"name": "ids", "cache": str(cache), "stages": [
        logs, terms,
        {"id": "model", "uses": "narmax.ope", "inputs": ["terms"]},
        {"id": "check", "uses": "narmax.validate", "inputs": {"models": ["model"], "data": "logs"},
         "with": {"episode": None, "episodes": {"fraction": 0.5, "by": "rows"}, "plot": False,
                  "correlation_tests": False}},
        {"id": "table", "uses": "narmax.compare", "inputs": {"models": ["model"], "metrics": ["check"]}},
    ]}


@pytest.mark.slow
def test_two_functions_with_one_readable_id_are_two_variants_in_the_comparison(tmp_path, pm):
    narx_series(300, seed=4).write_csv(tmp_path / "narx.csv")
    run = pipeline.run(_config(tmp_path / "narx.csv", tmp_path / "cache",
                               terms_matrix={"functions": [{"g": "u^2"}, {"g": "u*2"}]}), pm=pm)
    ids = run.pipeline.variants["model"]
    assert len(ids) == 2 and len(set(ids)) == 2 and all("functions=__g___u_2__-" in i for i in ids)
    assert len({run.key(i) for i in ids}) == 2  # two computations, not one served twice
    table = run.table("table")
    assert table.height == 2
    assert sorted(table["model"].to_list()) == sorted(f"{i}.model" for i in ids)
    assert {run.table(i.replace("model", "terms", 1)).columns.__contains__("g(k-1)") for i in ids} == {True}
    squares = [run.table(i.replace("model", "terms", 1))["g(k-1)"] for i in ids]
    assert not squares[0].equals(squares[1])  # u^2 and u*2 really were computed, each once


@pytest.mark.slow
def test_two_paths_with_one_readable_id_are_two_variants_in_the_comparison(tmp_path, pm, monkeypatch):
    monkeypatch.chdir(tmp_path)
    narx_series(300, seed=4).write_csv(tmp_path / "a.csv")
    narx_series(300, seed=5).write_csv(tmp_path / "._a.csv")
    run = pipeline.run(_config(None, tmp_path / "cache", logs_matrix={"path": ["./a.csv", "._a.csv"]}), pm=pm)
    ids = run.pipeline.variants["logs"]
    assert len(set(ids)) == 2 and all(i.startswith("logs[path=._a.csv-") for i in ids)
    first, second = (run.table(i) for i in ids)
    assert not first.equals(second)  # each file read, neither dropped
    table = run.table("table")
    assert table.height == 2 and table["model"].n_unique() == 2
    assert table.select(pl.col("free_run.rmse").n_unique()).item() == 2
