"""A hash of the code a stage function can reach, so that editing it reruns the stage, and nothing else does.

Two levels, both read from the source with ``ast`` (nothing is imported, so a
warm rerun never pays for loading scipy, sympy or matplotlib):

- **In the stage's own module** (its ``stages.py``), only what the function
  can reach counts: the function itself (decorators included), and
  transitively the functions, classes and constants of that module whose
  names it uses, its ``Params`` class and the spec's other callables
  (``fingerprint``, ``references``, a partition's ``by``), plus module-level
  code that runs for its effect (a registry filled by a decorator of a
  reached name). Their source text is hashed, so editing one stage function
  does not rerun the other stages of its module.
- **Modules those names come from** (imports at the top of the module or
  inside a reached function, within the same top-level package) count
  whole, with everything they import in turn (their import closure) and
  the data files shipped in their package folders (scenario YAML).

So editing a plotting module reruns the stages whose functions reach it, not
the identification stages beside them. Third-party libraries are not hashed
(their versions are the environment's business, like DVC's); which
third-party name a reached name binds to is.

Parsing is most of the cost (about 80 modules for the built-in stages), so a
run keeps what parsing each file gave in a memo beside the cache
(:func:`remembered`, :class:`ParseMemo`), trusted only while the file's size,
mtime, ctime and inode are unchanged; the bytes of the files hashed whole are
read and hashed every time.
"""

from __future__ import annotations

import ast
import contextlib
import contextvars
import hashlib
import importlib.util
import inspect
import json
import os
import secrets
import sys
import threading
import time
import types
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from pipeline.stage import StageSpec


def _top(name: str) -> str:
    return name.split(".", 1)[0]


@cache
def _origin(name: str) -> Path | None:
    """The source file of module ``name``, found on disk without importing it (or its parents)."""
    module = sys.modules.get(name)
    file = getattr(module, "__file__", None) if module is not None else None
    if file is None:
        top, _, rest = name.partition(".")
        roots = _package_roots(top)
        if not rest:
            return next((r / "__init__.py" for r in roots if (r / "__init__.py").is_file()), None)
        for root in roots:
            base = root.joinpath(*rest.split("."))
            for candidate in (base.with_suffix(".py"), base / "__init__.py"):
                if candidate.is_file():
                    return candidate
        return None
    if not file.endswith(".py"):
        return None
    return Path(file)


@cache
def _package_roots(top: str) -> tuple[Path, ...]:
    module = sys.modules.get(top)
    paths = getattr(module, "__path__", None)
    if paths is None:
        try:
            spec = importlib.util.find_spec(top)
        except (ImportError, ValueError):
            return ()
        paths = spec.submodule_search_locations if spec is not None else None
    return tuple(Path(p) for p in paths or ())


def _is_package(name: str) -> bool:
    path = _origin(name)
    return path is not None and path.name == "__init__.py"


@cache
def _read(path: Path) -> bytes:
    return path.read_bytes()


def _statements(body: list[ast.stmt]) -> Iterable[ast.stmt]:
    """Every statement, nested ones included (an import is a statement: expressions need no visit).

    Three times faster than ``ast.walk``, which visits every expression node too.
    """
    for node in body:
        yield node
        for field_ in ("body", "orelse", "finalbody"):
            inner = getattr(node, field_, None)
            if isinstance(inner, list):
                yield from _statements(inner)
        for handler in getattr(node, "handlers", ()):
            yield from _statements(handler.body)
        for case in getattr(node, "cases", ()):
            yield from _statements(case.body)


@cache
def _tree(name: str) -> ast.Module | None:
    """Module ``name``'s syntax tree, parsed once per process (None: no source, or not Python)."""
    path = _origin(name)
    if path is None:
        return None
    try:
        return ast.parse(_read(path))
    except SyntaxError:
        return None


# ---------------------------------------------------------------------------
# What parsing a module gave, remembered between runs
# ---------------------------------------------------------------------------

