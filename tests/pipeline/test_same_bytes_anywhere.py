"""A stage stores the same bytes wherever it runs: serial, process pool, Dask, any BLAS thread count.

On fresh caches ``configs/door_perception.yaml`` differed between a serial run and
``--executor dask --jobs 2`` (and a serial run with ``OPENBLAS_NUM_THREADS=1``) in 5 entries
under the same cache keys: the free-run selected perception models' coefficients by up to
2.1e-8 (issue 26, item 5). The chain here is that part of it (the improved perception models)
on 6 episodes, where a BLAS of 2 threads and one of 1 already gave different bytes; the
upstream stages are built once and the model stage is forced in each setting.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
from threadpoolctl import threadpool_limits

from pipeline.config import load_pipeline
from pipeline.plugins import PluginManager
from pipeline.runner import Runner

pytestmark = pytest.mark.slow  # the fast subset: pytest -m "not slow"

CONFIG = """name: anywhere
stages:
  - id: runs
    uses: scitos.simulate
    with: {scenario: door, region: A, episodes: 6, controller: hardwired, seed: 11,
           command_noise: [0.03, 0.15], plot: false}
  - {id: logs, uses: ingest.mcap, inputs: {files: runs}}
  - {id: features, uses: door.features, inputs: [logs]}
  - id: terms
    uses: narmax.regressors
    inputs: [features]
    with:
      inputs: [v, omega]
      input_lags: [1]
      output: [d, alpha, beta]
      output_lags: 1
      degree: 3
      functions: {sin_alpha: "sin(alpha)", cos_alpha: "cos(alpha)", sin_beta: "sin(beta)",
                  cos_beta: "cos(beta)", inv_d: "1/d"}
  - id: model
    uses: narmax.ope
    inputs: [terms]
    with: {criterion: bic, selection: free_run, min_improvement: 0.01, folds: 2, refine: true}
"""


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """A project whose cache holds the whole chain, built serially."""
    root = tmp_path_factory.mktemp("anywhere")
    (root / "pyproject.toml").touch()
    (root / "pipe.yaml").write_text(CONFIG)
    pm = PluginManager()
    assert Runner(load_pipeline(root / "pipe.yaml", pm), pm).run()["ok"]
    return root


def model_bytes(built: Path, tmp_path: Path, blas_threads: int, **kw) -> dict[str, str]:
    """Rerun the model stage (forced) on a copy of the built cache; the digests of its tables."""
    root = tmp_path / f"copy-{blas_threads}-{kw.get('executor', 'serial')}-{kw.get('jobs', 1)}"
    shutil.copytree(built, root)
    pm = PluginManager()
    with threadpool_limits(limits=blas_threads, user_api="blas"):  # what the machine would give
        summary = Runner(load_pipeline(root / "pipe.yaml", pm), pm, force=["model"], **kw).run()
    (model,) = [s for s in summary["stages"] if s["id"] == "model"]
    assert model["status"] == "run"
    return {name: hashlib.sha256(Path(out["path"]).read_bytes()).hexdigest() for name, out in model["outputs"].items()}


def test_the_model_is_byte_identical_across_blas_threads_and_executors(built, tmp_path):
    one = model_bytes(built, tmp_path, 1)
    assert model_bytes(built, tmp_path, 2) == one
    assert model_bytes(built, tmp_path, 2, jobs=2) == one
    pytest.importorskip("distributed")
    assert model_bytes(built, tmp_path, 2, jobs=2, executor="dask") == one


BRANCHES = """name: branches
stages:
  - {id: runs, uses: scitos.simulate, with: {scenario: door, region: A, episodes: 4, seed: 11, plot: false}}
  - {id: more_runs, uses: scitos.simulate, with: {scenario: door, region: A, episodes: 3, seed: 12, plot: false}}
  - {id: logs, uses: ingest.mcap, inputs: {files: runs}}
  - {id: more_logs, uses: ingest.mcap, inputs: {files: more_runs}}
  - {id: features, uses: door.features, inputs: [logs]}
  - {id: more_features, uses: door.features, inputs: [more_logs]}
  - id: terms
    uses: narmax.regressors
    inputs: [features]
    with: {inputs: [d, alpha, beta], output: [v, omega], degree: 2}
  - {id: model, uses: narmax.ope, inputs: [terms], with: {criterion: bic}}
  - {id: check, uses: narmax.validate, inputs: {models: [model], data: more_features}, with: {mode: one_step}}
  - id: closed
    uses: scitos.simulate
    inputs: {models: [model]}
    with: {scenario: door, region: A, episodes: 3, controller: model, seed: 3, plot: false}
  - id: lyapunov
    uses: stability.lyapunov
    inputs: {models: [model]}
    with: {plant: paper, candidate: paper, restructure: paper, sweep: {K: {values: [10]}}, search: false,
           simulate: false, plot: false}
"""


def entry_files(cache: Path) -> dict[str, dict[str, str]]:
    """Every entry of ``cache``: key -> {file: SHA-256 of its bytes}."""
    return {entry.name: {str(f.relative_to(entry)): hashlib.sha256(f.read_bytes()).hexdigest()
                         for f in sorted(entry.rglob("*")) if f.is_file() and f.name != "manifest.json"}
            for entry in sorted((cache / "objects").glob("*/*"))}


def test_stages_side_by_side_store_the_bytes_of_a_serial_run(tmp_path):
    """Branches of the main job's shape, built serially and with two jobs on fresh caches: every file equal."""
    caches = {}
    for jobs in (1, 2):
        root = tmp_path / f"jobs{jobs}"
        root.mkdir()
        (root / "pyproject.toml").touch()
        (root / "pipe.yaml").write_text(BRANCHES)
        pm = PluginManager()
        summary = Runner(load_pipeline(root / "pipe.yaml", pm), pm, jobs=jobs).run()
        assert {s["status"] for s in summary["stages"]} == {"run"}
        caches[jobs] = entry_files(root / "datasets" / "cache")
    assert len(caches[1]) == 11
    assert caches[2] == caches[1]
