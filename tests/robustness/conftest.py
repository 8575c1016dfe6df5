"""A small real pipeline of built-in stages, run once uninterrupted: the reference for kill and concurrency tests."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.robustness.helpers import (
    REAL_PIPELINE,
    make_project,
    output_digests,
    pipe_run,
    snapshot_code,
)

STAGES = ("runs", "scans", "feats", "reg", "ope")
RUN_TIMEOUT_S = 120


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> dict:
    """An uninterrupted run: digests of every stored output, each stage's key, and its project folder.

    Tests rerun the pipeline in the same folder (``fresh_project``): ingest's ``source`` column
    holds the absolute paths of the MCAP files inside the cache, so only runs in the same
    folder can be byte-identical.
    """
    code = snapshot_code(tmp_path_factory.mktemp("code"))
    cfg = make_project(tmp_path_factory.mktemp("project"), REAL_PIPELINE)
    proc = pipe_run(cfg, "--json", jobs=2, code=code)
    out, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    assert proc.returncode == 0, err.decode()
    summary = json.loads(out)
    digests = output_digests(cfg.parent / "datasets" / "cache")
    assert any(k.endswith("model.parquet") for k in digests)
    shutil.rmtree(cfg.parent / "datasets")
    return {"config": cfg, "code": code, "digests": digests, "keys": {s["id"]: s["key"] for s in summary["stages"]}}


@pytest.fixture
def fresh_project(reference) -> Iterator[Path]:
    """The reference's project folder with no cache and no outputs (removed again afterwards)."""
    cfg: Path = reference["config"]
    shutil.rmtree(cfg.parent / "datasets", ignore_errors=True)
    yield cfg
    shutil.rmtree(cfg.parent / "datasets", ignore_errors=True)
