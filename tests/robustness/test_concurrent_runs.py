"""Two runs of the same real config at once, on one cache: both succeed and store the same bytes."""

from __future__ import annotations

import json

import pytest

from tests.robustness.conftest import RUN_TIMEOUT_S
from tests.robustness.helpers import has_stages, output_digests, pipe_run

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    not has_stages("scitos.simulate", "ingest.mcap", "door.features", "narmax.regressors", "narmax.ope"),
    reason="the built-in stages of the pipeline are not all registered yet",
)]


def test_two_concurrent_runs_of_a_real_pipeline_agree(reference, fresh_project):
    cfg = fresh_project
    code = reference["code"]
    a, b = pipe_run(cfg, "--json", jobs=1, code=code), pipe_run(cfg, "--json", jobs=1, code=code)
    (out_a, err_a), (out_b, err_b) = a.communicate(timeout=RUN_TIMEOUT_S), b.communicate(timeout=RUN_TIMEOUT_S)
    assert a.returncode == 0, err_a.decode()
    assert b.returncode == 0, err_b.decode()
    sa, sb = json.loads(out_a), json.loads(out_b)
    assert [s["key"] for s in sa["stages"]] == [s["key"] for s in sb["stages"]]
    for x, y in zip(sa["stages"], sb["stages"], strict=True):  # same outputs, whoever built them
        assert x["outputs"] == y["outputs"]
    assert output_digests(cfg.parent / "datasets" / "cache") == reference["digests"]
    tmp = cfg.parent / "datasets" / "cache" / "tmp"
    assert not [p for p in tmp.iterdir() if not p.name.startswith("trash")], "staging folders left behind"
