"""Plugins use each other only through published library modules; library modules never import the engine.

Read from the source with ``ast`` (nothing is imported), over every plugin package under
``plugins/`` (a folder with a ``plugin.py``):

* no module of one plugin imports another plugin's ``stages`` or ``plugin`` module (its adapters);
* where a plugin declares ``PUBLISHED`` (a tuple of module names in its ``__init__.py``), other
  plugins import only those modules of it (or the package itself);
* library modules (all but ``plugin.py`` and ``stages.py``) import neither ``pipeline`` nor ``pluggy``.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PLUGINS = ROOT / "plugins"
PACKAGES = sorted(p.parent.name for p in PLUGINS.glob("*/plugin.py"))
ADAPTERS = ("stages", "plugin")

def module_name(path: Path, root: Path = ROOT) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def imports_of(source: str, module: str, is_package: bool = False) -> set[str]:
    """Every module ``source`` imports, anywhere in it (``from a.b import c`` counts ``a.b`` and ``a.b.c``)."""
    package = module if is_package else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the importing module's package
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            out.add(base)
            out.update(f"{base}.{alias.name}" for alias in node.names)
    return out


def imported_modules(path: Path, root: Path = ROOT) -> set[str]:
    return imports_of(path.read_text(), module_name(path, root), path.name == "__init__.py")


def published(package: str, root: Path = ROOT) -> tuple[str, ...] | None:
    """The ``PUBLISHED`` tuple of ``plugins/<package>/__init__.py``, or None when it declares none."""
    init = root / "plugins" / package / "__init__.py"
    for node in ast.parse(init.read_text()).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "PUBLISHED" for t in node.targets):
            return tuple(ast.literal_eval(node.value))
    return None


def is_module(name: str, root: Path = ROOT) -> bool:
    path = root.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def violations(root: Path = ROOT) -> set[tuple[str, str]]:
    """(importing file, imported module) for every cross-plugin import the rules forbid."""
    plugins = root / "plugins"
    packages = {p.parent.name for p in plugins.glob("*/plugin.py")}
    found: set[tuple[str, str]] = set()
    for package in sorted(packages):
        for path in sorted((plugins / package).rglob("*.py")):
            for name in imported_modules(path, root):
                parts = name.split(".")
                if len(parts) < 3 or parts[0] != "plugins" or parts[1] == package or parts[1] not in packages:
                    continue
                if not is_module(name, root):  # a name imported from a module, not a module
                    continue
                allowed = published(parts[1], root)
                if parts[2] in ADAPTERS or (allowed is not None and name not in allowed):
                    found.add((path.relative_to(root).as_posix(), name))
    return found


def test_the_rules_catch_adapter_and_unpublished_imports(tmp_path):
    """Two throwaway plugins: absolute, relative and function-level imports of adapters and private modules."""
    files = {
        "a/__init__.py": 'PUBLISHED = ("plugins.a.lib",)\n',
        "a/plugin.py": "", "a/stages.py": "", "a/lib.py": "", "a/_private.py": "",
        "b/__init__.py": "", "b/plugin.py": "", "b/stages.py": "", "b/lib.py": "",
        "b/user.py": ("from plugins.a.lib import thing\n"
                      "from plugins.b.lib import own\n"
                      "def f():\n    from plugins.a.stages import a_x\n"
                      "    from ..a import plugin\n    import plugins.a._private\n"),
        "a/uses_b.py": "from plugins.b import lib\nfrom plugins.b.stages import B\n",
    }
    for name, text in files.items():
        (tmp_path / "plugins" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "plugins" / name).write_text(text)
    assert violations(tmp_path) == {
        ("plugins/b/user.py", "plugins.a.stages"),
        ("plugins/b/user.py", "plugins.a.plugin"),
        ("plugins/b/user.py", "plugins.a._private"),
        ("plugins/a/uses_b.py", "plugins.b.stages"),  # b publishes nothing: only its adapters are off limits
    }


def test_plugins_import_each_other_only_through_published_library_modules():
    found = sorted(violations())
    assert not found, "a plugin imports another plugin's adapters or unpublished modules: " + "; ".join(
        f"{f} imports {m}" for f, m in found)


@pytest.mark.slow
def test_the_rules_find_a_violation_added_to_the_real_plugins(tmp_path):
    """The real tree has none; the same tree with two forbidden imports added has exactly those two.

    (This replaces a test of an empty list of known violations, which could not fail.)
    """
    shutil.copytree(PLUGINS, tmp_path / "plugins", ignore=shutil.ignore_patterns("__pycache__"))
    episode = tmp_path / "plugins" / "scitos" / "episode.py"
    episode.write_text(episode.read_text() + "\nfrom plugins.laser.door_checks import door_jumps\n"
                       "from plugins.laser import stages\n")
    assert violations(tmp_path) == {("plugins/scitos/episode.py", "plugins.laser.door_checks"),
                                    ("plugins/scitos/episode.py", "plugins.laser.stages")}


@pytest.mark.parametrize("package", [p for p in PACKAGES if published(p) is not None])
def test_published_modules_exist_and_are_library_modules(package):
    for name in published(package):
        assert name.startswith(f"plugins.{package}.") and is_module(name), name
        assert name.split(".")[2] not in ADAPTERS, f"{name}: adapters are never published"


@pytest.mark.parametrize("package", PACKAGES)
def test_library_modules_import_neither_the_engine_nor_pluggy(package):
    for path in sorted((PLUGINS / package).rglob("*.py")):
        if path.parent == PLUGINS / package and path.stem in ADAPTERS:
            continue
        engine = sorted(n for n in imported_modules(path) if n.split(".")[0] in ("pipeline", "pluggy"))
        assert not engine, f"{path.relative_to(ROOT)} is a library module but imports {engine}"


def test_laser_publishes_what_the_simulator_uses():
    assert set(published("laser")) == {"plugins.laser.coarse", "plugins.laser.coding_params", "plugins.laser.door"}


def test_narmax_publishes_what_other_plugins_use():
    assert set(published("narmax")) >= {"plugins.narmax.model", "plugins.narmax.terms",
                                         "plugins.narmax.basis.functions"}
