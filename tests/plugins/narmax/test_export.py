"""Round trips of the model exports: each one, evaluated, reproduces narmax.validate's predictions.

Models identified from noisy episodes of the Table 5 perception models (degree 2, lags 0-1, so
terms have powers, cross products and lag-0 inputs); the one-step predictions of the Python
module, the JSON and the C header, and the free run of the module's ``step``, are compared with
``narmax.validate``'s on the same held-out episodes.
"""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner

import pipeline
from pipeline import cli
from pipeline.plugins import PluginManager
from plugins.narmax.export import evaluation_order, to_python
from plugins.narmax.model import Model, models_from_table
from tests.plugins.narmax.conftest import perception_data

OUTPUTS = ("d", "alpha", "beta")


def config(logs, cache):
    return {
        "name": "export",
        "cache": str(cache),
        "stages": [
            {"id": "logs", "uses": "ingest.csv", "with": {"path": str(logs), "episode": "episode"}},
            {"id": "train", "uses": "narmax.regressors", "inputs": {"data": "logs"},
             "with": {"inputs": ["v", "omega"], "output": list(OUTPUTS), "degree": 2, "input_lags": [0, 1],
                      "output_lags": 1}},
            {"id": "ope", "uses": "narmax.ope", "inputs": ["train"], "with": {"criterion": "aic", "selection": "one_step"}},
            {"id": "validate", "uses": "narmax.validate", "inputs": {"models": ["ope.model"], "data": "logs"},
             "with": {"episodes": {"fraction": 0.5, "part": "last"}, "mode": "both", "plot": False,
                      "correlation_tests": False}},
        ],
    }


@pytest.fixture(scope="module")
def pm():
    manager = PluginManager(load_defaults=False, load_entry_points=False)
    for module in ("plugins.ingest.plugin", "plugins.narmax.plugin"):
        manager.register_module(module)
    return manager


@pytest.fixture(scope="module")
def run(tmp_path_factory, pm):
    root = tmp_path_factory.mktemp("export")
    (root / "logs").mkdir()
    data = perception_data(6, 40, noise=0.02, seed=3).drop("k")
    for (ep,), frame in data.group_by("episode", maintain_order=True):
        frame.write_csv(root / "logs" / f"run{ep}.csv")
    return pipeline.run(config(root / "logs", root / "cache"), pm=pm)


@pytest.fixture(scope="module")
def data(run):
    """The logs with every variable's lag-1 value and the step k in its episode."""
    df = run.table("logs").with_columns(pl.int_range(pl.len()).over("episode").alias("k"))
    return df.with_columns([pl.col(c).shift(1).over("episode").alias(f"{c}_1") for c in (*OUTPUTS, "v", "omega")])


def predictions(run, mode):
    pred = run.table("validate.predictions").filter(pl.col("mode") == mode)
    return pred.select("episode", "k", "output", "predicted")


def one_step_check(run, data, evaluate):
    """evaluate(output, columns) -> array; compared with the one-step predictions row by row."""
    pred = predictions(run, "one_step")
    for out in OUTPUTS:
        rows = pred.filter(pl.col("output") == out).join(data, on=["episode", "k"], how="left")
        got = evaluate(out, {c: rows[c].to_numpy() for c in rows.columns})
        np.testing.assert_allclose(got, rows["predicted"].to_numpy(), rtol=1e-12, atol=1e-12)


def test_the_models_have_powers_cross_terms_and_lag_zero_inputs(run):
    models = models_from_table(run.output("ope.model"))
    terms = [t for m in models.values() for t in m.terms]
    assert any("^2" in t for t in terms) and any("*" in t for t in terms)
    assert any(lag == 0 for m in models.values() for name, lag in m.regressors if name in ("v", "omega"))


def test_python_module_one_step_and_free_run(run, data):
    source = run.export("ope", "python")
    module: dict = {}
    exec(compile(source, "exported.py", "exec"), module)
    assert module["OUTPUTS"] == OUTPUTS
    one_step_check(run, data, lambda out, cols: _call(module[out], cols))
    # free run of one held-out episode with step(), from the real first sample, inputs from the data
    free = predictions(run, "free_run")
    episode = free["episode"][0]
    rows = data.filter(pl.col("episode") == episode).sort("k")
    history = {name: [rows[name][0]] for name in (*OUTPUTS, "v", "omega")}
    for k in range(1, rows.height):
        now = {"v": rows["v"][k], "omega": rows["omega"][k]}
        out = module["step"](history, **now)
        for name in OUTPUTS:
            history[name].insert(0, out[name])
        for name in ("v", "omega"):
            history[name].insert(0, now[name])
        expected = free.filter((pl.col("episode") == episode) & (pl.col("k") == k))
        for row in expected.iter_rows(named=True):
            assert out[row["output"]] == pytest.approx(row["predicted"], rel=1e-12, abs=1e-12)


