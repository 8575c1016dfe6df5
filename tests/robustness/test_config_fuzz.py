"""Property-based fuzzing of the config loader: every mutation of a valid pipeline file is either
still a valid pipeline or a ``ConfigError`` whose every problem carries ``file:line:column``, and
through the CLI exit code 2 with a one-line ``Error:`` and no traceback; never another exception.

The valid file is a real pipeline of built-in stages (simulate -> ingest -> door features ->
regressors -> ope). Mutations work on its parsed tree (deleted keys, wrong types, unknown stages,
bad references, cycles, unknown keys, deep nesting, huge numbers, undefined variables, duplicate
ids, unimportable plugins) and on its bytes (truncation, byte flips, inserted binary, non-UTF-8
sequences, control characters, random files). Mutations that must be invalid are asserted to fail;
for the others validity is not predicted, only the shape of the outcome.
"""

from __future__ import annotations

import copy
import re
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import example, given
from hypothesis import strategies as st
from typer.testing import CliRunner

from pipeline import cli
from pipeline.config import STAGE_KEYS, TOP_KEYS, Pipeline, load_pipeline
from pipeline.errors import ConfigError
from pipeline.yamlpos import MAX_DEPTH
from tests.robustness.helpers import builtin_pm, fuzz_settings, has_stages

pytestmark = pytest.mark.skipif(
    not has_stages("scitos.simulate", "ingest.mcap", "door.features", "narmax.regressors", "narmax.ope"),
    reason="the built-in stages of the base pipeline are not all registered yet",
)

BASE: dict[str, Any] = {
    "name": "fuzz",
    "vars": {"seed": 3, "n": 2},
    "stages": [
        {"id": "runs", "uses": "scitos.simulate", "with": {"episodes": "${n}", "seed": "${seed}", "plot": False}},
        {"id": "scans", "uses": "ingest.mcap", "inputs": {"files": "runs.logs"}, "with": {"on_error": "skip"}},
        {"id": "feats", "uses": "door.features", "inputs": ["scans"], "with": {"drop_ranges": True}},
        {"id": "reg", "uses": "narmax.regressors", "inputs": ["feats"],
         "with": {"inputs": ["d", "alpha", "beta"], "output": ["v", "omega"], "degree": 2, "input_lags": 1}},
        {"id": "ope", "uses": "narmax.ope", "inputs": ["reg"], "with": {"criterion": "n_terms", "n_terms": 3}},
    ],
}
STAGE_IDS = [s["id"] for s in BASE["stages"]]
RAW = "RAW_NUMBER_PLACEHOLDER"  # spliced into the YAML text as is (numbers PyYAML cannot dump)

COUNT = {"tree": 0, "bytes": 0}  # examples run, for the README's numbers (not printed)


def dump(tree: Any) -> str:
    return yaml.safe_dump(tree, sort_keys=False, allow_unicode=True, width=10_000)


