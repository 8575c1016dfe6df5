"""Config loading refuses unknown tags with a position and oversized files before parsing them (issue 26)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline import cli
from pipeline.config import load_pipeline
from pipeline.errors import ConfigError
from pipeline.yamlpos import MAX_BYTES, MAX_VALUES, load_yaml, read_config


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


# -- reading the file (issue 29 weak 10) -------------------------------------------------------------
def test_a_config_that_is_not_a_regular_file_is_refused_without_reading(tmp_path, pm):
    fifo = tmp_path / "p.fifo"
    os.mkfifo(fifo)  # no writer: opening it to read would wait forever
    for path, kind in ((fifo, "a FIFO (named pipe)"), (Path("/dev/zero"), "a character device"),
                       (tmp_path, "a folder")):
        with pytest.raises(ConfigError, match=f"{re.escape(str(path))}: the pipeline file must be a regular file, "
                                              f"got {re.escape(kind)}"):
            load_pipeline(path, pm)
    result = CliRunner().invoke(cli.app, ["run", "/dev/zero"])
    assert result.exit_code == 2 and "must be a regular file, got a character device" in result.output


def test_the_size_limit_is_checked_while_reading(tmp_path, monkeypatch):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"# " + b"x" * (3 << 20) + b"\nname: t\n")
    reads = []
    real = os.read
    monkeypatch.setattr(os, "read", lambda fd, n: reads.append(n) or real(fd, n))
    with pytest.raises(ConfigError, match=r"big\.yaml: the file has more than 2 MB; a pipeline config may have at most 2 MB"):
        read_config(path, limit=2 << 20)
    assert sum(reads) <= (2 << 20) + (1 << 20)  # stopped one chunk past the limit, not at the end
    assert read_config(path, limit=4 << 20).endswith(b"name: t\n")


def test_a_symlink_to_a_regular_config_is_read(tmp_path):
    (tmp_path / "real.yaml").write_text("name: t\n")
    (tmp_path / "link.yaml").symlink_to(tmp_path / "real.yaml")
    assert read_config(tmp_path / "link.yaml") == b"name: t\n"
