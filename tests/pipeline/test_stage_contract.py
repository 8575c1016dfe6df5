"""The stage contract: every built-in keeps it (through the check exported to plugin authors),
specs check their shape when built, and a missing required plugin is reported at registration."""

from __future__ import annotations

import pytest
from pydantic import ConfigDict, Field

from pipeline import Input, Params, StageSpec, hookimpl
from pipeline.plugins import PluginLoadError, PluginManager
from pipeline.testing import check_stage, stage_problems


def built_in_stages():
    return sorted(PluginManager(load_entry_points=False).stages.values(), key=lambda s: s.name)


@pytest.mark.parametrize("spec", built_in_stages(), ids=lambda s: s.name)
def test_stage_contract(spec):
    check_stage(spec)


class Good(Params):
    n: int = Field(1, description="A count.")


def good(inputs, params, ctx):
    """A stage that keeps the contract."""


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"name": "Smooth"}, "the name must be dotted lower case like 'myplugin.smooth', got 'Smooth'"),
    ({"func": lambda i, p, c: None}, "func must be a module-level function (it runs in worker processes), "
                                     "got '<lambda>'"),
    ({"params": dict}, "params must be a subclass of pipeline.Params"),
    ({"inputs": ("a", Input("a"))}, "duplicate input names: ['a']"),
    ({"outputs": ("out", "out")}, "duplicate output names: ['out']"),
    ({"outputs": ("bad name",)}, "output names must be identifiers, got ['bad name']"),
    ({"outputs": ()}, "a stage needs at least one output"),
    ({"inputs": (Input("x", gather=True),)}, "only many inputs can gather variants: ['x']"),
    ({"requires": "narmax"}, "requires must be a tuple of plugin names"),
])
def test_a_spec_checks_itself_when_built(kwargs, message):
    with pytest.raises(TypeError, match="invalid StageSpec") as info:
        StageSpec(**{"name": "my.good", "func": good, "params": Good, **kwargs})
    assert message in str(info.value)


def undocumented(inputs, params, ctx):
    return None


def test_docstring_or_doc_is_required():
    with pytest.raises(TypeError, match="give it a docstring or doc="):
        StageSpec("my.bare", undocumented)
    StageSpec("my.bare", undocumented, doc="Documented here instead.")


class Loose(Params):
    model_config = ConfigDict(extra="ignore", frozen=False)
    x: int = 1


def test_check_stage_lists_every_broken_rule():
    check_stage(StageSpec("my.good", good, Good))
    problems = stage_problems(StageSpec("my.loose", good, Loose))
    assert problems == [
        "Loose must forbid unknown keys (extra='forbid'; subclass pipeline.Params)",
        "Loose must be frozen (its JSON is part of the cache key)",
        "parameter 'x' has no description (Field(description=...))",
    ]
    with pytest.raises(AssertionError, match="stage 'my.loose' breaks the contract:\n  Loose must forbid"):
        check_stage(StageSpec("my.loose", good, Loose))


class NeedsNarmax:
    @hookimpl
    def pipe_register_stages(self, register):
        register(StageSpec("needy.stage", good, Good, requires=("narmax",)))


def test_a_missing_required_plugin_is_reported_at_registration():
    pm = PluginManager(load_defaults=False, load_entry_points=False)
    pm.register(NeedsNarmax(), name="needy")
    with pytest.raises(PluginLoadError, match="stage type 'needy.stage' \\(plugin needy\\) requires the "
                                              "plugin\\(s\\) narmax \\(stage types narmax.\\*\\)"):
        _ = pm.stages
    pm.register_module("plugins.narmax.plugin")
    assert "needy.stage" in pm.stages


class Limits(Params):
    v_max: float = Field(0.5, description="Top speed.")


class Nested(Params):
    limits: Limits = Field(default_factory=Limits, description="Speed limits.")
    extra: list[Limits] = Field(default_factory=list, description="More limits.")


def nested(inputs, params, ctx):
    """Uses nested parameters."""


def test_pipe_stages_describes_nested_models_with_json_defaults():
    import json

    from pipeline.docs import describe_stage, flatten_params, stages_markdown

    spec = StageSpec("my.nested", nested, Nested)
    params = describe_stage(spec)["params"]
    assert params[0]["default"] == {"v_max": 0.5}
    assert params[0]["fields"] == [{"name": "v_max", "type": "float", "required": False, "default": 0.5,
                                    "description": "Top speed."}]
    assert params[1]["fields"][0]["name"] == "v_max"  # list[Limits]: the element's fields
    assert [p["name"] for p in flatten_params(params)] == ["limits", "limits.v_max", "extra", "extra.v_max"]
    assert "| `limits.v_max` | float | `0.5` | Top speed. |" in stages_markdown([spec])
    json.dumps(params)
