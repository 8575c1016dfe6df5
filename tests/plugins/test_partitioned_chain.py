"""The built-in partitioned stages (coarse code, door features, regressors) in many small slices
store exactly the rows their functions give on the whole input."""

from __future__ import annotations

import dataclasses

import pytest

from pipeline.config import load_pipeline
from pipeline.errors import StageError
from pipeline.plugins import PluginManager
from pipeline.runner import Runner
from pipeline.stage import SimpleContext

pytestmark = pytest.mark.slow  # the fast subset: pytest -m "not slow"

CHAIN = """name: sliced
plugins: [plugins.scitos.plugin, plugins.ingest.plugin, plugins.laser.plugin, plugins.narmax.plugin]
stages:
  - {id: runs, uses: scitos.simulate, with: {episodes: 4, seed: 3, max_time: 10, plot: false}}
  - {id: scans, uses: ingest.mcap, inputs: {files: runs.logs}}
  - {id: sectors, uses: laser.coarse_code, inputs: [scans], with: {sectors: 11, drop_ranges: true}}
  - {id: feats, uses: door.features, inputs: [scans], with: {drop_ranges: true}}
  - {id: reg, uses: narmax.regressors, inputs: [feats],
     with: {inputs: [d, alpha, beta], output: [v, omega], degree: 2, input_lags: 2}}
"""


@pytest.fixture(scope="module")
def sliced(tmp_path_factory):
    """The chain run with slices of 37 rows (scans) and 60 rows (regressors), on two processes."""
    folder = tmp_path_factory.mktemp("sliced")
    (folder / "pyproject.toml").touch()
    (folder / "pipe.yaml").write_text(CHAIN)
    pm = PluginManager(load_defaults=False, load_entry_points=False)
    pipeline = load_pipeline(folder / "pipe.yaml", pm)
    pm = pipeline.plugin_manager  # the config's plugins are registered on the pipeline's own manager
    for name, rows in (("laser.coarse_code", 37), ("door.features", 37), ("narmax.regressors", 60)):
        spec = pm.stages[name]
        pm.stages[name] = dataclasses.replace(spec, partition=dataclasses.replace(spec.partition, rows=rows))
        for node in pipeline.stages.values():
            if node.type == name:
                node.spec = pm.stages[name]
    runner = Runner(pipeline, pm, jobs=2)
    summary = runner.run()
    keys = {s["id"]: s["key"] for s in summary["stages"]}
    return runner, keys, {s["id"]: s for s in summary["stages"]}


@pytest.mark.parametrize(("stage", "upstream", "name", "output"), [
    ("sectors", "scans", "scans", "out"), ("feats", "scans", "scans", "out"), ("reg", "feats", "data", "regressors")
])
def test_sliced_output_equals_the_whole_input_run(sliced, stage, upstream, name, output):
    runner, keys, summary = sliced
    node = runner.pipeline.stages[stage]
    assert summary[upstream]["outputs"][next(iter(summary[upstream]["outputs"]))]["rows"] > 100  # many slices
    source = runner.cache.load(keys[upstream], "scans" if upstream == "scans" else "out")
    ctx = SimpleContext()
    whole = node.spec.func({name: source}, node.params, ctx)
    got = runner.cache.load(keys[stage], output)
    assert got.df.equals(whole.df)
    assert got.meta == whole.meta
    assert {k: v for k, v in summary[stage]["metrics"].items()} == ctx.metrics


def test_bad_input_in_a_slice_fails_the_stage_naming_the_input(sliced):
    runner, _, _ = sliced
    folder = runner.pipeline.path.parent
    (folder / "bad.yaml").write_text(CHAIN.replace("sectors: 11,", "sectors: 11, column: rangez,"))
    pm = PluginManager(load_defaults=False, load_entry_points=False)
    with pytest.raises(StageError, match=r"sectors.*rangez") as info:
        Runner(load_pipeline(folder / "bad.yaml", pm), pm, jobs=2, until="sectors").run()
    assert "scans" in str(info.value)  # the input it read
    assert not list((runner.cache.root / "tmp").glob("*scratch*"))  # parts of the failed stage are gone