#: a file changed this recently may change again within the file system's timestamp tick, unseen:
#: what parsing it gave is not remembered (git's "racily clean" rule)
RACY_SECONDS = 2.0
#: the memo of the ``remembered`` block this thread (or task) is in: a context variable, not a global,
#: so that concurrent blocks (``pipe ui`` plans pages in a thread pool) never see or end each other's
_MEMO: contextvars.ContextVar[ParseMemo | None] = contextvars.ContextVar("parse_memo", default=None)


def _signature(path: Path) -> list[int] | None:
    """Size, mtime, ctime and inode of ``path``: what must all be unchanged for a remembered parse to hold."""
    try:
        st = path.stat()
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino]


class ParseMemo:
    """What parsing each source file gave (its imports, its top-level statements), kept in a JSON file.

    A record holds only while the file's size, mtime, ctime and inode are those
    seen before it was read (Python's own bytecode cache trusts size and mtime
    alone to decide which code runs), and the analysis itself is unchanged: the
    file is keyed by this module's source and the Python version, so editing the
    rules here, or upgrading Python, discards every record. Only parsing is
    remembered: which modules exist and the bytes of the files hashed whole are
    read every time. An unreadable or foreign memo file is ignored and rewritten.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self.version = hashlib.sha256(Path(__file__).read_bytes() + sys.version.encode()).hexdigest()
        self.records: dict[str, Any] = {}
        self.changed = False
        try:
            doc = json.loads(self.path.read_text())
        except (OSError, ValueError):
            doc = None
        if isinstance(doc, dict) and doc.get("version") == self.version and isinstance(doc.get("files"), dict):
            self.records = doc["files"]

    def get(self, key: str, signature: list[int] | None) -> Any:
        record = self.records.get(key)
        if signature is not None and isinstance(record, dict) and record.get("signature") == signature:
            return record.get("value")
        return None

    def put(self, key: str, signature: list[int] | None, value: Any) -> None:
        if signature is None or time.time_ns() - signature[1] < RACY_SECONDS * 1e9:
            return
        self.records[key] = {"signature": signature, "value": value}
        self.changed = True

    def save(self) -> None:
        """Write the memo if it learnt something: a temporary file renamed over it (concurrent runs: last wins)."""
        if not self.changed:
            return
        # a name of this writer's own: threads of one process save at once too
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.{threading.get_ident()}.{secrets.token_hex(4)}.tmp")
        with contextlib.suppress(OSError):
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps({"version": self.version, "files": self.records}, separators=(",", ":")))
            os.replace(tmp, self.path)
            self.changed = False
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def remembered(path: Path) -> Iterator[ParseMemo]:
    """Within the block, parse each module only if ``path``'s memo has no valid record of it; save at the end.

    Code hashes come out the same with or without it (``tests/pipeline/test_codehash_memo.py``).
    """
    memo = ParseMemo(path)
    token = _MEMO.set(memo)
    try:
        yield memo
    finally:
        _MEMO.reset(token)
        memo.save()


def _parsed(name: str, kind: str, analyse: Callable[[str, ast.Module], Any]) -> Any:
    """``analyse(name, tree)`` of module ``name``'s source, from the memo when it holds (None: no source)."""
    path = _origin(name)
    if path is None:
        return None
    memo, key = _MEMO.get(), f"{kind}:{name}:{path}"
    signature = _signature(path) if memo is not None else None  # taken before the file is read
    if memo is not None and (value := memo.get(key, signature)) is not None:
        return value
    tree = _tree(name)
    if tree is None:
        return None
    value = analyse(name, tree)
    if memo is not None:
        memo.put(key, signature, value)
    return value


@cache
def _imports(name: str) -> frozenset[str]:
    """Modules of the same top-level package that ``name``'s source imports anywhere."""
    found = _parsed(name, "imports", _imports_in)
    top = _top(name)
    return frozenset(m for m in found or () if m and _top(m) == top and _origin(m) is not None)


def _imports_in(name: str, tree: ast.Module) -> list[str]:
    """Every module name an import statement of ``tree`` may load (not yet checked against the disk)."""
    package = _package_of(name)
    found: set[str] = set()
    for node in _statements(tree.body):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = _from_base(node, package)
            found.add(base)
            for alias in node.names:  # "from pkg import module" imports a module
                found.add(f"{base}.{alias.name}")
    return sorted(found)


