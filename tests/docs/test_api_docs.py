"""The README's notebook example runs, and docs/design.md lists exactly the engine's public names."""

from __future__ import annotations

import ast
import inspect
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import pipeline

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_readme_notebook_example_runs(tmp_path, monkeypatch, capsys):
    block = re.search(r"<!-- notebook -->\s*```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert block, "README has no notebook example"
    (tmp_path / "docs" / "tutorial").mkdir(parents=True)
    (tmp_path / "pyproject.toml").touch()
    for name in ("smooth_plugin.py", "smoothed.yaml"):
        shutil.copy(ROOT / "docs" / "tutorial" / name, tmp_path / "docs" / "tutorial" / name)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block.group(1), "README.md", "exec"), scope)
    run = scope["run"]
    assert run.ok and run.summary["overrides"] == {"smooth_d.window": 8}
    assert run.pipeline.stages["smooth_d"].params.window == 8
    assert scope["logs"] and all(p.suffix == ".mcap" and p.is_file() for p in scope["logs"])
    assert "d_smooth" in scope["smoothed"].columns
    assert "{'smooth_d.window': 8}" in capsys.readouterr().out


def test_design_md_lists_the_public_api():
    text = (ROOT / "docs" / "design.md").read_text()
    paragraph = text[text.index("## Two layers, one contract"):text.index("## ", text.index("one contract"))]
    listed = set(re.findall(r"`(\w+)`", paragraph)) - {"pipeline", "__all__"}
    assert listed - {"check_stage"} == set(pipeline.__all__)


def test_public_names_are_the_engine_s_own_and_the_api_loads_lazily():
    """Each exported name is defined in the engine (no third-party object re-exported under our name),
    and ``import pipeline`` (what every plugin does) does not load the runner, the cache or the CLI:
    ``run``, ``load`` and ``Run`` come from ``pipeline.api`` on first use."""
    code = ("import sys, pipeline\n"
            "heavy = [m for m in ('pipeline.api', 'pipeline.runner', 'pipeline.cache', 'pipeline.cli') if m in sys.modules]\n"
            "print(repr(heavy))\n"
            "print(repr({n: getattr(getattr(pipeline, n), '__module__', None) for n in pipeline.__all__}))\n"
            "print(pipeline.hookimpl.project_name)\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    heavy, modules, project = done.stdout.splitlines()
    assert ast.literal_eval(heavy) == []
    modules = ast.literal_eval(modules)
    assert project == "narmax_pipe"
    assert modules.pop("hookimpl").startswith("pluggy")  # a marker instance: its class is pluggy's
    assert {modules[n] for n in ("run", "load", "Run")} == {"pipeline.api"}
    assert all(m and m.startswith("pipeline.") for m in modules.values()), modules


def documented_signatures(text: str) -> list[tuple[str, str, str]]:
    """``(owner, name, parameters)`` of every `pipeline.f(...)` and `Run.m(...)` written in backticks."""
    return re.findall(r"`(pipeline|Run)\.(\w+)\(([^`]*)\)`", text)


def plain_signature(func) -> str:
    """A signature as the docs write it: no annotations, no ``self``, ``*`` before keyword-only parameters."""
    out, star = [], False
    for p in inspect.signature(func).parameters.values():
        if p.name == "self":
            continue
        if p.kind is p.KEYWORD_ONLY and not star:
            out.append("*")
            star = True
        out.append(p.name if p.default is p.empty else f"{p.name}={p.default!r}")
    return ", ".join(out)


def test_api_md_signatures_match_the_code():
    """Every signature docs/api.md writes out in full is the function's: a new parameter must be documented."""
    text = (ROOT / "docs" / "api.md").read_text()
    found = documented_signatures(text)
    names = {f"{owner}.{name}" for owner, name, _ in found}
    assert {"pipeline.run", "pipeline.load"} <= names, names
    for owner, name, params in found:
        func = getattr(pipeline if owner == "pipeline" else pipeline.Run, name)
        assert params == plain_signature(func), f"docs/api.md: {owner}.{name}({params})"


def test_signature_reader_sees_a_missing_parameter():
    def f(config, *, set=None, progress=False):
        pass

    assert plain_signature(f) == "config, *, set=None, progress=False"
    (doc,) = documented_signatures("`pipeline.run(config, *, set=None)` takes")
    assert doc[2] != plain_signature(f)


@pytest.mark.slow
def test_api_md_narx_example_fits_on_arrays_and_gives_the_stage_s_model(capsys):
    """docs/api.md's NARX example runs; its model is narmax.ope's on the same data, bit for bit."""
    import polars as pl

    from pipeline import SimpleContext, Table
    from plugins.narmax.model import models_to_frame
    from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors

    block = re.search(r"<!-- narx -->\s*```python\n(.*?)```", (ROOT / "docs" / "api.md").read_text(), re.S)
    assert block, "docs/api.md has no NARX example"
    scope: dict = {}
    exec(compile(block.group(1), "docs/api.md", "exec"), scope)
    out = capsys.readouterr().out
    assert "y(n) =" in out and "free-run RMSE" in out
    model, x, y = scope["model"], scope["x"], scope["y"]
    assert scope["free"].shape == scope["ahead"].shape == (100,)
    assert set(model.model.terms) == {"y(k-1)", "y(k-2)^2", "x1(k-1)"}
    data = Table(pl.DataFrame({"x1": x[:400], "y": y[:400]}))
    regs = narmax_regressors({"data": data}, RegressorsParams(inputs=["x1"], output="y", degree=2, input_lags=[1, 2],
                                                              output_lags=2), SimpleContext())
    table = narmax_ope({"regressors": regs}, OpeParams(), SimpleContext())["model"]
    frame, meta = models_to_frame([model.model], model.meta_)
    assert frame.equals(table.df) and meta == table.meta
