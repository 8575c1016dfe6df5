"""The engine's modules import each other without a cycle: read from the source with ``ast``.

Every import counts, wherever it is written (at the top, inside a function, under
``if TYPE_CHECKING:``), because a cycle broken only by a deferred or type-only import is
still two modules that cannot be read, or changed, one without the other.
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pipeline

ROOT = Path(pipeline.__file__).parent


def module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def engine_modules(root: Path) -> dict[str, Path]:
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def lazy_api_import(node: ast.AST, name: str) -> bool:
    """``pipeline/__init__``'s ``__getattr__`` imports the API on first use, by design (see its docstring)."""
    return name == "pipeline" and isinstance(node, ast.FunctionDef) and node.name == "__getattr__"


def imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    skip = {id(sub) for top in tree.body if lazy_api_import(top, name) for sub in ast.walk(top)}
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(p for p in [package.rsplit(".", node.level - 1)[0], base] if p)
            for alias in node.names:  # "from pipeline import cache" imports the module pipeline.cache
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
    return {m for m in found if m in modules and m != name}


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    modules = engine_modules(root)
    return {name: imports(name, path, modules) for name, path in modules.items()}


def test_the_engine_has_no_import_cycle():
    graph = import_graph()
    assert {"pipeline.graph", "pipeline.context", "pipeline.slices", "pipeline.config"} <= set(graph)
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as exc:
        raise AssertionError("import cycle: " + " -> ".join(exc.args[1])) from None


def test_the_check_sees_cycles_through_deferred_and_type_only_imports(tmp_path):
    """The reader itself: a cycle closed by an import inside a function or under TYPE_CHECKING is found."""
    pkg = tmp_path / "pipeline"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pipeline.b import B\n")
    (pkg / "b.py").write_text("def f():\n    from pipeline.c import C\n")
    (pkg / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import a\n")
    graph = import_graph(pkg)
    assert graph["pipeline.a"] == {"pipeline.b"} and graph["pipeline.c"] == {"pipeline.a"}
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError:
        return
    raise AssertionError("the cycle a -> b -> c -> a was not found")


# -- plugins/: no cycle anywhere, and narmax's layers import only downward ------------------------
import re  # noqa: E402

import plugins  # noqa: E402

PLUGINS = Path(plugins.__file__).parent
DESIGN = ROOT.parent / "docs" / "design.md"


def narmax_layers() -> list[list[str]]:
    """The layer order docs/design.md states under ``<!-- narmax layers -->``, top to bottom."""
    text = DESIGN.read_text()
    line = text[text.index("<!-- narmax layers -->"):].splitlines()[1]
    return [[n.strip() for n in part.split(",")] for part in re.findall(r"`([^`]+)`", line)]


def layer_of(module: str, layers: list[list[str]]) -> int | None:
    """The index of the layer a ``plugins.narmax`` module belongs to (the package itself is the top)."""
    if module == "plugins.narmax":
        return 0
    first = module.split(".")[2]
    return next((i for i, names in enumerate(layers) if first in names), None)


def test_no_plugin_module_is_on_an_import_cycle():
    graph = import_graph(PLUGINS)
    assert {"plugins.narmax.identification.identify", "plugins.narmax.types", "plugins.narmax.api"} <= set(graph)
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as exc:
        raise AssertionError("import cycle: " + " -> ".join(exc.args[1])) from None


def test_narmax_layers_import_only_downward_in_the_order_design_md_states():
    layers = narmax_layers()
    assert layers[0] == ["stages", "plugin"] and layers[-1][:4] == ["types", "export", "model", "terms"]
    graph = {m: deps for m, deps in import_graph(PLUGINS).items() if m.startswith("plugins.narmax")}
    unplaced = sorted(m for m in graph if layer_of(m, layers) is None)
    assert unplaced == [], f"modules in no layer of docs/design.md: {unplaced}"
    upward = [f"{m} ({layers[layer_of(m, layers)]}) imports {d} ({layers[layer_of(d, layers)]})"
              for m, deps in sorted(graph.items()) for d in sorted(deps)
              if d.startswith("plugins.narmax") and layer_of(d, layers) < layer_of(m, layers)]
    assert upward == []


def test_the_layer_check_sees_an_upward_function_local_import(tmp_path):
    """The reader on a throwaway package: an import inside a function counts, and points upward."""
    pkg = tmp_path / "plugins"
    (pkg / "narmax" / "selection").mkdir(parents=True)
    for init in (pkg / "__init__.py", pkg / "narmax" / "__init__.py", pkg / "narmax" / "selection" / "__init__.py"):
        init.write_text("")
    (pkg / "narmax" / "types.py").write_text("def f():\n    from plugins.narmax.selection import frols\n")
    (pkg / "narmax" / "selection" / "frols.py").write_text("from plugins.narmax.types import f\n")
    graph = import_graph(pkg)
    assert graph["plugins.narmax.types"] == {"plugins.narmax.selection.frols"}
    layers = narmax_layers()
    assert layer_of("plugins.narmax.selection.frols", layers) < layer_of("plugins.narmax.types", layers)
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError:
        return
    raise AssertionError("the cycle types -> selection.frols -> types was not found")