def module_closure(root: str) -> list[str]:
    """``root`` and every module of its top-level package it imports, directly or not, with their packages."""
    seen: set[str] = set()
    frontier = [root]
    while frontier:
        name = frontier.pop()
        if name in seen:
            continue
        seen.add(name)
        frontier.extend(_imports(name) - seen)
        parent = name.rpartition(".")[0]
        if parent and parent not in seen:
            frontier.append(parent)  # a package's __init__ runs on import too
    return sorted(n for n in seen if _origin(n) is not None)


DATA_SUFFIXES = (".yaml", ".yml", ".json", ".csv", ".txt")


@cache
def _package_data(name: str) -> tuple[Path, ...]:
    """Data files shipped inside a package folder (scenarios, message definitions...)."""
    if not _is_package(name):
        return ()
    folder = _origin(name).parent
    out = []
    for path in sorted(folder.rglob("*")):
        if path.suffix in DATA_SUFFIXES and path.is_file():
            # skip files that belong to a nested package: it is hashed on its own if imported
            rel_dirs = path.relative_to(folder).parents
            if not any((folder / d / "__init__.py").exists() for d in rel_dirs if str(d) != "."):
                out.append(path)
    return tuple(out)




# ---------------------------------------------------------------------------
# What a stage function reaches inside its own module
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Statement:
    """One top-level statement of a module, as the reach analysis sees it."""

    defines: frozenset[str]  # names it binds at module level
    uses: frozenset[str]  # every name it mentions (an over-approximation: locals included)
    decorated_by: frozenset[str]  # names used in its decorators
    modules: frozenset[str]  # same-package modules it imports inside its body (lazy imports)
    always: bool  # module-level code run for its effect (an `if`, a call): counts whenever the module does
    digest: bytes  # SHA-256 of its source, decorators included


@dataclass(frozen=True)
class _ModuleIndex:
    statements: tuple[_Statement, ...]
    #: name -> same-package modules that binding may stand for (``from pkg import mod`` or ``import pkg.mod``)
    local: dict[str, frozenset[str]]
    #: name -> the third-party (or other-package) target it binds, hashed as text
    external: dict[str, str]


def _package_of(name: str) -> str:
    return name if _is_package(name) else name.rpartition(".")[0]


def _from_base(node: ast.ImportFrom, package: str) -> str:
    """The absolute module a ``from ... import`` reads from (relative levels resolved against ``package``)."""
    if not node.level:
        return node.module or ""
    parts = package.split(".")
    parts = parts[: len(parts) - (node.level - 1)] if node.level > 1 else parts
    return ".".join(p for p in [".".join(parts), node.module or ""] if p)


def _bindings(node: ast.Import | ast.ImportFrom, package: str) -> list[tuple[str, str, tuple[str, ...]]]:
    """``(bound name, target as text, candidate modules)`` for each name an import statement binds."""
    out = []
    if isinstance(node, ast.Import):
        for alias in node.names:
            bound = alias.asname or alias.name.split(".", 1)[0]
            out.append((bound, alias.name, (alias.name,)))
    else:
        base = _from_base(node, package)
        for alias in node.names:
            out.append((alias.asname or alias.name, f"{base}:{alias.name}", (f"{base}.{alias.name}", base)))
    return out


def _ours(candidates: Iterable[str], top: str) -> frozenset[str]:
    """The first candidate that is a module of package ``top`` on disk (a submodule before its package)."""
    for name in candidates:
        if name and _top(name) == top and _origin(name) is not None:
            return frozenset([name])
    return frozenset()


def _segment(lines: list[bytes], node: ast.stmt) -> bytes:
    first = min([node.lineno, *(d.lineno for d in getattr(node, "decorator_list", []))])
    return b"".join(lines[first - 1: node.end_lineno])


