"""narmax.ope's parameters: a union by strategy, each method accepting only its own; the flat keys deprecated."""

from __future__ import annotations

import pytest

import pipeline
from pipeline import ConfigError, SimpleContext
from plugins.narmax.stages import OpeParams
from plugins.narmax.types import (
    FreeRunSearch,
    HeldOut,
    HeldOutPaired,
    NoiseModel,
    NoiseSettings,
    OneStep,
    Structure,
)


def config(tmp_path, ope: str):
    path = tmp_path / "c.yaml"
    path.write_text(
        "name: t\nstages:\n"
        "  - id: data\n    uses: ingest.csv\n    with: {path: d.csv}\n"
        "  - id: terms\n    uses: narmax.regressors\n    inputs: [data]\n    with: {inputs: [u], output: y}\n"
        f"  - id: model\n    uses: narmax.ope\n    inputs: [terms]\n    with: {ope}\n"
    )
    return path


def test_a_parameter_of_another_method_is_an_error_naming_the_method(tmp_path):
    with pytest.raises(ConfigError, match=r"'selection.folds': 'one_step' does not take it"):
        pipeline.load(config(tmp_path, "{selection: {method: one_step, folds: 5}}"))
    with pytest.raises(ConfigError, match=r"'selection.holdout': 'free_run' does not take it"):
        pipeline.load(config(tmp_path, "{selection: {method: free_run, holdout: blocks}}"))
    pipeline.load(config(tmp_path, "{selection: {method: held_out, folds: 5, holdout: blocks}}"))


@pytest.mark.parametrize(("flat", "nested", "strategy"), [
    ({"selection": "held_out", "holdout_folds": 5, "generators": ["one_step"]},
     {"selection": {"method": "held_out", "folds": 5, "generators": ["one_step"]}},
     HeldOut(folds=5, generators=("one_step",))),
    ({"selection": "free_run", "folds": 2, "refine": True, "search_start": "first_term"},
     {"selection": {"method": "free_run", "folds": 2, "refine": True, "start": "first_term"}},
     FreeRunSearch(folds=2, refine=True, start="first_term")),
    ({"selection": "one_step", "noise_lags": 2, "noise_degree": 2},
     {"selection": {"method": "one_step"}, "noise": {"lags": 2, "degree": 2}}, NoiseModel(NoiseSettings(2, 2))),
    ({"noise_lags": 2}, {"noise": {"lags": 2}}, HeldOutPaired(noise=NoiseSettings(2))),  # the default since issue 33
    ({"paired_folds": 4, "repeats": 2, "paired_threshold": 2.0, "paired_refine": 0},
     {"selection": {"method": "held_out_paired", "folds": 4, "repeats": 2, "threshold": 2.0, "refine": 0}},
     HeldOutPaired(folds=4, repeats=2, threshold=2.0, refine=0)),
    ({"selection": "held_out", "noise_tol": 1e-3}, {"selection": {"method": "held_out",
                                                                  "generator_noise": {"lags": 2, "tol": 1e-3}}},
     HeldOut(generator_noise=NoiseSettings(2, 1, 1e-3))),
])
def test_the_flat_spelling_is_the_nested_one_with_a_deprecation_note(flat, nested, strategy):
    with pytest.warns(DeprecationWarning, match="deprecated"):
        old = OpeParams(**flat)
    new = OpeParams(**nested)
    assert old.model_dump(mode="json") == new.model_dump(mode="json")  # the same canonical params: the same cache key
    assert old.strategy() == new.strategy() == strategy
    assert old._deprecated and "write selection: " in old._deprecated[0] and not new._deprecated


def test_a_flat_key_only_another_method_read_is_dropped_and_the_note_says_so():
    with pytest.warns(DeprecationWarning):
        p = OpeParams(selection="one_step", folds=1)  # ignored by one_step before: still accepted
    assert p.strategy() == OneStep() and "not read by selection 'one_step'" in p._deprecated[0]
    with pytest.warns(DeprecationWarning):
        p = OpeParams(folds=1)  # nor read by the default since issue 33
    assert p.strategy() == HeldOutPaired() and "not read by selection 'held_out_paired'" in p._deprecated[0]


def test_the_default_is_held_out_paired_and_the_paired_keys_belong_to_it_only(tmp_path):
    assert OpeParams().strategy() == HeldOutPaired()
    assert OpeParams(selection="structure").strategy() == Structure()
    with pytest.raises(ValueError, match="only apply to selection held_out_paired"):
        OpeParams(selection="held_out", paired_folds=4)
    with pytest.raises(ConfigError, match=r"'selection.repeats': 'one_step' does not take it"):
        pipeline.load(config(tmp_path, "{selection: {method: one_step, repeats: 2}}"))


def test_the_stage_warns_with_the_new_spelling(tmp_path):
    from plugins.narmax.stages import narmax_ope
    from tests.plugins.narmax.selection.test_held_out import narx, regressors

    ctx = SimpleContext()
    with pytest.warns(DeprecationWarning):
        params = OpeParams(selection="free_run", min_improvement=0.02)
    narmax_ope({"regressors": regressors(narx(300, 0))}, params, ctx)
    assert any("write selection: {method: free_run, min_improvement: 0.02}" in w for w in ctx.warnings)


def test_a_bare_method_name_is_that_method_without_a_warning():
    assert OpeParams(selection="held_out").strategy() == HeldOut()
    assert not OpeParams(selection="held_out")._deprecated
