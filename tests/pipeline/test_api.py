"""pipeline.run, the Python API: configs as paths or dicts, tables, metadata, files, errors; pipe dag."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

import pipeline
from pipeline import cli
from pipeline.config import load_pipeline
from pipeline.dag import dag_mermaid, dag_text
from pipeline.errors import ConfigError, StageError

DOC = {
    "name": "api",
    "stages": [
        {"id": "nums", "uses": "toy.numbers", "with": {"n": 3}},
        {"id": "scaled", "uses": "toy.scale", "inputs": ["nums"], "with": {"factor": 10}},
        {"id": "docs", "uses": "toy.files"},
        {"id": "sum", "uses": "toy.total", "inputs": {"parts": ["nums", "scaled"]}},
    ],
}


@pytest.fixture(autouse=True)
def _in_a_fresh_folder(tmp_path_factory, monkeypatch):
    """A dict config's output folder is relative to where it runs: a folder of its own, never the
    checkout (and never inside the tests' caches)."""
    monkeypatch.chdir(tmp_path_factory.mktemp("here"))


def test_run_a_dict_and_read_tables_meta_files(pm, tmp_path):
    run = pipeline.run(DOC, pm=pm, cache=tmp_path / "cache")
    assert run.ok and run.stages == ["nums", "docs", "scaled", "sum"]
    assert run.table("scaled")["x"].to_list() == [0.0, 10.0, 20.0]
    assert run.table("scaled.out").equals(run.table("scaled"))
    assert run.meta("scaled") == {"factor": 10.0}
    files = run.files("docs")
    assert [f.read_text() for f in files] == ["file 0\n", "file 1\n"] and all(f.is_absolute() for f in files)
    assert run.table("sum")["total"][0] == pytest.approx(33.0)
    assert run.summary["stages"][0]["metrics"] == {"rows": 3}
    assert DOC["stages"][1]["with"] == {"factor": 10}  # the caller's dict is not edited


def test_overrides_until_force(pm, tmp_path):
    run = pipeline.run(DOC, pm=pm, cache=tmp_path / "cache", set=["scaled.factor=2"], until="scaled")
    assert run.stages == ["nums", "scaled"]
    assert run.summary["overrides"] == {"scaled.factor": 2}
    with pytest.raises(pipeline.PipeError, match="stage 'sum' was not part of this run"):
        run.table("sum")
    again = pipeline.run(DOC, pm=pm, cache=tmp_path / "cache", set={"scaled.factor": 2}, until="scaled",
                         force="scaled")
    assert [s["status"] for s in again.summary["stages"]] == ["hit", "run"]
    everything = pipeline.run(DOC, pm=pm, cache=tmp_path / "cache", force=True)
    assert {s["status"] for s in everything.summary["stages"]} == {"run"}


def test_errors_are_the_clis(pm, tmp_path):
    bad = {"name": "bad", "stages": [{"id": "nums", "uses": "toy.numbrs"}]}
    with pytest.raises(ConfigError, match="<dict>: \\[stage 'nums'\\] unknown stage type 'toy.numbrs' "
                                          "\\(did you mean 'toy.numbers'\\?\\)"):
        pipeline.run(bad, pm=pm, cache=tmp_path)
    failing = {"name": "f", "stages": [{"id": "boom", "uses": "toy.fail", "with": {"kind": "bug"}}]}
    with pytest.raises(StageError, match="stage 'boom' \\(toy.fail\\) failed: ZeroDivisionError: division by zero"):
        pipeline.run(failing, pm=pm, cache=tmp_path)
    with pytest.raises(ConfigError, match="a pipeline must be a mapping"):
        pipeline.run([1], pm=pm)  # type: ignore[arg-type]
    run = pipeline.run(DOC, pm=pm, cache=tmp_path / "c")
    with pytest.raises(ConfigError, match="no stage 'scald' \\(did you mean 'scaled'\\?\\)"):
        run.table("scald")
    with pytest.raises(ConfigError, match="has no output 'ot' \\(did you mean 'out'\\?\\)"):
        run.table("scaled.ot")


def test_paths_and_plugins_in_a_dict_resolve_against_base_dir(pm, tmp_path):
    plugin = Path(__file__).with_name("toy_plugin.py")
    (tmp_path / "toy.py").write_text(plugin.read_text())
    doc = {"name": "local", "plugins": ["toy.py"], "cache": "c", "stages": [{"id": "n", "uses": "toy.numbers"}]}
    from pipeline.config import pipeline_from_dict
    from pipeline.plugins import PluginManager

    fresh = PluginManager(load_defaults=False, load_entry_points=False)
    (tmp_path / "pyproject.toml").touch()
    p = pipeline_from_dict(doc, fresh, base_dir=tmp_path)
    assert p.cache_dir == tmp_path / "c" and p.stages["n"].params.n == 5


DAG = """
name: dag
stages:
  - {id: nums, uses: toy.numbers}
  - {id: scaled, uses: toy.scale, inputs: [nums], matrix: {factor: [1, 2]}}
  - {id: sum, uses: toy.total, inputs: ["scaled[*]", nums]}
"""


def test_dag_text_and_mermaid(pm, write_config, monkeypatch):
    p = load_pipeline(write_config(DAG), pm)
    assert dag_text(p).splitlines() == [
        "dag: 4 stages",
        "  nums              (toy.numbers)",
        "  scaled[factor=1]  (toy.scale)  <- data: nums",
        "  scaled[factor=2]  (toy.scale)  <- data: nums",
        "  sum               (toy.total)  <- parts: scaled[factor=1], scaled[factor=2], nums",
    ]
    mermaid = dag_mermaid(p).splitlines()
    assert mermaid[0] == "flowchart TD"
    assert '  s1["scaled[factor=1]<br/><small>toy.scale</small>"]' in mermaid
    assert '  s0 -->|"data"| s1' in mermaid and '  s2 -->|"parts"| s3' in mermaid
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    result = CliRunner().invoke(cli.app, ["dag", str(write_config(DAG)), "--mermaid"])
    assert result.exit_code == 0 and result.stdout.strip() == dag_mermaid(p)


def test_show_json(pm, write_config, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    path = write_config(DAG)
    invoke = lambda *a: CliRunner().invoke(cli.app, list(a))  # noqa: E731
    missing = invoke("show", str(path), "scaled[factor=2]", "--json")
    assert missing.exit_code == 1 and "pipe run" in missing.output and "--until 'scaled[factor=2]'" in missing.output
    assert invoke("run", str(path)).exit_code == 0
    shown = json.loads(invoke("show", str(path), "scaled[factor=2]", "--json", "-n", "2").stdout)
    assert shown["rows"] == 5 and shown["meta"] == {"factor": 2.0}
    assert shown["head"] == [{"i": 0, "x": 0.0}, {"i": 1, "x": 2.0}]
    assert shown["schema"] == {"i": "Int64", "x": "Float64"}


def test_shell_completion_is_on_and_completes_stage_ids(pm, write_config, monkeypatch):
    import typer

    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    assert "--install-completion" in CliRunner().invoke(cli.app, ["--help"]).stdout
    ctx = typer.Context(typer.main.get_command(cli.app), info_name="pipe")
    ctx.params["config"] = str(write_config(DAG))
    assert cli.complete_stage(ctx, "sc") == ["scaled", "scaled[factor=1]", "scaled[factor=2]"]
    ctx.params["config"] = "missing.yaml"
    assert cli.complete_stage(ctx, "") == []


# -- arguments checked up front (issue 29 weak 17) ----------------------------------------------------
def test_one_override_string_is_one_override(pm, tmp_path):
    run = pipeline.run(DOC, pm=pm, cache=tmp_path / "cache", set="scaled.factor=3", until="scaled")
    assert run.summary["overrides"] == {"scaled.factor": 3}
    assert pipeline.load(DOC, pm=pm, set="nums.n=2").overrides == {"nums.n": 2}


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"force": 123}, TypeError, "force must be True, a stage id or a list of stage ids, got int 123"),
    ({"force": ["nums", 1]}, TypeError, "force must be True, a stage id or a list of stage ids, got list"),
    ({"jobs": "2"}, TypeError, "jobs must be an integer (0: one worker per core), got str '2'"),
    ({"jobs": True}, TypeError, "jobs must be an integer (0: one worker per core), got bool True"),
    ({"jobs": -1}, ValueError, "jobs must be 0 (one worker per core) or more, got -1"),
    ({"pm": 1}, TypeError, "pm must be a pipeline.plugins.PluginManager, got int 1"),
    ({"set": 5}, TypeError, "set must be a mapping, a 'stage.param=value' string or a list of them, got int 5"),
    ({"set": ["a.b=1", 2]}, TypeError, "set: each override must be a 'stage.param=value' string, got int 2"),
    ({"set": {1: 2}}, TypeError, "set: the keys of a mapping must be 'stage.param' strings, got int 1"),
    ({"until": 3}, TypeError, "until must be a stage id, got int 3"),
    ({"executor": ["serial"]}, TypeError, "executor must be an executor name"),
    ({"cache": 7}, TypeError, "cache must be a folder path, got int 7"),
    ({"progress": "yes"}, TypeError, "progress must be True or False, got str 'yes'"),
])
def test_wrong_arguments_name_themselves_before_anything_runs(pm, tmp_path, monkeypatch, kwargs, error, message):
    monkeypatch.chdir(tmp_path)
    kwargs = {"pm": pm, "cache": tmp_path / "cache", **kwargs}
    with pytest.raises(error) as info:
        pipeline.run(DOC, **kwargs)
    assert message in str(info.value)
    assert not (tmp_path / "cache").exists()  # refused before the cache was touched
