"""``pipe dag`` names the output of a stage with several (issue 31, small ones): ``split.train``, not ``split``."""

from __future__ import annotations

from pathlib import Path

from pipeline.config import load_pipeline
from pipeline.dag import dag_mermaid, dag_text

EXAMPLE = Path(__file__).parents[2] / "configs" / "examples" / "robot_response.yaml"


def test_dag_names_the_output_of_a_split(builtin_pm):
    p = load_pipeline(EXAMPLE, builtin_pm)
    lines = {line.split()[0]: line for line in dag_text(p).splitlines()[1:]}
    assert lines["terms"].endswith("<- data: split.train")
    assert lines["validate"].endswith("<- models: response.model; data: split.valid")
    mermaid = dag_mermaid(p)
    assert '|"train -> data"|' in mermaid and '|"valid -> data"|' in mermaid
    assert 's0 -->|"table"| s1' in mermaid  # log has one output: the bare input name