def _call(fn, cols):
    names = fn.__code__.co_varnames[: fn.__code__.co_kwonlyargcount]
    return fn(**{a: cols[a] for a in names})


def test_json_terms_reproduce_the_predictions(run, data):
    doc = json.loads(run.export("ope", "json"))
    assert list(doc["outputs"]) == list(OUTPUTS)
    meta = run.meta("ope")
    assert doc["meta"]["criterion"] == meta["criterion"]
    model_d = doc["outputs"]["d"]
    assert all(t["std_error"] is not None and t["std_error"] > 0 for t in model_d["terms"])

    def evaluate(out, cols):
        total = 0.0
        for term in doc["outputs"][out]["terms"]:
            value = term["coefficient"]
            for f in term["factors"]:
                value = value * cols[f["name"] if f["lag"] == 0 else f"{f['name']}_{f['lag']}"] ** f["power"]
            total = total + value
        return total

    one_step_check(run, data, evaluate)


def test_latex_has_one_aligned_equation_per_output(run):
    comment, text = run.export("ope", "latex").split("\n", 1)
    assert comment.startswith("% sample time")  # the CSV has no time column: "unknown"
    assert text.startswith("\\begin{align}") and text.rstrip().endswith("\\end{align}")
    body = text.splitlines()[1:-1]
    assert [line.split("&=")[0].strip() for line in body] == ["d(k)", "\\alpha(k)", "\\beta(k)"]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_c_header_compiles_and_reproduces_the_predictions(run, data, tmp_path):
    (tmp_path / "models.h").write_text(run.export("ope", "c"))
    models = models_from_table(run.output("ope.model"))
    pred = predictions(run, "one_step").join(data, on=["episode", "k"], how="left").head(60)
    calls = []
    for row in pred.iter_rows(named=True):
        m = models[row["output"]]
        args = ", ".join(repr(float(row[n if lag == 0 else f"{n}_{lag}"])) for n, lag in m.regressors)
        calls.append(f'    printf("%.17g\\n", {row["output"]}({args}));')
    (tmp_path / "main.c").write_text('#include <stdio.h>\n#include "models.h"\nint main(void) {\n'
                                     + "\n".join(calls) + "\n    return 0;\n}\n")
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-o", str(tmp_path / "main"), str(tmp_path / "main.c")],
                   check=True, capture_output=True)
    printed = subprocess.run([str(tmp_path / "main")], check=True, capture_output=True, text=True).stdout.split()
    np.testing.assert_allclose(np.array(printed, dtype=float), pred["predicted"].to_numpy(), rtol=1e-12, atol=1e-12)


def test_noise_rows_are_left_out_and_same_step_loops_refused(run):
    table = run.output("ope.model")
    noisy = table.df.with_columns(pl.lit("process").alias("kind"))
    extra = noisy.head(1).with_columns(pl.lit("e(k-1)").alias("term"), pl.lit("noise").alias("kind"))
    from plugins.narmax.stages import export_model_table

    text = export_model_table(table.with_df(pl.concat([noisy, extra])), "python")
    assert "e_1" not in text and text == run.export("ope", "python")
    loop = {"a": Model("a", ("b(k)",), [1.0]), "b": Model("b", ("a(k)",), [1.0])}
    with pytest.raises(ValueError, match="depend on each other at the same step"):
        evaluation_order(loop)
    with pytest.raises(ValueError, match="depend on each other"):
        to_python(loop)


