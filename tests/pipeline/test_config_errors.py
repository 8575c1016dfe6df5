"""Every kind of configuration problem is reported at once, with file:line:column and the stage."""

from __future__ import annotations

import pytest

from pipeline.config import load_pipeline
from pipeline.errors import ConfigError


def problems(pm, path) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_pipeline(path, pm)
    return [str(p) for p in info.value.problems]


def test_unknown_stage_type_with_did_you_mean(pm, write_config):
    path = write_config("name: x\nstages:\n  - id: a\n    uses: toy.numbrs\n")
    (msg,) = problems(pm, path)
    assert msg.startswith(f"{path}:4:11: [stage 'a'] unknown stage type 'toy.numbrs'")
    assert "did you mean 'toy.numbers'?" in msg


def test_misspelled_parameter_and_wrong_type_reported_together(pm, write_config):
    path = write_config("name: x\nstages:\n  - id: a\n    uses: toy.numbers\n    with:\n      nn: 3\n"
                        "  - id: b\n    uses: toy.numbers\n    with: {n: many}\n"
                        "  - id: c\n    uses: toy.numbers\n    with: {n: 0}\n")
    msgs = problems(pm, path)
    assert len(msgs) == 3
    assert msgs[0].startswith(f"{path}:6:7: [stage 'a'] unknown parameter 'nn' (did you mean 'n'?)")
    assert msgs[1].startswith(f"{path}:9:15: [stage 'b'] parameter 'n':") and "'many'" in msgs[1]
    assert msgs[2].startswith(f"{path}:12:15: [stage 'c'] parameter 'n': Input should be greater than or equal to 1")


def test_missing_unknown_and_cyclic_inputs(pm, write_config):
    path = write_config("""name: x
stages:
  - id: a
    uses: toy.scale
  - id: b
    uses: toy.scale
    inputs: [nmus]
  - id: c
    uses: toy.scale
    inputs: [d]
  - id: d
    uses: toy.scale
    inputs: [c]
  - id: e
    uses: toy.scale
    inputs: {dta: c}
""")
    msgs = problems(pm, path)
    assert any(m.startswith(f"{path}:3:5: [stage 'a'] missing input 'data'") for m in msgs), msgs
    assert any(m.startswith(f"{path}:7:14: [stage 'b'] input 'data' refers to unknown stage 'nmus'") for m in msgs)
    assert any("unknown input 'dta' (did you mean 'data'?)" in m and ":16:14:" in m for m in msgs), msgs
    assert any("inputs form a cycle" in m for m in msgs), msgs


def test_unknown_output_and_duplicate_id(pm, write_config):
    path = write_config("""name: x
stages:
  - {id: a, uses: toy.numbers}
  - {id: a, uses: toy.numbers}
  - {id: b, uses: toy.scale, inputs: [a.rows]}
""")
    msgs = problems(pm, path)
    assert any("duplicate stage id 'a'" in m and ":4:" in m for m in msgs)
    assert any("has no output 'rows'" in m for m in msgs)


def test_yaml_syntax_and_non_utf8(pm, write_config, tmp_path):
    path = write_config("name: x\nstages:\n  - id: a\n    uses: [toy.numbers\n")
    (msg,) = problems(pm, path)
    assert "invalid YAML" in msg and msg.startswith(f"{path}:")
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"name: x\nstages: \xff\n")
    (msg,) = problems(pm, bad)
    assert msg.startswith(f"{bad}:2:9:") and "not valid UTF-8" in msg


def test_top_level_mistakes(pm, write_config):
    path = write_config("nmae: x\nstage: []\n")
    msgs = problems(pm, path)
    assert any("unknown top-level key 'nmae' (did you mean 'name'?)" in m and ":1:1:" in m for m in msgs)
    assert any("unknown top-level key 'stage' (did you mean 'stages'?)" in m for m in msgs)
    assert any("'stages' is required" in m for m in msgs)
    assert problems(pm, write_config("- just\n- a list\n"))[0].endswith("got a list")


def test_plugin_that_fails_to_import(pm, write_config, tmp_path):
    (tmp_path / "broken_plugin.py").write_text("import no_such_module_here\n")
    path = write_config("name: x\nplugins:\n  - broken_plugin.py\n  - no.such.module\nstages:\n  - {id: a, uses: toy.numbers}\n")
    msgs = problems(pm, path)
    assert msgs[0].startswith(f"{path}:3:5:") and "failed to import" in msgs[0] and "no_such_module_here" in msgs[0]
    assert msgs[1].startswith(f"{path}:4:5:") and "no.such.module" in msgs[1]


