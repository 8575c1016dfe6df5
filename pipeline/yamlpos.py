"""YAML loading that remembers where every value came from.

PyYAML's composer gives each node a start mark; we build plain Python values
from the node tree and keep a map from each value's path (a tuple of keys and
indexes) to its 1-based (line, column), so that every configuration problem
can be reported as ``file:line:column``.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import yaml

from pipeline.errors import ConfigError, Problem

Path_ = tuple[Any, ...]
Marks = dict[Path_, tuple[int, int]]

# Hand-written pipelines nest a few levels and hold a few thousand values; far
# beyond that is a corrupt file or an alias bomb, reported instead of recursing
# into a RecursionError or expanding aliases without bound.
MAX_DEPTH = 100
MAX_VALUES = 100_000
MAX_INT_BITS = 4096
# The size is checked before parsing (PyYAML takes minutes and gigabytes on a file of millions of
# keys): a hundred bytes for each value allowed, ten megabytes, is a thousand times the configs here.
MAX_BYTES = 100 * MAX_VALUES


class _Loader(yaml.SafeLoader):
    depth = 0
    nodes = 0

    def compose_node(self, parent, index):  # PyYAML's composer recurses once per level
        self.depth += 1
        self.nodes += 1
        try:
            if self.depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise yaml.composer.ComposerError(
                    None, None, f"nesting deeper than {MAX_DEPTH} levels", mark
                )
            if self.nodes > MAX_VALUES:  # counted while composing: refused before the rest is read
                mark = self.peek_event().start_mark
                raise yaml.composer.ComposerError(
                    None, None, f"the file has more than {MAX_VALUES} values", mark
                )
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1


if getattr(yaml, "__with_libyaml__", False):
    from yaml._yaml import CParser

    class _FastLoader(CParser, _Loader):
        """libyaml's parser under our composer (``_Loader.compose_node``, depth-limited) and constructors.

        Tokens and events come from C, which is what takes the time in PyYAML;
        nodes, marks and values are built by the same Python code as with
        ``_Loader``, so a file that parses gives the same values and positions.
        A file libyaml rejects is parsed again with ``_Loader``, whose messages
        the errors report.
        """

        def __init__(self, stream: str):
            CParser.__init__(self, stream)
            yaml.composer.Composer.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)

        # CParser brings C versions of these; the Python ones call compose_node, which limits depth
        get_single_node = yaml.composer.Composer.get_single_node
        compose_document = yaml.composer.Composer.compose_document
else:  # PyYAML built without libyaml: the pure-Python loader alone
    _FastLoader = None


def _pos(node: yaml.Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


class _Budget:
    """What ``_build`` is allowed: the nodes on the current path (aliases may not loop) and a value count."""

    def __init__(self) -> None:
        self.open: set[int] = set()
        self.values = 0


def _build(node: yaml.Node, loader: _Loader, path: Path_, marks: Marks, key_marks: Marks, file: str,
           budget: _Budget) -> Any:
    marks[path] = _pos(node)
    if node.tag not in loader.yaml_constructors:  # !!python/object/new:..., !custom: never silently dropped
        line, col = _pos(node)
        tag = node.tag.replace("tag:yaml.org,2002:", "!!")
        raise ConfigError(Problem(f"unknown YAML tag {tag!r}: a pipeline config holds plain values, "
                                  "mappings and lists only", file, line, col))
    budget.values += 1
    if budget.values > MAX_VALUES:
        line, col = _pos(node)
        raise ConfigError(Problem(f"the file expands to more than {MAX_VALUES} values (through aliases?)",
                                  file, line, col))
    if isinstance(node, yaml.MappingNode | yaml.SequenceNode):
        if id(node) in budget.open:
            line, col = _pos(node)
            raise ConfigError(Problem("an alias refers to a collection that contains it", file, line, col))
        budget.open.add(id(node))
        try:
            return _build_collection(node, loader, path, marks, key_marks, file, budget)
        finally:
            budget.open.discard(id(node))
    line, col = _pos(node)
    text = node.value if len(node.value) <= 40 else node.value[:37] + "..."
    try:
        value = loader.construct_object(node, deep=True)
    except yaml.YAMLError:
        raise
    except Exception as exc:  # PyYAML's constructors raise bare ValueError/KeyError: '!!int x', '!!bool x', month 13
        tag = node.tag.rsplit(":", 1)[-1]
        raise ConfigError(Problem(f"invalid YAML: {text!r} is not a valid {tag} ({exc})", file, line, col)) from None
    if isinstance(value, int) and value.bit_length() > MAX_INT_BITS:  # Python cannot even print it
        raise ConfigError(Problem(f"integer {text!r} is too large ({value.bit_length()} bits)", file, line, col))
    return value


def _build_collection(node: yaml.Node, loader: _Loader, path: Path_, marks: Marks, key_marks: Marks,
                      file: str, budget: _Budget) -> Any:
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        loader.flatten_mapping(node)
        for key_node, value_node in node.value:
            key = _build(key_node, loader, path + ("<key>",), {}, {}, file, budget)
            if isinstance(key, list | dict):
                line, col = _pos(key_node)
                raise ConfigError(Problem("a mapping key must be a plain value", file, line, col))
            if key in out:
                line, col = _pos(key_node)
                raise ConfigError(Problem(f"duplicate key {key!r}", file, line, col))
            key_marks[path + (key,)] = _pos(key_node)
            out[key] = _build(value_node, loader, path + (key,), marks, key_marks, file, budget)
        return out
    return [
        _build(item, loader, path + (i,), marks, key_marks, file, budget) for i, item in enumerate(node.value)
    ]


_KINDS = {stat.S_IFDIR: "a folder", stat.S_IFIFO: "a FIFO (named pipe)", stat.S_IFCHR: "a character device",
          stat.S_IFBLK: "a block device", stat.S_IFSOCK: "a socket"}


def read_config(path: str | Path, limit: int = MAX_BYTES) -> bytes:
    """The bytes of a config file: a regular file of at most ``limit`` bytes, else a ``ConfigError``.

    The file is opened without blocking (a FIFO with no writer would wait forever) and its type
    checked on the open descriptor, not on the name, so nothing can be swapped in between; the
    limit is checked while reading, so ``/dev/zero`` or a file that grows costs at most ``limit``.
    """
    file = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise ConfigError(Problem(f"cannot read the pipeline file: {exc.strerror or exc}", file)) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = _KINDS.get(stat.S_IFMT(mode), "not a regular file")
            raise ConfigError(Problem(f"the pipeline file must be a regular file, got {kind}", file))
        os.set_blocking(fd, True)
        chunks: list[bytes] = []
        size = 0
        while chunk := os.read(fd, 1 << 20):
            size += len(chunk)
            if size > limit:
                raise ConfigError(Problem(f"the file has more than {limit / 1e6:.0f} MB; a pipeline config may "
                                          f"have at most {limit / 1e6:.0f} MB", file))
            chunks.append(chunk)
        return b"".join(chunks)
    except OSError as exc:
        raise ConfigError(Problem(f"cannot read the pipeline file: {exc.strerror or exc}", file)) from None
    finally:
        os.close(fd)


def load_yaml(data: bytes | str, file: str) -> tuple[Any, Marks, Marks]:
    """Parse YAML text into (value, value marks, key marks).

    Raises ``ConfigError`` with a position for undecodable bytes and YAML
    syntax errors, unknown tags and files over ``MAX_BYTES``; never a bare traceback.
    """
    if len(data) > MAX_BYTES:
        raise ConfigError(Problem(f"the file has {len(data) / 1e6:.1f} MB; a pipeline config may have at most "
                                  f"{MAX_BYTES / 1e6:.0f} MB", file))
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
    if _FastLoader is not None:
        try:
            return _fast_load(text, file)
        except ConfigError:
            raise  # a problem of the values (a duplicate key, a bad !!int): the same with either loader
        except Exception:  # noqa: BLE001 - libyaml rejects it: the pure-Python loader says why, in its words
            pass
    try:
        loader = _Loader(text)  # the reader rejects control characters here, before parsing
    except yaml.reader.ReaderError as exc:
        raise ConfigError(_reader_problem(exc, text, file)) from None
    try:
        return _compose(loader, file)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, column = (mark.line + 1, mark.column + 1) if mark else (None, None)
        what = exc.problem or str(exc)
        if exc.context:
            what = f"{exc.context}, {what}"
        raise ConfigError(Problem(f"invalid YAML: {what}", file, line, column)) from None
    except yaml.reader.ReaderError as exc:
        raise ConfigError(_reader_problem(exc, text, file)) from None
    except yaml.YAMLError as exc:
        raise ConfigError(Problem(f"invalid YAML: {exc}", file)) from None
    finally:
        loader.dispose()


def _fast_load(text: str, file: str) -> tuple[Any, Marks, Marks]:
    """:func:`load_yaml` through libyaml: about 6x faster on a pipeline file; YAML errors raised as they come."""
    loader = _FastLoader(text)
    try:
        return _compose(loader, file)
    finally:
        loader.dispose()


def _compose(loader: _Loader, file: str) -> tuple[Any, Marks, Marks]:
    node = loader.get_single_node()
    if node is None:  # empty or comments only: the position of the (missing) document
        return None, {(): (1, 1)}, {}
    marks: Marks = {}
    key_marks: Marks = {}
    value = _build(node, loader, (), marks, key_marks, file, _Budget())
    return value, marks, key_marks


def _reader_problem(exc: yaml.reader.ReaderError, text: str, file: str) -> Problem:
    """A character YAML does not allow (NUL, other control characters), located by line and column."""
    before = text[: exc.position]
    line = before.count("\n") + 1
    column = exc.position - (before.rfind("\n") + 1) + 1
    char = exc.character if isinstance(exc.character, str) else chr(exc.character)
    return Problem(f"invalid YAML: the character U+{ord(char):04X} is not allowed in YAML text",
                   file, line, column)