def test_pipe_export_writes_the_file_and_refuses_other_tables(run, pm, tmp_path, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    path = tmp_path / "export.yaml"
    path.write_text(json.dumps(config(run.pipeline.stages["logs"].params.path, run.pipeline.cache_dir)))
    (tmp_path / "pyproject.toml").touch()
    target = tmp_path / "model.h"
    result = CliRunner().invoke(cli.app, ["export", str(path), "ope.model", "--format", "c", "-o", str(target)])
    assert result.exit_code == 0, result.output
    assert target.read_text() == run.export("ope", "c")
    refused = CliRunner().invoke(cli.app, ["export", str(path), "validate", "--format", "c"])
    assert refused.exit_code == 2 and "no plugin exports validate.metrics" in refused.output


def test_pipe_export_o_refuses_a_fifo_and_dash_is_stdout(run, pm, tmp_path, monkeypatch):
    """Issue 29 (broken 5): ``-o model.fifo`` made the FIFO a regular file; ``-o -`` was a file named '-'."""
    import os
    import stat

    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "export.yaml"
    path.write_text(json.dumps(config(run.pipeline.stages["logs"].params.path, run.pipeline.cache_dir)))
    (tmp_path / "pyproject.toml").touch()
    os.mkfifo(tmp_path / "model.fifo")
    refused = CliRunner().invoke(cli.app, ["export", str(path), "ope", "-f", "c", "-o", str(tmp_path / "model.fifo")])
    assert refused.exit_code == 2 and "it is a FIFO (named pipe), which -o never replaces" in refused.output
    assert stat.S_ISFIFO((tmp_path / "model.fifo").lstat().st_mode)
    missing = CliRunner().invoke(cli.app, ["export", str(path), "ope", "-f", "c", "-o", "no/such/model.h"])
    assert missing.exit_code == 2 and "the folder no/such does not exist" in missing.output, missing.output
    dash = CliRunner().invoke(cli.app, ["export", str(path), "ope", "-f", "json", "-o", "-"])
    assert dash.exit_code == 0 and dash.stdout == run.export("ope", "json") and not (tmp_path / "-").exists()


def _table(*models: Model):
    from pipeline import Table
    from plugins.narmax.model import models_to_frame

    return Table(*models_to_frame(list(models)))


@pytest.mark.parametrize(("terms", "says"), [
    (("u(k-1)", "u_1(k)"), r"u\(k-1\) and u_1\(k\) would both be the argument 'u_1' in \w+ .*rename the column 'u_1'"),
    (("lambda(k)",), "'lambda', a reserved word in Python: rename the column 'lambda'"),
    (("history(k)",), "'history', a reserved word in Python"),
])
def test_names_that_collide_or_are_keywords_are_refused_for_python(terms, says):
    """Issue 29 (weak 16): inputs u and u_1 exported as ``def y(*, u_1, u_1)``, with rc 0."""
    from pipeline import DataError
    from plugins.narmax.stages import export_model_table

    model = Model("y", terms, [1.0] * len(terms))
    with pytest.raises(DataError, match=f"cannot export the model as python: .*{says}"):
        export_model_table(_table(model), "python")


def test_names_that_collide_are_refused_for_c_and_outputs_too():
    from pipeline import DataError
    from plugins.narmax.stages import export_model_table

    with pytest.raises(DataError, match="would both be the argument 'u_1' in C"):
        export_model_table(_table(Model("y", ("u(k-1)", "u_1(k)"), [1.0, 2.0])), "c")
    with pytest.raises(DataError, match="'double', a reserved word in C"):
        export_model_table(_table(Model("y", ("double(k)",), [1.0])), "c")
    assert "def lambda_(" in export_model_table(_table(Model("lambda", ("u(k)",), [1.0])), "python")


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_distinct_names_near_a_collision_compile_in_python_and_c(tmp_path):
    """u(k-1), u_2(k) and u_1(k-1) are u_1, u_2 and u_1_1: injective, so both exports compile and agree."""
    from plugins.narmax.stages import export_model_table

    model = Model("y", ("u(k-1)", "u_2(k)", "u_1(k-1)*u(k-1)"), [1.5, -2.0, 0.25])
    namespace: dict = {}
    exec(compile(export_model_table(_table(model), "python"), "model.py", "exec"), namespace)  # our own export
    expected = namespace["y"](u_1=0.5, u_2=3.0, u_1_1=4.0)
    assert expected == 1.5 * 0.5 - 2.0 * 3.0 + 0.25 * 4.0 * 0.5
    (tmp_path / "models.h").write_text(export_model_table(_table(model), "c"))
    (tmp_path / "main.c").write_text('#include <stdio.h>\n#include "models.h"\n'
                                     'int main(void) { printf("%.17g\\n", y(0.5, 3.0, 4.0)); return 0; }\n')
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-o", str(tmp_path / "main"), str(tmp_path / "main.c")],
                   check=True, capture_output=True)
    printed = subprocess.run([str(tmp_path / "main")], check=True, capture_output=True, text=True).stdout
    assert float(printed) == expected