def test_variables_are_substituted_with_their_type(pm, write_config):
    path = write_config("name: x\nvars: {rows: 3, first: 1.5}\nstages:\n"
                        "  - {id: a, uses: toy.numbers, with: {n: '${rows}', start: '${first}'}}\n"
                        "  - {id: b, uses: toy.numbers, with: {n: '${missing}'}}\n")
    msgs = problems(pm, path)
    assert len(msgs) == 1 and "undefined variable ${missing}" in msgs[0] and "[stage 'b']" in msgs[0]
    path.write_text(path.read_text().replace("  - {id: b, uses: toy.numbers, with: {n: '${missing}'}}\n", ""))
    pipeline = load_pipeline(path, pm)
    assert pipeline.stages["a"].params.n == 3 and pipeline.stages["a"].params.start == 1.5


def test_bad_reference_inside_a_list_of_a_named_input_points_at_the_item(pm, write_config):
    path = write_config("name: x\nstages:\n  - {id: a, uses: toy.numbers}\n"
                        "  - id: s\n    uses: toy.total\n    inputs: {parts: [a, nope]}\n")
    (msg,) = problems(pm, path)
    assert msg.startswith(f"{path}:6:25: [stage 's'] input 'parts' refers to unknown stage 'nope'"), msg


def test_bad_input_reference_is_reported_with_the_stage_s_other_problems(pm, write_config):
    """Issue 22: ``inputs: [step]`` naming no stage was reported only once the stage's parameters (or its
    type) were fixed. Every problem comes at once, in file order, each at its place."""
    path = write_config("""name: x
stages:
  - id: a
    uses: toy.numbers
  - id: b
    uses: toy.scale
    inputs: [step]
    with: {factr: 2}
  - id: c
    uses: toy.scal
    inputs: [stpe, a]
  - id: d
    uses: toy.scale
    inputs: {data: [a], dta: a}
    with: {factor: many}
""")
    msgs = problems(pm, path)
    assert msgs == [
        f"{path}:8:12: [stage 'b'] unknown parameter 'factr' (did you mean 'factor'?); toy.scale takes: factor",
        f"{path}:10:11: [stage 'c'] unknown stage type 'toy.scal' (did you mean 'toy.scale'?); "
        "'pipe stages' lists the registered types",
        f"{path}:15:20: [stage 'd'] parameter 'factor': Input should be a valid number, unable to parse string "
        "as a number; got a string 'many'",
        f"{path}:7:14: [stage 'b'] input 'data' refers to unknown stage 'step'",
        f"{path}:11:14: [stage 'c'] input refers to unknown stage 'stpe'",
        f"{path}:14:25: [stage 'd'] unknown input 'dta' (did you mean 'data'?); toy.scale takes: data",
    ]


def test_a_long_bad_value_is_cut_in_the_message(pm, write_config):
    """Issue 26: a positioned error used to echo a 10,000-character payload whole."""
    payload = "x" * 10_000
    path = write_config(f"name: x\nstages:\n  - id: a\n    uses: toy.numbers\n    with: {{n: {payload}}}\n")
    (msg,) = problems(pm, path)
    assert msg.startswith(f"{path}:5:15: [stage 'a'] parameter 'n':")
    assert "(10,002 characters)" in msg and len(msg) < 1000


def test_a_stage_id_too_long_for_a_folder_name_is_a_config_error(pm, write_config):
    """Issue 29, weak 7: a 300-character id passed, then every run ended in OSError after computing."""
    sid = "a" * 300
    path = write_config(f"name: x\nstages:\n  - id: {sid}\n    uses: toy.files\n")
    (msg,) = problems(pm, path)
    assert msg.startswith(f"{path}:3:9: [stage 'aaaa") and "'id' has 300 characters, at most 100" in msg
    assert len(msg) < 400


def test_a_variant_id_too_long_for_a_folder_name_is_a_config_error(pm, write_config):
    values = ", ".join(str(10**220 + i) for i in range(2))  # each id is nums[n=<221 digits>]
    path = write_config(f"name: x\nstages:\n  - id: nums\n    uses: toy.numbers\n    matrix: {{n: [{values}]}}\n")
    msgs = problems(pm, path)
    assert msgs and all(m.startswith(f"{path}:3:5: [stage 'nums'] stage id 'nums[") for m in msgs), msgs
    assert "at most 200: it names the stage's folder" in msgs[0]


@pytest.mark.parametrize("name", ["../../x", "/tmp/elsewhere", "..", "a/b", "x" * 101])
def test_a_name_that_is_not_one_folder_name_is_a_config_error(pm, write_config, name):
    """Issue 29, weak 8: ``name: ../../x`` sent the default output folder outside datasets/runs."""
    path = write_config(f"name: '{name}'\nstages:\n  - {{id: a, uses: toy.numbers}}\n")
    (msg,) = problems(pm, path)
    assert msg.startswith(f"{path}:1:7: 'name' ") and "datasets/runs/<name>" in msg, msg
