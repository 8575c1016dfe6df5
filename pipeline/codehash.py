"""A hash of the code behind a stage, so that editing a stage reruns it.

We hash the source files of the module defining the stage function and of
every module it reaches through its globals (imported modules, functions and
classes) within the same top-level package. That follows a plugin's own
library modules without hashing numpy, and without rerunning every stage
when an unrelated plugin changes.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import sys
from functools import cache
from types import ModuleType

from pipeline.stage import StageSpec


def _top(name: str) -> str:
    return name.split(".", 1)[0]


def _module_deps(module: ModuleType, top: str) -> set[str]:
    deps: set[str] = set()
    for value in vars(module).values():
        if isinstance(value, ModuleType):
            name = value.__name__
        else:
            name = getattr(value, "__module__", None)
            if not isinstance(name, str):
                continue
        if _top(name) == top and name in sys.modules:
            deps.add(name)
    return deps


def module_closure(root: str) -> list[str]:
    top = _top(root)
    seen: set[str] = set()
    frontier = [root]
    while frontier:
        name = frontier.pop()
        if name in seen:
            continue
        seen.add(name)
        module = sys.modules.get(name) or importlib.import_module(name)
        frontier.extend(_module_deps(module, top) - seen)
        parent = name.rpartition(".")[0]
        if parent and parent not in seen:
            frontier.append(parent)  # package __init__ code runs on import too
    return sorted(seen)


@cache
def _source_digest(name: str) -> str:
    module = sys.modules.get(name) or importlib.import_module(name)
    try:
        source = inspect.getsource(module)
    except (OSError, TypeError):
        source = ""
    return hashlib.sha256(source.encode()).hexdigest()


def code_hash(spec: StageSpec) -> str:
    """Digest of the stage function's module closure plus ``spec.code_modules``."""
    names = set(module_closure(spec.func.__module__))
    for extra in spec.code_modules:
        names.update(module_closure(extra))
    h = hashlib.sha256()
    for digest in sorted(_source_digest(name) for name in names):  # not names: a plugin loaded by path
        h.update(digest.encode())  # gets a location-derived module name, and keys must not depend on it
    h.update(spec.func.__qualname__.encode())
    return h.hexdigest()
