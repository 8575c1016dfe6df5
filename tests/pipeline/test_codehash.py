"""The code hash covers what a stage function reaches: edits elsewhere leave its key alone."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

from pipeline import NoParams, StageSpec, codehash
from pipeline.plugins import DEFAULT_PLUGINS, PluginManager


def make_package(root, lib_body: str) -> None:
    pkg = root / "hashpkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "lib.py").write_text(lib_body)
    (pkg / "data").mkdir(exist_ok=True)
    (pkg / "data" / "world.yaml").write_text("width: 1.0\n")
    (pkg / "unrelated.py").write_text("X = 1\n")
    (pkg / "plugin.py").write_text(
        "def run(inputs, params, ctx):\n"
        "    from hashpkg.lib import value  # imported lazily: still part of the closure\n"
        "    return value()\n"
    )


def spec_hash() -> str:
    codehash.clear_caches()
    sys.modules.pop("hashpkg.plugin", None)
    module = importlib.import_module("hashpkg.plugin")
    return codehash.code_hash(StageSpec("h.run", module.run, doc="Hashed."))


@pytest.fixture
def forget_packages():
    yield
    for name in [m for m in sys.modules if m.startswith(("hashpkg", "reachpkg"))]:
        del sys.modules[name]
    codehash.clear_caches()


def test_code_hash_follows_lazy_imports_and_package_data(tmp_path, monkeypatch, forget_packages):
    monkeypatch.syspath_prepend(str(tmp_path))
    make_package(tmp_path, "def value():\n    return 1\n")
    first = spec_hash()
    assert "hashpkg.lib" in codehash.module_closure("hashpkg.plugin")
    assert "hashpkg.unrelated" not in codehash.module_closure("hashpkg.plugin")
    (tmp_path / "hashpkg" / "unrelated.py").write_text("X = 2\n")
    assert spec_hash() == first  # a module the stage does not import
    (tmp_path / "hashpkg" / "lib.py").write_text("def value():\n    return 2\n")
    second = spec_hash()
    assert second != first
    (tmp_path / "hashpkg" / "data" / "world.yaml").write_text("width: 0.7\n")
    assert spec_hash() != second


STAGES = '''\
from pipeline import Params
from reachpkg import lib
from reachpkg.plot import draw

SCALE = 2
REGISTRY = {}


def register(fn):
    REGISTRY[fn.__name__] = fn
    return fn


@register
def doubled(x):
    return 2 * x


class FitParams(Params):
    k: int = 1


class PlotParams(Params):
    k: int = 1


def _helper(x):
    return lib.fit(x) * SCALE


def run_fit(inputs, params: FitParams, ctx):
    """Fit."""
    return _helper(params.k)


def run_plot(inputs, params: PlotParams, ctx):
    """Plot."""
    return draw(params.k)


def run_registry(inputs, params, ctx):
    """Look up a registered function."""
    return REGISTRY["doubled"](1)


def run_other(inputs, params, ctx):
    """Nothing of the package."""
    return 0
'''


def make_reach_package(root: Path) -> Path:
    pkg = root / "reachpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "lib.py").write_text("def fit(x):\n    return x + 1\n")
    (pkg / "plot.py").write_text("from reachpkg.lib import fit\n\n\ndef draw(x):\n    return fit(x)\n")
    (pkg / "stages.py").write_text(STAGES)
    return pkg


def reach_keys() -> dict[str, str]:
    codehash.clear_caches()
    sys.modules.pop("reachpkg.stages", None)
    module = importlib.import_module("reachpkg.stages")
    specs = [StageSpec("r.fit", module.run_fit, module.FitParams), StageSpec("r.plot", module.run_plot, module.PlotParams),
             StageSpec("r.registry", module.run_registry), StageSpec("r.other", module.run_other, NoParams)]
    return {s.name: codehash.code_hash(s) for s in specs}


def changed(before: dict[str, str], after: dict[str, str]) -> set[str]:
    return {name for name in before if before[name] != after[name]}


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def test_keys_cover_only_what_each_stage_function_reaches(tmp_path, monkeypatch, forget_packages):
    monkeypatch.syspath_prepend(str(tmp_path))
    pkg = make_reach_package(tmp_path)
    keys = reach_keys()
    assert len(set(keys.values())) == len(keys)

    steps = [  # (file, old, new, the stages whose keys must change)
        ("plot.py", "    return fit(x)\n", "    return fit(x)\n# a comment appended to the plot module\n", {"r.plot"}),
        ("lib.py", "x + 1", "x + 2", {"r.fit", "r.plot"}),  # both reach it: one directly, one through plot
        ("stages.py", "lib.fit(x) * SCALE", "lib.fit(x) * SCALE * 1", {"r.fit"}),  # a helper of run_fit
        ("stages.py", "SCALE = 2", "SCALE = 3", {"r.fit"}),  # a constant it uses
        ("stages.py", "class PlotParams(Params):\n    k: int = 1", "class PlotParams(Params):\n    k: int = 2",
         {"r.plot"}),  # its Params class
        ("stages.py", "    return 2 * x", "    return 3 * x", {"r.registry"}),  # filled into a registry it reads
        ("stages.py", "def run_other", "def run_new(inputs, params, ctx):\n    return 1\n\n\ndef run_other",
         set()),  # a function added beside the others: no stage reaches it
    ]
    for file, old, new, expected in steps:
        edit(pkg / file, old, new)
        after = reach_keys()
        assert changed(keys, after) == expected, (file, old)
        keys = after


def builtin_keys() -> dict[str, str]:
    codehash.clear_caches()
    manager = PluginManager(load_entry_points=False)
    return {name: codehash.code_hash(spec) for name, spec in manager.stages.items()}


@pytest.mark.slow
def test_editing_a_builtin_plot_module_changes_only_the_stages_that_reach_it(monkeypatch):
    """On the real built-in stages: no module path is named, the plot modules are found by file name."""
    manager = PluginManager(load_entry_points=False)
    assert DEFAULT_PLUGINS
    packages = {Path(importlib.import_module(name).__file__).parent for name in DEFAULT_PLUGINS}
    plots = sorted(p for pkg in packages for p in pkg.rglob("*plot*.py"))
    assert plots, "the built-in plugins have plotting modules"
    reaches = {name: codehash.reach(spec).files for name, spec in manager.stages.items()}
    covered_before = {  # the old rule: everything the stage function's module imports
        name: {codehash._origin(m) for m in codehash.module_closure(spec.func.__module__)}
        for name, spec in manager.stages.items()}
    base = builtin_keys()
    original = codehash._read
    narrower = 0
    try:
        for plot in plots:
            def read(path, _plot=plot):
                data = original.__wrapped__(path)
                return data + b"\n# an edit of the plot module\n" if path == _plot else data

            monkeypatch.setattr(codehash, "_read", read)
            affected = changed(base, builtin_keys())
            assert affected == {n for n, files in reaches.items() if plot in files}, plot
            old = {n for n, files in covered_before.items() if plot in files}
            assert affected <= old, plot
            narrower += affected < old
    finally:
        monkeypatch.setattr(codehash, "_read", original)
        codehash.clear_caches()
    assert narrower, "no plot module is reached by fewer stages than its plugin's adapter module"