def _statement(node: ast.stmt, lines: list[bytes], package: str) -> list:
    """A top-level statement as JSON-ready data: the fields of :class:`_Statement`, the modules
    its lazy imports may load still as candidate lists (checked against the disk when used)."""
    defines: set[str] = set()
    if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
        defines.add(node.name)
    elif isinstance(node, ast.Assign | ast.AnnAssign | ast.AugAssign):
        targets = node.targets if isinstance(node, ast.Assign) else [node.target]
        defines.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
    uses = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
    decorated = {n.id for d in getattr(node, "decorator_list", []) for n in ast.walk(d) if isinstance(n, ast.Name)}
    lazy = [list(candidates) for sub in _statements([node]) if isinstance(sub, ast.Import | ast.ImportFrom)
            for _, _, candidates in _bindings(sub, package)]
    docstring = isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
    always = not defines and not docstring and not isinstance(node, ast.Import | ast.ImportFrom)
    digest = hashlib.sha256(_segment(lines, node)).hexdigest()
    return [sorted(defines), sorted(uses), sorted(decorated), lazy, always, digest]


def _top_level(body: list[ast.stmt]) -> Iterable[ast.stmt]:
    """Top-level statements, looking inside ``if``/``try``/``with`` blocks that hold imports."""
    for node in body:
        if isinstance(node, ast.If | ast.Try | ast.With) and any(
                isinstance(sub, ast.Import | ast.ImportFrom) for sub in ast.walk(node)):
            inner = [*node.body, *getattr(node, "orelse", []), *getattr(node, "finalbody", [])]
            yield from _top_level(inner + [s for h in getattr(node, "handlers", []) for s in h.body])
        else:
            yield node


@cache
def _index(name: str) -> _ModuleIndex | None:
    """Module ``name``'s top-level statements and import bindings, parsed once per process."""
    parsed = _parsed(name, "index", _index_of)
    if parsed is None:
        return None
    top = _top(name)
    statements = tuple(
        _Statement(frozenset(defines), frozenset(uses), frozenset(decorated),
                   frozenset(m for candidates in lazy for m in _ours(candidates, top)), always, bytes.fromhex(digest))
        for defines, uses, decorated, lazy, always, digest in parsed["statements"])
    local: dict[str, frozenset[str]] = {}
    external: dict[str, str] = {}
    for bound, target, candidates in parsed["bindings"]:
        ours = _ours(candidates, top)
        if ours:
            local[bound] = local.get(bound, frozenset()) | ours
        else:
            external[bound] = target
    return _ModuleIndex(statements, local, external)


def _index_of(name: str, tree: ast.Module) -> dict[str, list]:
    """The top-level statements and import bindings of ``tree`` as JSON-ready data."""
    lines = _read(_origin(name)).splitlines(keepends=True)
    package = _package_of(name)
    statements, bindings = [], []
    for node in _top_level(tree.body):
        if isinstance(node, ast.Import | ast.ImportFrom):
            bindings.extend([bound, target, list(candidates)] for bound, target, candidates in _bindings(node, package))
        else:
            statements.append(_statement(node, lines, package))
    return {"statements": statements, "bindings": bindings}


@cache
def _reach(name: str, roots: frozenset[str]) -> tuple[bytes, frozenset[str]]:
    """What the top-level names ``roots`` of module ``name`` reach: (digest of the reached source, modules).

    Statements are pulled to a fixed point: one that defines a reached name,
    or whose decorator is a function of this module touching a reached name
    (a registry it fills), or that runs for its effect. The modules are those the reached names were
    imported from, to be hashed whole.
    """
    index = _index(name)
    if index is None:
        return b"", frozenset()
    uses_of: dict[str, set[str]] = {}  # a module-level name -> the names its definition uses
    for st in index.statements:
        for d in st.defines:
            uses_of.setdefault(d, set()).update(st.uses)
    own = set(uses_of)
    reached, pulled = set(roots), [s.always for s in index.statements]
    changed = True
    while changed:
        changed = False
        for i, st in enumerate(index.statements):
            # a definition decorated by a function of this module that touches a reached name
            # (``@register`` filling a ``REGISTRY`` the stage reads) counts too
            fills = any(d in reached or uses_of[d] & reached for d in st.decorated_by & own)
            if not pulled[i] and (st.defines & reached or fills):
                pulled[i] = changed = True
        for i, st in enumerate(index.statements):
            if pulled[i] and not st.uses <= reached:
                reached |= st.uses
                changed = True
    modules: set[str] = set()
    h = hashlib.sha256()
    for i, st in enumerate(index.statements):
        if pulled[i]:
            h.update(st.digest)
            modules |= st.modules
    for bound in sorted(reached):
        modules |= index.local.get(bound, frozenset())
        if bound in index.external and bound not in own:
            h.update(f"{bound}={index.external[bound]};".encode())
    return h.digest(), frozenset(modules)


