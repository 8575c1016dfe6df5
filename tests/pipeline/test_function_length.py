"""A function fits on a screen: none over 80 lines (docstring included), in plugins/narmax/ none over 60 lines nor with
more than 8 parameters (``self`` and ``cls`` aside); read with ast."""

from __future__ import annotations

import ast
from pathlib import Path

import pipeline

ROOT = Path(pipeline.__file__).parent
MAX_LINES = 80


def long_functions(root: Path, limit: int = MAX_LINES) -> list[str]:
    found = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                lines = node.end_lineno - first + 1
                if lines > limit:
                    found.append(f"{path.relative_to(root.parent)}:{node.lineno} {node.name} ({lines} lines)")
    return found


def test_no_engine_function_is_over_80_lines():
    assert long_functions(ROOT) == []


def test_no_plugin_function_is_over_80_lines():
    import plugins

    assert long_functions(Path(plugins.__file__).parent) == []


NARMAX_LINES, NARMAX_PARAMS = 60, 8

#: plugins/narmax/ functions over the stricter limits when issue 30 set them, each to be split when next
#: touched; the list may only shrink (a function that now fits must leave it). Issue 30 split the last 14.
NARMAX_KNOWN: set[str] = set()


def oversized(root: Path, lines: int = NARMAX_LINES, params: int = NARMAX_PARAMS) -> set[str]:
    """``path name`` of every function over ``lines`` lines or with more than ``params`` parameters."""
    found = set()
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                a = node.args
                names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
                count = len(names) - (names[:1] in (["self"], ["cls"])) + (a.vararg is not None) + (a.kwarg is not None)
                if node.end_lineno - first + 1 > lines or count > params:
                    found.add(f"{path.relative_to(root).as_posix()} {node.name}")
    return found


def test_no_narmax_function_is_over_60_lines_or_8_parameters():
    import plugins.narmax

    found = oversized(Path(plugins.narmax.__file__).parent)
    assert found - NARMAX_KNOWN == set(), "new functions over the limits"
    assert NARMAX_KNOWN - found == set(), "these fit now: take them off NARMAX_KNOWN"


def test_the_reader_counts_parameters(tmp_path):
    (tmp_path / "m.py").write_text("class A:\n    def f(self, a, b, c, d, e, f, g, h):\n        pass\n\n"
                                   "def g(a, b, c, d, e, f, g, *, h, i):\n    pass\n")
    assert oversized(tmp_path) == {"m.py g"}


def test_the_reader_counts_a_long_function(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    (tmp_path / "long.py").write_text(f"@decorator\ndef long():\n{body}\n\n\ndef short():\n    return 1\n")
    assert long_functions(tmp_path) == [f"{tmp_path.name}/long.py:2 long ({MAX_LINES + 2} lines)"]
