"""The report's table references are checked when the config loads, each at its place in the file."""

from __future__ import annotations

import pytest

from pipeline.config import load_pipeline
from pipeline.errors import ConfigError
from pipeline.plugins import PluginManager

CONFIG = """name: rep
stages:
  - {id: a, uses: scitos.simulate, with: {episodes: 1}}
  - id: report
    uses: report.markdown
    inputs: {tables: [a.summary, a.plot]}
    with:
      title: T
      sections:
        - {title: S, tables: [a.sumary], figures: [a.plot], columns: {a: [x]}}
      compare:
        - {quantity: q, value: {table: b.summary, column: c}}
"""


def test_bad_references_are_config_errors_with_positions(tmp_path):
    (tmp_path / "pyproject.toml").touch()
    path = tmp_path / "r.yaml"
    path.write_text(CONFIG)
    with pytest.raises(ConfigError) as info:
        load_pipeline(path, PluginManager(load_entry_points=False))
    got = [(p.line, p.column, p.message) for p in info.value.problems]
    assert got == [
        (10, 31, "parameter 'sections.0.tables.0' refers to table 'a.sumary': not among the stage's inputs "
                 "(did you mean 'a.summary'?); inputs: a.summary, a.plot"),
        (10, 74, "parameter 'sections.0.columns.a' refers to table 'a': several of its outputs are inputs; "
                 "name one as 'stage.output'; inputs: a.summary, a.plot"),
        (12, 40, "parameter 'compare.0.value.table' refers to table 'b.summary': not among the stage's inputs "
                 "(did you mean 'a.summary'?); inputs: a.summary, a.plot"),
    ]
    path.write_text(CONFIG.replace("a.sumary", "a.summary").replace("{a: [x]}", "{a.summary: [x]}")
                    .replace("b.summary", "a.summary"))
    assert load_pipeline(path, PluginManager(load_entry_points=False)).stages["report"]
