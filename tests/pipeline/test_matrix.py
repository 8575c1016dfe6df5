"""matrix: sweeps expand a stage and what depends on it; many inputs take every variant."""

from __future__ import annotations

import pytest

import pipeline
from pipeline.config import load_pipeline
from pipeline.errors import ConfigError
from pipeline.matrix import format_value, split_ref, variant_id
from pipeline.runner import Runner

SWEEP = """
name: sweep
stages:
  - id: nums
    uses: toy.numbers
    matrix: {n: [2, 3]}
  - id: scaled
    uses: toy.scale
    inputs: [nums]
    matrix: {factor: [1, 10]}
  - id: again
    uses: toy.scale
    inputs: [scaled]
  - id: sum
    uses: toy.total
    inputs: ["again[*]"]
"""


def test_expansion_ids_bindings_and_params(pm, write_config):
    p = load_pipeline(write_config(SWEEP), pm)
    assert p.order[:2] == ["nums[n=2]", "nums[n=3]"]
    assert p.variants["scaled"] == ["scaled[n=2,factor=1]", "scaled[n=2,factor=10]",
                                    "scaled[n=3,factor=1]", "scaled[n=3,factor=10]"]
    again = p.stages["again[n=3,factor=10]"]
    assert str(again.inputs["data"]) == "scaled[n=3,factor=10].out"
    assert again.variant == {"n": 3, "factor": 10} and again.base == "again"
    assert p.stages["scaled[n=3,factor=10]"].params.factor == 10.0
    assert p.stages["nums[n=3]"].params.n == 3
    total = p.stages["sum"]  # a many input bound to again[*] is not expanded: it takes all four
    assert [r.stage for r in total.inputs["parts"]] == p.variants["again"]


def test_a_many_input_expands_unless_it_gathers(pm, write_config):
    p = load_pipeline(write_config(SWEEP.replace('["again[*]"]', "[again, nums]")), pm)
    assert p.variants["sum"] == ["sum[n=2,factor=1]", "sum[n=2,factor=10]", "sum[n=3,factor=1]", "sum[n=3,factor=10]"]
    assert [r.stage for r in p.stages["sum[n=3,factor=1]"].inputs["parts"]] == ["again[n=3,factor=1]", "nums[n=3]"]
    with pytest.raises(ConfigError, match="input 'data' takes one stage: only a many input can gather"):
        load_pipeline(write_config(SWEEP.replace("inputs: [scaled]", 'inputs: ["scaled[*]"]')), pm)


def test_variants_run_cache_separately_and_carry_their_values(pm, write_config):
    run = pipeline.run(write_config(SWEEP), pm=pm)
    assert run.table("sum")["total"][0] == pytest.approx(2 * (1 + 10) * (0 + 1) + 2 * (1 + 10) * (0 + 1 + 2))
    assert run.table("nums[n=3]").height == 3
    again = pipeline.run(write_config(SWEEP.replace("[1, 10]", "[1, 20]")), pm=pm)
    status = {s["id"]: s["status"] for s in again.summary["stages"]}
    assert status["nums[n=2]"] == "hit" and status["scaled[n=2,factor=1]"] == "hit"
    assert status["scaled[n=2,factor=20]"] == "run" and status["sum"] == "run"
    with pytest.raises(ConfigError, match="swept by a matrix; name one variant: nums"):
        run.table("nums")
    assert {k: v.height for k, v in run.tables("nums").items()} == {"nums[n=2]": 2, "nums[n=3]": 3}
    assert list(run.tables("sum.out")) == ["sum"]
    assert run.summary["stages"][2]["variant"] == {"n": 2, "factor": 1}


def test_a_stage_reached_twice_from_one_sweep_is_matched_not_crossed(pm, write_config):
    text = """
name: diamond
stages:
  - {id: nums, uses: toy.numbers, matrix: {n: [2, 3, 4]}}
  - {id: a, uses: toy.scale, inputs: [nums]}
  - {id: b, uses: toy.scale, inputs: [nums], with: {factor: 3}}
  - {id: both, uses: toy.total, inputs: {parts: [a, b]}}
  - {id: all, uses: toy.total, inputs: {parts: ["a[*]", "b[*]"]}}
  - {id: pair, uses: toy.fail, inputs: [a]}
"""
    p = load_pipeline(write_config(text), pm)
    assert [str(r) for r in p.stages["both[n=3]"].inputs["parts"]] == ["a[n=3].out", "b[n=3].out"]
    assert len(p.stages["all"].inputs["parts"]) == 6  # gathered: one stage over the six tables
    assert p.variants["pair"] == ["pair[n=2]", "pair[n=3]", "pair[n=4]"]


