"""YAML loading that remembers where every value came from.

PyYAML's composer gives each node a start mark; we build plain Python values
from the node tree and keep a map from each value's path (a tuple of keys and
indexes) to its 1-based (line, column), so that every configuration problem
can be reported as ``file:line:column``.
"""

from __future__ import annotations

from typing import Any

import yaml

from pipeline.errors import ConfigError, Problem

Path_ = tuple[Any, ...]
Marks = dict[Path_, tuple[int, int]]


class _Loader(yaml.SafeLoader):
    pass


def _pos(node: yaml.Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


def _build(node: yaml.Node, loader: _Loader, path: Path_, marks: Marks, key_marks: Marks, file: str) -> Any:
    marks[path] = _pos(node)
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        loader.flatten_mapping(node)
        for key_node, value_node in node.value:
            key = _build(key_node, loader, path + ("<key>",), {}, {}, file)
            if isinstance(key, list | dict):
                line, col = _pos(key_node)
                raise ConfigError(Problem("a mapping key must be a plain value", file, line, col))
            if key in out:
                line, col = _pos(key_node)
                raise ConfigError(Problem(f"duplicate key {key!r}", file, line, col))
            key_marks[path + (key,)] = _pos(key_node)
            out[key] = _build(value_node, loader, path + (key,), marks, key_marks, file)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [
            _build(item, loader, path + (i,), marks, key_marks, file) for i, item in enumerate(node.value)
        ]
    return loader.construct_object(node, deep=True)


def load_yaml(data: bytes | str, file: str) -> tuple[Any, Marks, Marks]:
    """Parse YAML text into (value, value marks, key marks).

    Raises ``ConfigError`` with a position for undecodable bytes and YAML
    syntax errors; never a bare traceback.
    """
    if isinstance(data, bytes):
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            before = data[: exc.start]
            line = before.count(b"\n") + 1
            column = exc.start - (before.rfind(b"\n") + 1) + 1
            raise ConfigError(
                Problem(f"the file is not valid UTF-8 (byte 0x{data[exc.start]:02x})", file, line, column)
            ) from None
    else:
        text = data
    if text.startswith("\ufeff"):
        text = text[1:]
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None, {}, {}
        marks: Marks = {}
        key_marks: Marks = {}
        value = _build(node, loader, (), marks, key_marks, file)
        return value, marks, key_marks
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, column = (mark.line + 1, mark.column + 1) if mark else (None, None)
        what = exc.problem or str(exc)
        if exc.context:
            what = f"{exc.context}, {what}"
        raise ConfigError(Problem(f"invalid YAML: {what}", file, line, column)) from None
    except yaml.YAMLError as exc:
        raise ConfigError(Problem(f"invalid YAML: {exc}", file)) from None
    finally:
        loader.dispose()
