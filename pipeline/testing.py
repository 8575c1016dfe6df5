"""The stage contract, for plugin authors' test suites (and the built-ins').

::

    from pipeline.testing import check_stage
    from my_plugin import SPEC  # or: PluginManager().stages["my.smooth"]

    def test_contract():
        check_stage(SPEC)

``check_stage`` raises ``AssertionError`` listing every broken rule: the
shape ``StageSpec`` checks when built, plus what needs an actual run to see
(the function pickles to a worker process and back to itself; parameters
forbid unknown keys, are frozen, document every field, and their default
instance survives the JSON round trip the cache key is built from; ``pipe
stages`` can describe it as JSON).
"""

from __future__ import annotations

import json
import pickle

from pydantic import ValidationError

from pipeline.stage import Params, StageSpec, spec_problems


def stage_problems(spec: StageSpec) -> list[str]:
    """Every contract rule ``spec`` breaks (empty when it keeps them all)."""
    if not isinstance(spec, StageSpec):
        return [f"not a StageSpec: {spec!r}"]
    problems = spec_problems(spec)
    if not spec.summary:
        problems.append("no doc line for 'pipe stages'")
    try:
        if pickle.loads(pickle.dumps(spec.func)) is not spec.func:
            problems.append("the function does not unpickle to itself (is it shadowed in its module?)")
    except Exception as exc:  # noqa: BLE001 - any pickling failure is the finding
        problems.append(f"the function cannot be pickled for worker processes: {type(exc).__name__}: {exc}")
    if isinstance(spec.params, type) and issubclass(spec.params, Params):
        problems += _params_problems(spec.params)
    try:
        from pipeline.docs import describe_stage

        json.dumps(describe_stage(spec))
    except Exception as exc:  # noqa: BLE001
        problems.append(f"'pipe stages --json' cannot describe it: {type(exc).__name__}: {exc}")
    return problems


def _params_problems(params: type[Params]) -> list[str]:
    problems = []
    config = params.model_config
    if config.get("extra") != "forbid":
        problems.append(f"{params.__name__} must forbid unknown keys (extra='forbid'; subclass pipeline.Params)")
    if not config.get("frozen"):
        problems.append(f"{params.__name__} must be frozen (its JSON is part of the cache key)")
    for name, field in params.model_fields.items():
        if not field.description:
            problems.append(f"parameter {name!r} has no description (Field(description=...))")
    try:
        default = params()
    except ValidationError:
        return problems  # required parameters: no default instance to round-trip
    dumped = default.model_dump(mode="json")
    try:
        again = params.model_validate(json.loads(json.dumps(dumped)))
    except (ValidationError, TypeError, ValueError) as exc:
        problems.append(f"{params.__name__}'s defaults do not survive a JSON round trip: {exc}")
        return problems
    if again.model_dump(mode="json") != dumped:
        problems.append(f"{params.__name__}'s defaults change in a JSON round trip (the cache key would move)")
    return problems


def check_stage(spec: StageSpec) -> None:
    """Assert that ``spec`` keeps the stage contract; the message lists every broken rule."""
    problems = stage_problems(spec)
    name = getattr(spec, "name", spec)
    assert not problems, f"stage {name!r} breaks the contract:\n  " + "\n  ".join(problems)