def _global_names(code: types.CodeType) -> set[str]:
    """The global names a code object (and the functions and lambdas nested in it) may load."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _global_names(const)
    return names


def _roots(spec: StageSpec) -> tuple[dict[str, set[str]], list[bytes]]:
    """What the spec hands the engine, as module -> top-level names, plus the source of nested callables.

    The function, its Params class, ``fingerprint``, ``references`` and a
    partition's ``by`` and ``merge_metrics``. A lambda or nested function
    (``by=lambda params: params.episode`` inside the registration hook)
    counts by its own source and the global names it uses, not by the whole
    function around it.
    """
    top = _top(spec.func.__module__)
    partition = spec.partition
    objects = [spec.func, spec.params, spec.fingerprint, spec.references,
               getattr(partition, "by", None), getattr(partition, "merge_metrics", None)]
    roots: dict[str, set[str]] = {}
    nested: list[bytes] = []
    for obj in objects:
        module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
        if not (isinstance(module, str) and isinstance(qualname, str) and _top(module) == top):
            continue
        code = getattr(obj, "__code__", None)
        if "<" in qualname and code is not None:
            try:
                nested.append(inspect.getsource(obj).encode())
            except (OSError, TypeError):
                nested.append(code.co_code)
            roots.setdefault(module, set()).update(_global_names(code))
        else:
            roots.setdefault(module, set()).add(qualname.split(".", 1)[0])
    return roots, nested


@dataclass(frozen=True)
class Reach:
    """The code behind a stage: digests of the reached definitions and the files hashed whole."""

    segments: tuple[bytes, ...]
    files: frozenset[Path]


def reach(spec: StageSpec) -> Reach:
    """What a stage's key covers (see the module docstring)."""
    roots_by_module, segments = _roots(spec)
    names: set[str] = set()
    for module, roots in sorted(roots_by_module.items()):
        digest, modules = _reach(module, frozenset(roots))
        segments.append(digest)
        parent = module.rpartition(".")[0]
        for name in [*modules, *([parent] if parent else []), *spec.code_modules]:
            names.update(module_closure(name))  # a package's __init__ runs when its module is imported
    files = {_origin(n) for n in names} | {p for n in names for p in _package_data(n)}
    return Reach(tuple(segments), frozenset(f for f in files if f is not None))


def code_hash(spec: StageSpec) -> str:
    """Digest of the code ``spec``'s function reaches (:func:`reach`), its qualified name included."""
    found = reach(spec)
    h = hashlib.sha256()
    for segment in found.segments:
        h.update(segment)
    # file contents only, not names: a plugin loaded by path gets a location-derived module name,
    # and keys must not depend on where the project folder lives
    for digest in sorted(hashlib.sha256(_read(f)).hexdigest() for f in found.files):
        h.update(digest.encode())
    h.update(spec.func.__qualname__.encode())
    return h.hexdigest()


def sources(spec: StageSpec) -> frozenset[Path]:
    """Every source file whose bytes :func:`code_hash` of ``spec`` reads (for ``pipeline/warm.py``)."""
    found = reach(spec)
    modules = {getattr(obj, "__module__", None) for obj in (spec.func, spec.params, spec.fingerprint,
                                                            spec.references, getattr(spec.partition, "by", None),
                                                            getattr(spec.partition, "merge_metrics", None))}
    origins = {_origin(m) for m in modules if isinstance(m, str)}
    return frozenset(found.files | {p for p in origins if p is not None})


def clear_caches() -> None:
    """Forget every parsed module and located file (for tests that edit sources in place)."""
    for cached in (_origin, _package_roots, _read, _tree, _imports, _package_data, _index, _reach):
        getattr(cached, "cache_clear", lambda: None)()  # a test may have replaced one