def paths_of(tree: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key or index path inside the tree (not the root)."""
    out: list[tuple] = []
    items = tree.items() if isinstance(tree, dict) else enumerate(tree) if isinstance(tree, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += paths_of(v, prefix + (k,))
    return out


def get(tree: Any, path: tuple) -> Any:
    for p in path:
        tree = tree[p]
    return tree


def set_(tree: Any, path: tuple, value: Any) -> None:
    get(tree, path[:-1])[path[-1]] = value


def must_fail_when_deleted(path: tuple) -> bool:
    if path in {("name",), ("stages",), ("vars",), ("vars", "seed"), ("vars", "n")}:
        return True
    if len(path) == 2 and path[0] == "stages":  # a whole stage: every one but the last is referenced
        return path[1] < len(STAGE_IDS) - 1
    if len(path) == 3 and path[0] == "stages" and path[2] in ("id", "uses"):
        return True
    if len(path) == 3 and path[0] == "stages" and path[2] == "inputs":
        return STAGE_IDS[path[1]] in ("feats", "reg", "ope")  # required inputs
    return path == ("stages", 3, "with", "output")


def must_fail_when_retyped(path: tuple) -> bool:
    if path in {("name",), ("stages",)}:
        return True
    if len(path) == 2 and path[0] == "stages":
        return True  # a stage must be a mapping
    return len(path) == 3 and path[0] == "stages" and path[2] in ("id", "uses")


scalars = st.one_of(
    st.integers(-(10**6), 10**6), st.floats(allow_nan=True, allow_infinity=True), st.booleans(), st.none(),
    st.text(max_size=12),
)
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=8)
words = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1, max_size=16)


def _type_key(v: Any) -> str:
    return "num" if isinstance(v, int | float) and not isinstance(v, bool) else type(v).__name__


@st.composite
def tree_mutation(draw) -> tuple[str, str, bool]:
    """(kind, YAML text, must_fail): one structured mutation of BASE."""
    tree = copy.deepcopy(BASE)
    kind = draw(st.sampled_from(["delete", "retype", "unknown_stage", "bad_reference", "cycle", "unknown_key",
                                 "deep", "huge", "undefined_var", "duplicate_id", "bad_id", "plugins"]))
    paths = paths_of(tree)
    must_fail = True
    if kind == "delete":
        path = draw(st.sampled_from(paths))
        del get(tree, path[:-1])[path[-1]]
        must_fail = must_fail_when_deleted(path)
    elif kind == "retype":
        path = draw(st.sampled_from(paths))
        old = get(tree, path)
        new = draw(values.filter(lambda v: _type_key(v) != _type_key(old)))
        set_(tree, path, new)
        must_fail = must_fail_when_retyped(path)
    elif kind == "unknown_stage":
        i = draw(st.integers(0, len(STAGE_IDS) - 1))
        tree["stages"][i]["uses"] = draw(words.filter(lambda w: w not in builtin_pm().stages))
    elif kind == "bad_reference":
        i = draw(st.integers(1, len(STAGE_IDS) - 1))
        target = draw(st.one_of(words.filter(lambda w: w.partition(".")[0] not in STAGE_IDS),
                                st.sampled_from(STAGE_IDS[:i]).map(lambda s: s + ".no_such_output")))
        tree["stages"][i]["inputs"] = [target]
    elif kind == "cycle":  # feats <- scans <- ... : make an upstream stage read a downstream one
        up, down = draw(st.sampled_from([(2, "reg.regressors"), (3, "ope.model"), (2, "ope.path"), (1, "ope")]))
        tree["stages"][up]["inputs"] = [down]
    elif kind == "unknown_key":
        where = draw(st.sampled_from(["top", "stage", "with"]))
        i = draw(st.integers(0, len(STAGE_IDS) - 1))
        target = tree if where == "top" else tree["stages"][i] if where == "stage" else tree["stages"][i]["with"]
        allowed = set(TOP_KEYS) if where == "top" else set(STAGE_KEYS) if where == "stage" else set(
            builtin_pm().stages[tree["stages"][i]["uses"]].params.model_fields)
        key = draw(words.filter(lambda w: w not in allowed and w not in target))
        target[key] = draw(values)
    elif kind == "deep":
        depth = draw(st.integers(1, 3 * MAX_DEPTH))
        leaf: Any = draw(scalars)
        for _ in range(depth):
            leaf = [leaf] if draw(st.booleans()) else {"k": leaf}
        path = draw(st.sampled_from(paths))
        set_(tree, path, leaf)
        must_fail = depth + len(path) > MAX_DEPTH
    elif kind == "huge":
        number = draw(st.sampled_from(["1" + "0" * 25, "-1" + "0" * 40, "9" * 400, "9" * 5000, "0x" + "f" * 2000,
                                       "1.0e+400", "-1.0e+400", ".inf", "-.inf", ".nan", "1.0e-400"]))
        slots = [("stages", 0, "with", "seed"), ("stages", 0, "with", "episodes"), ("stages", 4, "with", "n_terms"),
                 ("stages", 2, "with", "jump"), ("stages", 4, "with", "err_tol"), ("vars", "n")]
        set_(tree, draw(st.sampled_from(slots)), RAW)
        return kind, dump(tree).replace(RAW, number), len(number) > 1300
    elif kind == "undefined_var":
        i = draw(st.integers(0, len(STAGE_IDS) - 1))
        name = draw(st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,8}", fullmatch=True).filter(lambda n: n not in BASE["vars"]))
        tree["stages"][i].setdefault("with", {})["seed" if i == 0 else "chunk_rows"] = "${" + name + "}"
    elif kind == "duplicate_id":
        i, j = draw(st.lists(st.integers(0, len(STAGE_IDS) - 1), min_size=2, max_size=2, unique=True))
        tree["stages"][i]["id"] = STAGE_IDS[j]
    elif kind == "bad_id":
        i = draw(st.integers(0, len(STAGE_IDS) - 1))
        tree["stages"][i]["id"] = draw(st.one_of(st.just(""), words.filter(lambda w: not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_\-]*", w))))
    elif kind == "plugins":
        tree["plugins"] = [draw(st.one_of(
            st.from_regex(r"no_such_plugin_[a-z]{1,6}\.py", fullmatch=True),
            st.from_regex(r"no_such_pkg_[a-z]{1,6}\.mod", fullmatch=True),
            st.integers(), st.dictionaries(st.text(max_size=3), st.integers(), min_size=1, max_size=2)))]
    return kind, dump(tree), must_fail


BASE_TEXT = dump(BASE)
BAD_UTF8 = [b"\xff", b"\xfe\xff", b"\xc3\x28", b"\xed\xa0\x80", b"\xf0\x28\x8c\x28", b"\x80", b"\xe2\x82"]
CONTROL = [chr(c) for c in (*range(0x00, 0x09), 0x0B, 0x0C, *range(0x0E, 0x20), 0x7F)]


@st.composite
def byte_mutation(draw) -> tuple[str, bytes, tuple[int, int] | None]:
    """(kind, file bytes, expected (line, column) of the error or None when not predicted)."""
    data = BASE_TEXT.encode()
    kind = draw(st.sampled_from(["truncate", "flip", "insert", "non_utf8", "control", "random"]))
    at = draw(st.integers(0, len(data)))
    if kind == "truncate":
        return kind, data[:at], None
    if kind == "flip":
        out = bytearray(data)
        for i in draw(st.lists(st.integers(0, len(data) - 1), min_size=1, max_size=8)):
            out[i] = draw(st.integers(0, 255))
        return kind, bytes(out), None
    if kind == "insert":
        return kind, data[:at] + draw(st.binary(min_size=1, max_size=32)) + data[at:], None
    before = data[:at]
    line, column = before.count(b"\n") + 1, at - (before.rfind(b"\n") + 1) + 1
    if kind == "non_utf8":
        return kind, before + draw(st.sampled_from(BAD_UTF8)) + data[at:], (line, column)
    if kind == "control":
        return kind, before + draw(st.sampled_from(CONTROL)).encode() + data[at:], (line, column)
    return kind, draw(st.binary(max_size=400)), None


RUNNER = CliRunner()
_POS = re.compile(r"^(?P<file>.+?):(?P<line>\d+):(?P<col>\d+): ")


def check(data: bytes, must_fail: bool, expected_pos: tuple[int, int] | None = None) -> Pipeline | ConfigError:
    """Load the bytes directly and through ``pipe run --dry-run``; assert the promised outcome."""
    pm = builtin_pm()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "pyproject.toml").touch()
        path = folder / "fuzz.yaml"
        path.write_bytes(data)
        try:
            outcome: Pipeline | ConfigError = load_pipeline(path, pm)
        except ConfigError as exc:
            outcome = exc
        # any other exception type propagates and fails the test
        if isinstance(outcome, Pipeline):
            assert not must_fail, f"an invalid config was accepted:\n{data[:2000]!r}"
        else:
            assert outcome.problems
            for p in outcome.problems:
                assert p.file == str(path), p
                assert p.line is not None and p.line >= 1 and p.column is not None and p.column >= 1, str(p)
            if expected_pos is not None:
                assert (outcome.problems[0].line, outcome.problems[0].column) == expected_pos, str(outcome)
        original = cli.get_plugin_manager
        cli.get_plugin_manager = lambda: pm
        try:
            # a valid config is only loaded (`cache ls CONFIG` loads it): planning would hash every stage's code
            args = ["cache", "ls", str(path), "--json"] if isinstance(outcome, Pipeline) else ["run", str(path)]
            result = RUNNER.invoke(cli.app, args)
        finally:
            cli.get_plugin_manager = original
        assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
        assert "Traceback" not in result.output
        if isinstance(outcome, Pipeline):
            assert result.exit_code == 0, result.output
        else:
            assert result.exit_code == 2, result.output
            lines = result.stderr.strip().splitlines()
            assert lines[0].startswith("Error: "), result.stderr
            located = [_POS.match(line.strip()) for line in lines[1:]]
            assert located and all(m and m["file"] == str(path) for m in located), result.stderr
    return outcome


def test_base_config_is_valid():
    outcome = check(BASE_TEXT.encode(), must_fail=False)
    assert isinstance(outcome, Pipeline) and outcome.order == STAGE_IDS


@fuzz_settings(100)
@given(tree_mutation())
@example(("cycle", dump({**BASE, "stages": [*BASE["stages"][:2], {**BASE["stages"][2], "inputs": ["ope.model"]},
                                            *BASE["stages"][3:]]}), True))
@pytest.mark.slow
def test_tree_mutations_give_config_errors_with_positions(case):
    kind, text, must_fail = case
    COUNT["tree"] += 1
    outcome = check(text.encode(), must_fail)
    if kind == "cycle":
        assert isinstance(outcome, ConfigError) and any("cycle" in p.message for p in outcome.problems)


@pytest.mark.slow
@fuzz_settings(80)
@given(byte_mutation())
def test_byte_mutations_give_config_errors_with_positions(case):
    kind, data, pos = case
    COUNT["bytes"] += 1
    check(data, must_fail=kind in ("non_utf8", "control"), expected_pos=pos)


# Cases a random search reaches rarely or never, each once.
EDGE_CASES = {
    "empty file": b"",
    "comments only": b"# nothing here\n",
    "a list": b"- a\n- b\n",
    "a scalar": b"just text\n",
    "recursive alias": b"name: x\nvars: &v {a: *v}\nstages: []\n",
    "alias bomb": b"a: &a [" + b",".join([b"x"] * 10) + b"]\n" + b"".join(
        b"%c: &%c [" % (c, c) + b",".join([b"*%c" % (c - 1)] * 10) + b"]\n" for c in range(ord("b"), ord("i"))),
    "deep flow nesting": b"name: x\nstages: " + b"[" * 1000 + b"]" * 1000 + b"\n",
    "deep block nesting": b"name: x\nstages:\n" + b"".join(b" " * i + b"- \n" for i in range(1, 400)),
    "5000-digit integer": b"name: x\nvars: {n: " + b"9" * 5000 + b"}\nstages: []\n",
    "bad explicit int": b"name: x\nvars: {n: !!int x}\nstages: []\n",
    "bad explicit bool": b"name: x\nvars: {n: !!bool maybe}\nstages: []\n",
    "bad timestamp": b"name: x\nvars: {n: !!timestamp 2020-13-45}\nstages: []\n",
    "python tag": b"name: !!python/object/apply:os.system [echo hi]\nstages: []\n",
    "NUL byte": b"name: x\x00\nstages: []\n",
    "UTF-16 file": BASE_TEXT.encode("utf-16"),
    "BOM then text": b"\xef\xbb\xbf" + BASE_TEXT.encode(),
    "duplicate key": b"name: x\nname: y\nstages: []\n",
    "unhashable key": b"name: x\n? [a, b]\n: 1\nstages: []\n",
    "tab indentation": b"name: x\nstages:\n\t- id: a\n",
    "merge key on a scalar": b"name: x\n<<: 3\nstages: []\n",
    "huge int in a key": b"name: x\n" + b"9" * 2000 + b": 1\nstages: []\n",
}


@pytest.mark.parametrize("name", list(EDGE_CASES))
def test_edge_cases_give_config_errors_with_positions(name):
    must_fail = name != "BOM then text"
    check(EDGE_CASES[name], must_fail=must_fail)
