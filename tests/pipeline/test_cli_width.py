"""Table output that fits (issue 31 item 9): piped, ``pipe`` prints tables whole, never cut to 80 columns."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from pipeline import cli

LONG = "a_stage_whose_identifier_is_much_longer_than_eighty_columns_allow_for_one_cell"
CONFIG = f"""name: wide
stages:
  - {{id: {LONG}, uses: toy.numbers, with: {{n: 3}}}}
"""


def test_piped_tables_print_whole(pm, monkeypatch, write_config, tmp_path):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    invoke = lambda *args: CliRunner().invoke(cli.app, [str(a) for a in args])  # noqa: E731
    path = write_config(CONFIG)
    ran = invoke("run", path)
    assert ran.exit_code == 0, ran.output
    assert LONG in ran.stdout  # the run summary's stage column
    cache = tmp_path / "datasets" / "cache"
    (run,) = json.loads(invoke("runs", "--cache", cache, "--json").stdout)
    shown = invoke("runs", "show", run["id"], "--cache", cache)
    assert shown.exit_code == 0, shown.output
    assert LONG in shown.stdout and "…" not in shown.stdout
    assert max(len(line) for line in shown.stdout.splitlines()) > 80


def test_help_says_so():
    text = CliRunner().invoke(cli.app, ["--help"]).stdout
    assert "full width" in text and "--json" in text
