from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from pipeline import cli

CONFIG = """name: cli
stages:
  - {id: nums, uses: toy.numbers, with: {n: 3}}
  - {id: scaled, uses: toy.scale, inputs: [nums]}
"""


@pytest.fixture
def invoke(pm, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    runner = CliRunner()

    def call(*args: str):
        return runner.invoke(cli.app, list(args))

    return call


def test_run_then_rerun_hits_cache_json_summary(invoke, write_config):
    path = write_config(CONFIG)
    first = invoke("run", str(path), "--json")
    assert first.exit_code == 0, first.output
    summary = json.loads(first.stdout)
    assert [s["status"] for s in summary["stages"]] == ["run", "run"]
    assert summary["stages"][0]["metrics"] == {"rows": 3}
    assert summary["stages"][1]["outputs"]["out"]["rows"] == 3
    again = json.loads(invoke("run", str(path), "--json").stdout)
    assert [s["status"] for s in again["stages"]] == ["hit", "hit"]


def test_dry_run_shows_the_plan(invoke, write_config):
    path = write_config(CONFIG)
    invoke("run", str(path), "--until", "nums")
    plan = json.loads(invoke("run", str(path), "--dry-run", "--json").stdout)
    assert [(p["id"], p["action"]) for p in plan] == [("nums", "hit"), ("scaled", "run")]


def test_invalid_config_exits_2_with_position(invoke, write_config):
    path = write_config("name: x\nstages:\n  - {id: a, uses: toy.numbres}\n")
    result = invoke("run", str(path))
    assert result.exit_code == 2
    assert f"{path}:3:19: [stage 'a'] unknown stage type 'toy.numbres'" in result.stderr
    assert "Traceback" not in result.output


def test_stage_failure_exits_1_with_one_line(invoke, write_config):
    path = write_config("name: x\nstages:\n  - {id: a, uses: toy.fail, with: {kind: bug}}\n")
    result = invoke("run", str(path))
    assert result.exit_code == 1
    assert result.stderr.strip().splitlines()[-1].startswith("Error: stage 'a' (toy.fail) failed:")
    verbose = invoke("--verbose", "run", str(path), "--force", "*")
    assert "Traceback" in verbose.stderr and "ZeroDivisionError" in verbose.stderr


def test_show_prints_head_and_exports(invoke, write_config, tmp_path):
    path = write_config(CONFIG)
    assert invoke("show", str(path), "scaled").exit_code == 1  # not run yet: says so
    invoke("run", str(path))
    shown = invoke("show", str(path), "scaled")
    assert shown.exit_code == 0 and "3 rows x 2 columns" in shown.stdout
    for suffix in ("csv", "parquet"):
        target = tmp_path / f"out.{suffix}"
        assert invoke("show", str(path), "scaled.out", "--output", str(target)).exit_code == 0
        assert target.stat().st_size > 0


def test_stages_and_plugins_listing(invoke):
    stages = invoke("stages", "--json")
    docs = {d["name"]: d for d in json.loads(stages.stdout)}
    assert docs["toy.numbers"]["params"][0] == {"name": "n", "type": "int", "required": False, "default": 5,
                                                "description": "How many rows."}
    assert docs["toy.total"]["inputs"] == [{"name": "parts", "optional": False, "many": True, "gather": False,
                                           "doc": ""}]
    assert "toy.numbers" in invoke("stages").stdout
    plugins = json.loads(invoke("plugins", "--json").stdout)
    toy = next(v for k, v in plugins.items() if "toy_plugin" in k)
    assert toy["hooks"] == ["pipe_register_stages"] and "toy.numbers" in toy["stages"]


def test_cache_ls_and_clear_with_keep(invoke, write_config, tmp_path):
    path = write_config(CONFIG)
    invoke("run", str(path))
    cache = str(tmp_path / "datasets" / "cache")
    listing = json.loads(invoke("cache", "ls", "--cache", cache, "--json").stdout)
    assert sorted(e["stage"] for e in listing) == ["nums", "scaled"]
    path.write_text(CONFIG.replace("n: 3", "n: 4"))
    invoke("run", str(path))
    cleared = invoke("cache", "clear", "--keep", str(path), "--yes")
    assert cleared.exit_code == 0 and "removed 2 entries" in cleared.stdout
    assert len(json.loads(invoke("cache", "ls", "--cache", cache, "--json").stdout)) == 2


def test_force_alone_means_every_stage():
    assert cli.normalise_argv(["run", "c.yaml", "--force"]) == ["run", "c.yaml", "--force", "*"]
    assert cli.normalise_argv(["run", "--force", "c.yaml"]) == ["run", "--force", "*", "c.yaml"]
    assert cli.normalise_argv(["run", "c.yaml", "--force", "--json"]) == ["run", "c.yaml", "--force", "*", "--json"]
    assert cli.normalise_argv(["run", "c.yaml", "--force", "v_model"]) == ["run", "c.yaml", "--force", "v_model"]


def test_json_summary_is_printed_for_a_failed_run(invoke, write_config):
    path = write_config("name: x\nstages:\n  - {id: a, uses: toy.numbers}\n  - {id: b, uses: toy.fail, inputs: [a]}\n")
    result = invoke("run", str(path), "--json")
    assert result.exit_code == 1
    summary = json.loads(result.stdout)
    assert summary["ok"] is False and "some.mcap, message 7: bad bytes" in summary["error"]
    assert [(s["id"], s["status"]) for s in summary["stages"]] == [("a", "run"), ("b", "failed")]
