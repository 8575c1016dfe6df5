"""--set overrides: validated like the file, recorded in the summary, cached like any run."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

import pipeline
from pipeline import cli
from pipeline.config import load_pipeline
from pipeline.errors import ConfigError

CHAIN = """
name: chain
vars: {count: 4}
stages:
  - id: nums
    uses: toy.numbers
    with: {n: "${count}"}
  - id: scaled
    uses: toy.scale
    inputs: [nums]
"""


@pytest.fixture
def invoke(pm, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    return lambda *args: CliRunner().invoke(cli.app, list(args))


def test_values_are_yaml_and_reach_the_params(pm, write_config):
    p = load_pipeline(write_config(CHAIN), pm, overrides=["scaled.factor=0.5", "vars.count=7", "nums.start=-0.5"])
    assert p.stages["scaled"].params.factor == 0.5
    assert p.stages["nums"].params.n == 7 and p.stages["nums"].params.start == -0.5
    assert p.overrides == {"scaled.factor": 0.5, "vars.count": 7, "nums.start": -0.5}


@pytest.mark.parametrize(("override", "message"), [
    ("scaled.factr=3", "--set scaled.factr=3: [stage 'scaled'] unknown parameter 'factr' (did you mean 'factor'?)"),
    ("scald.factor=3", "--set scald.factor=3: no stage 'scald' in the pipeline (did you mean 'scaled'?)"),
    ("vars.cont=3", "--set vars.cont=3: no variable 'cont' in 'vars' (did you mean 'count'?); defined: count"),
    ("scaled.factor=[1, 2]", "--set scaled.factor=[1, 2]: [stage 'scaled'] parameter 'factor': Input should be"),
    ("scaled.factor", "an override must look like STAGE.PARAM=VALUE, got 'scaled.factor'"),
    ("factor=2", "the key must be STAGE.PARAM (nested: STAGE.A.B) or vars.NAME, got 'factor'"),
    ("scaled.factor={", "--set scaled.factor={: the value is not valid YAML"),
    ("scaled.factor.x=1", "--set scaled.factor.x=1: [stage 'scaled'] parameter 'factor': Input should be"),
])
def test_bad_overrides_are_config_errors_naming_the_override(pm, write_config, override, message):
    with pytest.raises(ConfigError) as info:
        load_pipeline(write_config(CHAIN), pm, overrides=[override])
    assert message in str(info.value)


def test_nested_keys_create_and_edit_mappings(pm, write_config):
    from pipeline.overrides import apply_overrides, parse_overrides

    doc = {"vars": {}, "stages": [{"id": "s", "with": {"limits": {"v": 1, "w": 2}, "flat": 3}}]}
    parsed, problems = parse_overrides(["s.limits.v=5", "s.new.deep.x=1", "s.flat.x=1"])
    written, more = apply_overrides(doc, parsed)
    assert not problems
    assert doc["stages"][0]["with"] == {"limits": {"v": 5, "w": 2}, "flat": 3, "new": {"deep": {"x": 1}}}
    assert written == {("stages", 0, "with", "limits", "v"): "--set s.limits.v=5",
                       ("stages", 0, "with", "new", "deep", "x"): "--set s.new.deep.x=1"}
    assert [str(p) for p in more] == ["--set s.flat.x=1: [stage 's'] cannot set 'flat.x': 'flat' is not a mapping"]


@pytest.mark.slow
def test_cli_set_runs_caches_and_records(invoke, write_config, pm):
    path = write_config(CHAIN)
    first = json.loads(invoke("run", str(path), "--json", "--set", "scaled.factor=5").stdout)
    assert first["overrides"] == {"scaled.factor": 5}
    assert [s["status"] for s in first["stages"]] == ["run", "run"]
    again = json.loads(invoke("run", str(path), "--json", "--set", "scaled.factor=5").stdout)
    assert [s["status"] for s in again["stages"]] == ["hit", "hit"]
    history = invoke("runs", "--cache", str(path.parent / "datasets" / "cache"), "--json")
    assert history.exit_code == 0, history.output
    assert [r["overrides"] for r in json.loads(history.stdout)] == [{"scaled.factor": 5}] * 2
    plain = json.loads(invoke("run", str(path), "--json").stdout)
    assert plain["overrides"] == {} and [s["status"] for s in plain["stages"]] == ["hit", "run"]
    run = pipeline.run(path, set={"scaled.factor": 5}, pm=pm)
    assert run.table("scaled")["x"].to_list() == [0.0, 5.0, 10.0, 15.0]
    assert [s["status"] for s in run.summary["stages"]] == ["hit", "hit"]


def test_cli_misspelt_override_exits_2(invoke, write_config):
    result = invoke("run", str(write_config(CHAIN)), "--set", "scaled.factr=5")
    assert result.exit_code == 2
    assert "did you mean 'factor'?" in result.output


def test_matrix_from_the_command_line(invoke, write_config):
    result = invoke("run", str(write_config(CHAIN)), "--dry-run", "--set", "scaled.matrix.factor=[1, 2, 3]")
    assert result.exit_code == 0, result.output
    assert "scaled[factor=2]" in result.output and "matrix: scaled -> 3 stages" in result.output
    assert "override: scaled.matrix.factor=[1, 2, 3]" in result.output


def test_a_command_line_sweep_replaces_the_files_value_and_keeps_its_cache_key(pm, write_config):
    from pipeline.runner import Runner

    path = write_config(CHAIN)
    plain = {p.stage_id: p.key for p in Runner(load_pipeline(path, pm), pm).plan()}
    swept = load_pipeline(path, pm, overrides=["vars.count=5", "nums.matrix.n=[4, 5]"])
    keys = {p.stage_id: p.key for p in Runner(swept, pm).plan()}
    assert swept.variants["nums"] == ["nums[n=4]", "nums[n=5]"]
    assert keys["nums[n=4]"] == plain["nums"]  # a variant's key depends on its params, not its id
    assert keys["scaled[n=4]"] == plain["scaled"]
