"""Issue 12/13: the improved perception models of configs/door_perception.yaml, identified from simulator runs.

The test reads the stages' parameters from the config itself (so it checks the committed
setup, not one chosen for the test), identifies d, alpha, beta from the exploration runs
and validates them in free run on fresh runs, as ``validate_plus`` does.
"""

from pathlib import Path

import pytest
import yaml

from pipeline import SimpleContext, Table
from plugins.narmax.model import models_from_table
from plugins.narmax.stages import (
    OpeParams,
    RegressorsParams,
    ValidateParams,
    narmax_ope,
    narmax_regressors,
    narmax_validate,
)

pytestmark = pytest.mark.slow  # the fast subset: pytest -m "not slow"

scitos = pytest.importorskip("plugins.scitos.stages")
CONFIG = Path(__file__).resolve().parents[3] / "configs" / "door_perception.yaml"


def stage(stage_id: str) -> dict:
    return dict({s["id"]: s for s in yaml.safe_load(CONFIG.read_text())["stages"]}[stage_id].get("with", {}))


def ticks(stage_id: str, tmp_path) -> Table:
    params = {**stage(stage_id), "log": False, "plot": False}
    out = scitos.scitos_simulate({}, scitos.SimulateParams(**params), SimpleContext(files_dir=tmp_path))
    return Table(out["ticks"].df)


def test_perception_plus_reaches_the_free_run_targets(tmp_path):
    ctx = SimpleContext(files_dir=tmp_path)
    reg = narmax_regressors({"data": ticks("explore_runs", tmp_path)}, RegressorsParams(**stage("perception_plus_terms")), ctx)
    model = narmax_ope({"regressors": reg}, OpeParams(**{"selection": "one_step", **stage("perception_plus")}), ctx)["model"]
    assert model.meta["selection"] == "free_run" and "inv_d" in model.meta["functions"]
    assert ctx.metrics["simulation.free_run_error"] < ctx.metrics["simulation.one_step_error"]
    models = models_from_table(model)
    assert models["d"].terms[:2] == ("d(k-1)", "v(k-1)*cos_alpha(k-1)")  # the kinematic term of d
    res = narmax_validate({"models": [model], "data": ticks("check_runs", tmp_path)},
                       ValidateParams(**{**stage("validate_plus"), "plot": False, "correlation_tests": False}), ctx)
    rho = {r["output"]: r["spearman"] for r in res["metrics"].df.iter_rows(named=True)}
    assert rho["alpha"] >= 0.95 and rho["beta"] >= 0.90
