"""Variant ids are injective: two different values never share an id (issue 29 broken 4)."""

from __future__ import annotations

import polars as pl
import pytest
from pydantic import Field

import pipeline
from pipeline import matrix
from pipeline.config import load_pipeline
from pipeline.errors import ConfigError
from pipeline.matrix import value_texts


def test_texts_of_values_that_read_alike_differ_and_plain_values_stay_plain():
    functions = value_texts([{"g": "u^2"}, {"g": "u*2"}])
    assert len(set(functions.values())) == 2 and all(t.startswith("__g___u_2__-") for t in functions.values())
    paths = value_texts(["./a.csv", "._a.csv"])
    assert sorted(paths.values())[0].startswith("._a.csv-") and len(set(paths.values())) == 2
    assert all(len(t) == len("._a.csv-") + 8 for t in paths.values())  # both hashed: the readable part collides
    ones = value_texts([1, "1", 1.0])
    assert ones[matrix.canonical(1.0)] == "1.0" and len(set(ones.values())) == 3  # 1.0 reads apart from 1 and "1"
    mixed = value_texts([1, "1", True, "true", None, "null"])
    assert len(set(mixed.values())) == 6 and all("-" in t for t in mixed.values())
    assert list(value_texts([2, 3, "aic", 0.5]).values()) == ["2", "3", "aic", "0.5"]  # lossless: as written
    # a lossy value carries its hash even alone, so its id does not change when a value is added
    assert value_texts(["a/b"]) == {k: v for k, v in value_texts(["a/b", "x"]).items() if v.startswith("a_b")}


def test_values_the_parameter_type_makes_equal_are_one_variant_listed_twice(pm, write_config):
    path = write_config("""
name: twice
stages:
  - id: nums
    uses: toy.numbers
    matrix: {n: [1, "1", 3]}
""")
    with pytest.raises(ConfigError) as info:
        load_pipeline(path, pm)
    (problem,) = info.value.problems
    assert "matrix 'n' lists one value twice: 1 (item 1) and '1' (item 2) are the same parameter value" in problem.message
    assert (problem.line, problem.column) == (6, 21)  # at the second value


class EitherParams(pipeline.Params):
    seed: int | str = Field(0, description="An integer or a name.")


def _either(inputs, params: EitherParams, ctx):
    return pl.DataFrame({"seed": [repr(params.seed)]})


class Either:
    @pipeline.hookimpl
    def pipe_register_stages(self, register):
        register(pipeline.StageSpec("either.seed", _either, params=EitherParams, doc="Echoes its seed's Python repr."))


def test_one_and_the_string_one_stay_two_variants_where_the_type_keeps_them_apart(pm, write_config):
    pm.register(Either(), name="either")
    path = write_config("""
name: either
stages:
  - {id: s, uses: either.seed, matrix: {seed: [1, "1"]}}
  - {id: all, uses: toy.total, inputs: {parts: ["s[*]"]}}
""")
    p = load_pipeline(path, pm)
    ids = p.variants["s"]
    assert len(set(ids)) == 2 and all(i.startswith("s[seed=1-") for i in ids)
    run = pipeline.run(path, pm=pm, until="s")
    assert sorted(run.table(i)["seed"][0] for i in ids) == ["'1'", "1"]


def test_an_id_that_still_collides_is_a_config_error_with_the_place(pm, write_config, monkeypatch):
    monkeypatch.setattr(matrix, "HASH_DIGITS", 0)  # no hash to tell the two apart
    path = write_config("""
name: clash
stages:
  - id: nums
    uses: toy.numbers
    matrix: {n: [2]}
  - id: scaled
    uses: toy.scale
    inputs: [nums]
    matrix: {factor: [0.5, "0.5x", 0.5e0]}
""".replace('"0.5x", ', ""))
    # 0.5 and 0.5e0 are one value (YAML reads both as 0.5): refused as listed twice, not as a clash
    with pytest.raises(ConfigError, match="lists one value twice"):
        load_pipeline(path, pm)
    path = write_config("""
name: clash
stages:
  - id: nums
    uses: toy.fail
    matrix: {kind: ["a/b", "a_b", "a:b"]}
""")
    with pytest.raises(ConfigError) as info:
        load_pipeline(path, pm)
    messages = [(p.message, p.line, p.column, p.stage) for p in info.value.problems]
    assert messages[0][0].startswith("two variants share the id 'nums[kind=a_b-]'")
    assert messages[0][1:] == (6, 13, "nums")
