"""Inputs and outputs of narmax.regressors are names of the term grammar, or a config error names them.

Issue 29 (weak 20): a column ``'my u'`` was accepted by narmax.regressors, which wrote the term
``my u(k)``; narmax.ope then failed with a ValueError about the term, far from the cause.
"""

from __future__ import annotations

import re

import polars as pl
import pytest

from pipeline.config import load_pipeline
from pipeline.errors import ConfigError
from plugins.narmax.basis.regressors import CandidateSpec, build_regressors
from plugins.narmax.terms import parse_term
from tests.robustness.helpers import builtin_pm


@pytest.mark.parametrize("name", ["my u", "2u", "u-1", "u(k)", "", "ü"])
def test_a_column_outside_the_grammar_is_refused_naming_it(name):
    with pytest.raises(ValueError, match=re.escape(f"column {name!r} cannot be a variable of a model")):
        CandidateSpec.build([name], "y", degree=1)
    with pytest.raises(ValueError, match=re.escape(f"column {name!r}")):
        CandidateSpec.build(["u"], name, degree=1)


def test_names_of_the_grammar_give_terms_that_parse_back():
    spec = CandidateSpec.build(["u_1", "_x", "U2"], "y", degree=2, input_lags=1)
    data = pl.DataFrame({"u_1": [0.1, 0.2, 0.3], "_x": [1.0, 2.0, 3.0], "U2": [0.5, 0.4, 0.3], "y": [1.0, 0.0, 1.0]})
    names = build_regressors(data, spec).candidates
    assert len(names) == 28 and all(parse_term(n) is not None for n in names)


def test_the_config_error_is_at_the_stage(tmp_path):
    (tmp_path / "pyproject.toml").touch()
    (tmp_path / "d.csv").write_text("t,my u,y\n0,1,2\n")
    cfg = tmp_path / "p.yaml"
    cfg.write_text("name: p\nstages:\n  - id: logs\n    uses: ingest.csv\n    with: {path: d.csv}\n"
                   "  - id: terms\n    uses: narmax.regressors\n    inputs: [logs]\n"
                   "    with: {inputs: ['my u'], output: y}\n")
    with pytest.raises(ConfigError) as info:
        load_pipeline(cfg, builtin_pm())
    assert "[stage 'terms']" in str(info.value) and "column 'my u' cannot be a variable of a model" in str(info.value)