def test_stages_seen_by_a_downstream_many_input_get_table_variant(pm, write_config):
    seen = []

    class Spy:
        @pipeline.hookimpl
        def pipe_register_stages(self, register):
            register(pipeline.StageSpec("spy.variants", _spy, inputs=(pipeline.Input("parts", many=True, gather=True),),
                                        doc="Records the variants it sees."))

    pm.register(Spy(), name="spy")
    _SEEN.clear()
    path = write_config("""
name: spy
stages:
  - {id: nums, uses: toy.numbers, matrix: {n: [2, 3], start: [0.5]}}
  - {id: look, uses: spy.variants, inputs: [nums]}
""")
    pipeline.run(path, pm=pm)
    seen = list(_SEEN)
    assert seen == [({"n": 2, "start": 0.5}, "nums[n=2,start=0.5].out"), ({"n": 3, "start": 0.5},
                                                                           "nums[n=3,start=0.5].out")]


_SEEN: list = []


def _spy(inputs, params, ctx):
    import polars as pl

    _SEEN.extend((dict(t.variant), t.source) for t in inputs["parts"])
    return pl.DataFrame({"n": [len(inputs["parts"])]})


@pytest.mark.parametrize(("matrix", "message", "line", "column"), [
    ("{n: 3}", "matrix 'n' must be a non-empty list of values, got an integer", 5, 17),
    ("[2, 3]", "'matrix' must be a mapping of parameters to lists of values, got a list", 5, 13),
    ("{m: [1]}", "unknown parameter 'm'", 5, 14),
    ("{n: [1, 0]}", "parameter 'n': Input should be greater than or equal to 1; got an integer 0", 5, 21),
    ("{start: [1], n: [2]}", "parameter 'n' is set in both 'with' and 'matrix'", 5, 26),
])
def test_matrix_problems_are_located(pm, write_config, matrix, message, line, column):
    path = write_config(f"""
name: bad
stages:
  - id: nums
    matrix: {matrix}
    uses: toy.numbers
    with: {{n: 2}}
""".replace("    with: {n: 2}\n", "    with: {n: 2}\n" if "start" in matrix else ""))
    with pytest.raises(ConfigError) as info:
        load_pipeline(path, pm)
    problem = info.value.problems[0]
    assert message in problem.message
    assert (problem.line, problem.column) == (line, column)
    assert len(info.value.problems) == 1  # one per problem, not one per combination


def test_until_and_force_take_a_swept_stage(pm, write_config):
    path = write_config(SWEEP)
    p = load_pipeline(path, pm)
    assert [s.stage_id for s in Runner(p, pm, until="scaled").plan()] == p.order[:6]
    forced = {s.stage_id: s.action for s in Runner(p, pm, force=["scaled"]).plan()}
    assert forced["nums[n=2]"] == "run"  # nothing cached yet; now check propagation on a warm cache
    Runner(p, pm).run()
    forced = {s.stage_id for s in Runner(p, pm, force=["scaled"]).plan() if s.action == "run"}
    assert forced == set(p.order[2:])
    with pytest.raises(ConfigError, match="unknown stage 'scaledd' \\(did you mean 'scaled'\\?\\)"):
        Runner(p, pm, until="scaledd")


def test_ids_and_refs():
    assert variant_id("m", {"m": (("degree", 2), ("criterion", "aic"))}) == "m[degree=2,criterion=aic]"
    assert variant_id("v", {"a": (("k", 1),), "b": (("k", 2),)}) == "v[a.k=1,b.k=2]"
    assert format_value([1, 2]) == "_1_2_" and format_value(True) == "true" and format_value("a/b") == "a_b"
    assert split_ref("m[x=0.5].path") == ("m[x=0.5]", "path")
    assert split_ref("m[x=0.5]") == ("m[x=0.5]", "")
    assert split_ref("m.path") == ("m", "path")
