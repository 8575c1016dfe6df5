"""A contract every registered stage type keeps (built-ins checked here; plugin authors can reuse it)."""

from __future__ import annotations

import pickle

import pytest

from pipeline.plugins import PluginManager
from pipeline.stage import Params


def built_in_stages():
    return sorted(PluginManager(load_entry_points=False).stages.values(), key=lambda s: s.name)


@pytest.mark.parametrize("spec", built_in_stages(), ids=lambda s: s.name)
def test_stage_contract(spec):
    assert "." in spec.name and spec.name == spec.name.lower()
    assert spec.summary, f"{spec.name} needs a doc line for 'pipe stages'"
    assert spec.outputs and len(set(spec.outputs)) == len(spec.outputs)
    assert issubclass(spec.params, Params)
    assert spec.params.model_config.get("extra") == "forbid"
    for name, field in spec.params.model_fields.items():
        assert field.description, f"{spec.name}: parameter {name!r} has no description"
    names = [i.name for i in spec.input_specs]
    assert len(set(names)) == len(names)
    assert pickle.loads(pickle.dumps(spec.func)) is spec.func  # module-level: runs in worker processes
