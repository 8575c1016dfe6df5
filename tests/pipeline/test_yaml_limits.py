"""Config loading refuses unknown tags with a position and oversized files before parsing them (issue 26)."""

from __future__ import annotations

import pytest

from pipeline.config import load_pipeline
from pipeline.errors import ConfigError
from pipeline.yamlpos import MAX_BYTES, MAX_VALUES, load_yaml


@pytest.mark.parametrize(("value", "tag"), [
    ("!!python/object/new:os.system [echo hi]", "!!python/object/new:os.system"),
    ("!!python/object/apply:os.system {args: [x]}", "!!python/object/apply:os.system"),
    ("!!python/name:os.system ''", "!!python/name:os.system"),
    ("!custom 3", "!custom"),
])
def test_an_unknown_tag_in_with_is_refused_with_its_position(pm, write_config, value, tag):
    path = write_config(f"name: t\nstages:\n  - id: nums\n    uses: toy.numbers\n    with:\n      n: {value}\n")
    with pytest.raises(ConfigError) as info:
        load_pipeline(path, pm)
    assert f"{path}:6:10: unknown YAML tag {tag!r}" in str(info.value)


def test_the_tags_of_plain_yaml_still_load():
    text = "a: !!str 4\nb: !!int '5'\nc: 2001-01-02\n<<: {d: 1}\ne: !!float 1\n"
    value, _, _ = load_yaml(text, "c.yaml")
    assert value["a"] == "4" and value["b"] == 5 and value["d"] == 1 and value["e"] == 1.0


def test_an_oversized_file_is_refused_before_parsing():
    data = b"# " + b"x" * MAX_BYTES + b"\nname: t\n"  # a comment: parsing would accept it
    with pytest.raises(ConfigError, match=r"big\.yaml: the file has 10\.0 MB; a pipeline config may have at most 10 MB"):
        load_yaml(data, "big.yaml")


@pytest.mark.slow
def test_a_file_of_too_many_keys_is_refused_where_the_limit_is_passed():
    text = "".join(f"k{i}: 0\n" for i in range(MAX_VALUES // 2 + 10))  # two values a line
    assert len(text) < MAX_BYTES
    with pytest.raises(ConfigError) as info:
        load_yaml(text, "many.yaml")
    # the document's mapping is value 1, line n holds values 2n and 2n+1: the value of line 50000 is one too many
    assert f"many.yaml:{MAX_VALUES // 2}:9:" in str(info.value) and f"more than {MAX_VALUES} values" in str(info.value)
