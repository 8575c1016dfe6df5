"""A hash of the code behind a stage, so that editing a stage reruns it.

We hash the source files of the module defining the stage function and of
every module it imports, directly or not, within the same top-level package
(a plugin's own library modules, and shared modules such as
``plugins.laser.door``). Imports are read from the source with ``ast``, so
imports inside functions count too and nothing is imported to compute the
hash (data files shipped in a package folder, such as scenario YAML, count too): a warm rerun never pays for loading scipy, sympy or matplotlib.
Third-party libraries are not hashed (their versions are the environment's
business, like DVC's).
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import sys
from functools import cache
from pathlib import Path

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


@cache
def _imports(name: str) -> frozenset[str]:
    """Modules of the same top-level package that ``name``'s source imports anywhere."""
    path = _origin(name)
    if path is None:
        return frozenset()
    try:
        tree = ast.parse(_read(path))
    except SyntaxError:
        return frozenset()
    package = name if _is_package(name) else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")
                base_parts = base_parts[: len(base_parts) - (node.level - 1)] if node.level > 1 else base_parts
                base = ".".join(p for p in [".".join(base_parts), node.module or ""] if p)
            else:
                base = node.module or ""
            found.add(base)
            for alias in node.names:  # "from pkg import module" imports a module
                found.add(f"{base}.{alias.name}")
    top = _top(name)
    return frozenset(m for m in found if m and _top(m) == top and _origin(m) is not None)


def module_closure(root: str) -> list[str]:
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


def code_hash(spec: StageSpec) -> str:
    """Digest of the sources of the stage function's module closure plus ``spec.code_modules``."""
    names = set(module_closure(spec.func.__module__))
    for extra in spec.code_modules:
        names.update(module_closure(extra))
    h = hashlib.sha256()
    # sources only, not names: a plugin loaded by path gets a location-derived module name,
    # and keys must not depend on where the project folder lives
    files = {_origin(n) for n in names} | {p for n in names for p in _package_data(n)}
    for digest in sorted(hashlib.sha256(_read(f)).hexdigest() for f in files):
        h.update(digest.encode())
    h.update(spec.func.__qualname__.encode())
    return h.hexdigest()
